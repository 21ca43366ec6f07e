//! The library behind the `controller!` proc macro (crate `gearforge-macros`, a thin shim):
//! everything but the token plumbing, so that it is unit-tested without a compiler in the loop.
//!
//! [`expand`] resolves the model path against the using crate's `CARGO_MANIFEST_DIR`, runs the
//! same pipeline as `gearforge generate --lang rust` (load -> derive -> design ->
//! [`rust_module`](crate::rust_module)) and returns the module's source text, preceded by
//! `const _: &[u8] = include_bytes!("<absolute path>");` so that editing the YAML rebuilds the
//! crate. The shim parses that text into tokens, wraps it in a module when asked, and turns a
//! [`MacroError`] into compile errors on the path literal.

use crate::{Precision, Provenance, rust_module};
use gearforge_core::model::{self, ModelError, ModelErrors};
use gearforge_core::{Project, StageError};
use std::fmt;
use std::path::{Path, PathBuf};

/// The options of `controller!` after the path: `precision = f32 | f64` (default `f64`).
///
/// ```
/// use gearforge_codegen::Precision;
/// use gearforge_codegen::macro_support::MacroOptions;
/// let mut o = MacroOptions::default();
/// assert_eq!(o.precision, Precision::F64);
/// o.set("precision", "f32").unwrap();
/// assert_eq!(o.precision, Precision::F32);
/// assert!(o.set("precision", "f16").is_err());
/// assert!(o.set("precison", "f32").unwrap_err().contains("unknown option `precison`"));
/// ```
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MacroOptions {
    /// The floating-point type of the generated controller.
    pub precision: Precision,
    /// The options given so far (to refuse one given twice).
    given: Vec<String>,
}

impl Default for MacroOptions {
    fn default() -> Self {
        MacroOptions {
            precision: Precision::F64,
            given: Vec::new(),
        }
    }
}

/// The options `controller!` accepts, for messages.
pub const MACRO_OPTIONS_HELP: &str = "the only option is `precision = f32` or `precision = f64`";

impl MacroOptions {
    /// The options with `precision` set (builder by value).
    pub fn with_precision(mut self, precision: Precision) -> Self {
        self.precision = precision;
        self
    }

    /// Sets option `key` to `value` (the value's source text, e.g. `f32`); on error, a
    /// one-line message that says what would be valid.
    pub fn set(&mut self, key: &str, value: &str) -> Result<(), String> {
        if self.given.iter().any(|k| k == key) {
            return Err(format!("option `{key}` is given twice"));
        }
        match key {
            "precision" => {
                self.precision = match value {
                    "f64" => Precision::F64,
                    "f32" => Precision::F32,
                    other => {
                        return Err(format!(
                            "`precision` must be `f32` or `f64`, not `{}`",
                            other.escape_debug()
                        ));
                    }
                }
            }
            other => {
                return Err(format!(
                    "unknown option `{}`; {MACRO_OPTIONS_HELP}",
                    other.escape_debug()
                ));
            }
        }
        self.given.push(key.to_owned());
        Ok(())
    }
}

/// Why `controller!` cannot expand: one line per problem, each as the CLI prints it
/// (`file:line:col: key: message`, the [`ModelError`] display; the file is the path as written
/// in the macro call).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MacroError {
    /// Which stage failed, lower case: `the model file cannot be read`, or a
    /// [`StageError::cause`] such as `the normal form of model `x` cannot be derived`.
    pub stage: String,
    /// The located errors (at least one).
    pub errors: Vec<ModelError>,
}

impl MacroError {
    fn new(stage: &str, errors: ModelErrors) -> Self {
        MacroError {
            stage: stage.to_owned(),
            errors: errors.errors,
        }
    }

    fn single(stage: &str, file: &str, message: String) -> Self {
        MacroError {
            stage: stage.to_owned(),
            errors: vec![ModelError::new(file, model::Loc::default(), "", message)],
        }
    }

    /// The messages, one per error (what the compiler reports, one compile error each).
    pub fn messages(&self) -> Vec<String> {
        self.errors.iter().map(ModelError::to_string).collect()
    }
}

impl fmt::Display for MacroError {
    /// The messages, one per line, no trailing newline.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.messages().join("\n"))
    }
}

