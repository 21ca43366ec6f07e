//! The library behind `controller!` (`gearforge::codegen::macro_support::expand`), without a
//! compiler in the loop: one source of truth with `gearforge generate --lang rust`, the
//! `include_bytes!` dependency on the YAML, and expansions that follow edits of the YAML.

mod common;

use gearforge::codegen::backend::Rust;
use gearforge::codegen::macro_support::{MacroOptions, expand};

/// The expansion minus its `include_bytes!` line.
fn items(source: &str) -> &str {
    let (first, rest) = source.split_once('\n').expect("two lines at least");
    assert!(
        first.starts_with("const _: &[u8] = include_bytes!(\""),
        "{first}"
    );
    rest
}

#[test]
fn expansion_is_the_generated_rust_of_every_model_and_precision() {
    let root = common::root();
    for l in common::models() {
        let rel = format!(
            "models/{}",
            l.path.file_name().expect("file name").to_string_lossy()
        );
        for &p in common::precisions(&l.design) {
            let opts = MacroOptions::default().with_precision(p);
            let e = expand(&rel, &root, &opts).unwrap_or_else(|e| panic!("{rel}: {e}"));
            let file = l.generate(&Rust, p).remove(0).contents;
            assert_eq!(items(&e.source), file, "{rel} {}", p.name());
            assert_eq!(e.include_path, root.join(&rel));
        }
    }
}

/// The fixture model, named `edited`.
fn model() -> String {
    include_str!("fixtures/second_order.yaml").replace("name: second_order", "name: edited")
}

#[test]
fn editing_the_yaml_changes_the_expansion() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("edited.yaml");
    let opts = MacroOptions::default();

    std::fs::write(&path, model()).expect("write");
    let a = expand("edited.yaml", dir.path(), &opts).expect("expands");
    // The YAML is a compile-time dependency of the expansion, by absolute path.
    let include = format!(
        "const _: &[u8] = include_bytes!({:?});\n",
        path.to_str().expect("utf-8 temp path")
    );
    assert!(a.source.starts_with(&include), "{}", a.source);
    assert!(path.is_absolute() && a.include_path == path);

    // Same bytes, same expansion (deterministic).
    let again = expand("edited.yaml", dir.path(), &opts).expect("expands");
    assert_eq!(again, a);

    // A faster surface: other coefficients in the law; the include line is unchanged.
    std::fs::write(&path, model().replace("poles: [-3]", "poles: [-7]")).expect("write");
    let b = expand("edited.yaml", dir.path(), &opts).expect("expands");
    assert_ne!(b.source, a.source);
    assert!(b.source.starts_with(&include));
    assert!(a.source.contains("3.0 * e0") && b.source.contains("7.0 * e0"));

    // A comment only: the tokens are the same, the provenance hash (a `//` comment) is not.
    std::fs::write(&path, format!("# a comment\n{}", model())).expect("write");
    let c = expand("edited.yaml", dir.path(), &opts).expect("expands");
    assert_ne!(c.source, a.source);
    let code = |s: &str| {
        s.lines()
            .filter(|l| !l.starts_with("//"))
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(code(&c.source), code(&a.source));

    // An edit that breaks the design turns into the located error.
    std::fs::write(&path, model().replace("gain: 1.0 }", "gain: 0.01 }")).expect("write");
    let err = expand("edited.yaml", dir.path(), &opts).expect_err("beta < delta_d");
    assert!(
        err.to_string()
            .starts_with("edited.yaml:10:22: controller.switching.gain: beta = 0.01 must exceed"),
        "{err}"
    );
}