impl std::error::Error for MacroError {}

/// What `controller!` expands to, as source text.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Expansion {
    /// `const _: &[u8] = include_bytes!("<absolute path>");` then the module exactly as
    /// [`rust_module`](crate::rust_module) (and `gearforge generate --lang rust`) renders it.
    pub source: String,
    /// The model file the expansion depends on (absolute when `manifest_dir` is).
    pub include_path: PathBuf,
    /// The controller struct's name, `<CamelModelName>Controller`.
    pub struct_name: String,
}

/// Expands `controller!(<input_path>, ...)`: `input_path` as written in the macro call,
/// resolved against `manifest_dir` (the using crate's `CARGO_MANIFEST_DIR`) unless absolute.
///
/// ```
/// use gearforge_codegen::macro_support::{MacroOptions, expand};
/// use std::path::Path;
/// let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
/// let e = expand("models/vcm2012.yaml", &root, &MacroOptions::default()).unwrap();
/// assert!(e.source.starts_with("const _: &[u8] = include_bytes!("));
/// assert!(e.source.contains("pub struct Vcm2012Controller {"));
///
/// let err = expand("models/nope.yaml", &root, &MacroOptions::default()).unwrap_err();
/// assert!(err.to_string().starts_with("models/nope.yaml: cannot read the model file"));
/// ```
pub fn expand(
    input_path: &str,
    manifest_dir: &Path,
    options: &MacroOptions,
) -> Result<Expansion, MacroError> {
    let file = input_path;
    let path = manifest_dir.join(input_path);
    let Some(path_str) = path.to_str() else {
        return Err(MacroError::single(
            "the model file cannot be read",
            file,
            format!(
                "the path `{}` is not valid UTF-8, which `include_bytes!` needs",
                path.display()
            ),
        ));
    };
    // Read the bytes once: the text that is validated is the text that is hashed.
    let yaml = match gearforge_core::model::read_bounded(&path) {
        Ok(b) => b,
        Err(e) => {
            return Err(MacroError::single(
                "the model file cannot be read",
                file,
                format!(
                    "{e}; a relative path is resolved against CARGO_MANIFEST_DIR (the folder \
                     of the using crate's Cargo.toml)"
                ),
            ));
        }
    };
    let stage = |e: StageError| MacroError::new(&e.cause(), e.errors);
    let project = Project::from_bytes(&yaml, file).map_err(stage)?;
    let design = project.design().map_err(stage)?;
    let m = project.model();
    let prov = Provenance::new(env!("CARGO_PKG_VERSION"), file, &yaml);
    let module = rust_module(design, options.precision, &prov).map_err(|e| {
        MacroError::single(
            &format!("cannot generate code for model `{}`", m.name.value),
            file,
            e.to_string(),
        )
    })?;
    let struct_name = module
        .lines()
        .find_map(|l| l.strip_prefix("pub struct "))
        .and_then(|l| l.strip_suffix(" {"))
        .unwrap_or_default()
        .to_owned();
    let mut source = format!("const _: &[u8] = include_bytes!({path_str:?});\n");
    source.push_str(&module);
    Ok(Expansion {
        source,
        include_path: path,
        struct_name,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use gearforge_core::{control, reduce};

    fn root() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
    }

    fn write(dir: &Path, name: &str, text: &str) {
        std::fs::write(dir.join(name), text).expect("write temp model");
    }

    /// The fixture model, named `small`.
    fn small() -> String {
        include_str!("../../tests/fixtures/second_order.yaml")
            .replace("name: second_order", "name: small")
    }

    /// A fresh folder under the system's temporary folder.
    fn temp_dir(test: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!(
            "gearforge-macro-support-{}-{test}",
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("create temp dir");
        d
    }

    /// Options given, and the precision or the error they give.
    type OptionRow<'a> = (&'a [(&'a str, &'a str)], Result<Precision, &'a str>);

    #[test]
    fn options_table() {
        let rows: &[OptionRow] = &[
            (&[], Ok(Precision::F64)),
            (&[("precision", "f64")], Ok(Precision::F64)),
            (&[("precision", "f32")], Ok(Precision::F32)),
            (
                &[("precision", "double")],
                Err("`precision` must be `f32` or `f64`, not `double`"),
            ),
            (
                &[("lang", "c")],
                Err(
                    "unknown option `lang`; the only option is `precision = f32` or `precision = f64`",
                ),
            ),
            (
                &[("precision", "f32"), ("precision", "f64")],
                Err("option `precision` is given twice"),
            ),
        ];
        for (pairs, want) in rows {
            let mut o = MacroOptions::default();
            let got = pairs
                .iter()
                .try_for_each(|(k, v)| o.set(k, v))
                .map(|()| o.precision);
            assert_eq!(got, want.map_err(str::to_owned), "{pairs:?}");
        }
    }

    #[test]
    fn expansion_is_the_generated_module_after_include_bytes() {
        let opts = MacroOptions::default().with_precision(Precision::F32);
        let e = expand("models/two_wheel.yaml", &root(), &opts).expect("expands");
        let path = root().join("models/two_wheel.yaml");
        let first = format!(
            "const _: &[u8] = include_bytes!({:?});\n",
            path.to_str().expect("utf-8")
        );
        assert!(e.source.starts_with(&first), "{}", &e.source[..200]);
        let yaml = std::fs::read(&path).expect("model");
        let m = model::load(&path).expect("load");
        let d = reduce::derive(&m).expect("derive");
        let design = control::design(&m, &d.normal_form, None).expect("design");
        let prov = Provenance::new(env!("CARGO_PKG_VERSION"), "models/two_wheel.yaml", &yaml);
        let module = rust_module(&design, Precision::F32, &prov).expect("render");
        assert_eq!(&e.source[first.len()..], module);
        assert_eq!(e.struct_name, "TwoWheelController");
        assert_eq!(e.include_path, path);
    }

    #[test]
    fn editing_the_yaml_changes_the_expansion() {
        let dir = temp_dir("edit");
        write(&dir, "m.yaml", &small());
        let opts = MacroOptions::default();
        let a = expand("m.yaml", &dir, &opts).expect("expands");
        write(
            &dir,
            "m.yaml",
            &small().replace("gain: 1.0 }", "gain: 1.5 }"),
        );
        let b = expand("m.yaml", &dir, &opts).expect("expands");
        assert_ne!(a.source, b.source);
        assert!(b.source.contains("1.5 * psi"), "{}", b.source);
        let quoted = format!("include_bytes!({:?})", dir.join("m.yaml"));
        assert!(a.source.contains(&quoted) && b.source.contains(&quoted));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn errors_carry_the_located_cli_text() {
        let dir = temp_dir("errors");
        write(&dir, "bad.yaml", "name: small\ndescription: [unclosed\n");
        write(
            &dir,
            "beta.yaml",
            &small().replace("gain: 1.0 }", "gain: 0.05 }"),
        );
        write(
            &dir,
            "invalid.yaml",
            &small().replace("name: small", "name: Small"),
        );
        let opts = MacroOptions::default();
        let rows: &[(&str, &str, &str)] = &[
            (
                "missing.yaml",
                "missing.yaml: cannot read the model file: ",
                "read",
            ),
            ("bad.yaml", "bad.yaml:", "not a valid model"),
            (
                "invalid.yaml",
                "invalid.yaml:1:7: name: ",
                "not a valid model",
            ),
            (
                "beta.yaml",
                "beta.yaml:10:22: controller.switching.gain: beta = 0.05 must exceed",
                "designed",
            ),
        ];
        for (file, prefix, stage) in rows {
            let e = expand(file, &dir, &opts).expect_err(file);
            let msg = e.to_string();
            assert!(msg.starts_with(prefix), "{file}: {msg}");
            assert!(e.stage.contains(stage), "{file}: {}", e.stage);
            // The same text the loader gives the CLI.
            if *stage != "read" {
                let text = std::fs::read_to_string(dir.join(file)).expect("read");
                let cli = model::load_str(&text, file).err().map_or_else(
                    || {
                        let m = model::load_str(&text, file).expect("valid");
                        let d = reduce::derive(&m).expect("derives");
                        control::design(&m, &d.normal_form, None)
                            .expect_err("bad design")
                            .to_string()
                    },
                    |e| e.to_string(),
                );
                assert_eq!(msg, cli, "{file}");
            }
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
