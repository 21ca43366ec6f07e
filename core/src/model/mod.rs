//! The model language: YAML loading, validation and writing.
//!
//! [`load`] / [`load_str`] read a model file, check it completely and return a [`Model`] or
//! every error found ([`ModelErrors`]), each as `file:line:col: key: message`.
//!
//! ```
//! use gearforge_core::model::load_str;
//! let yaml = r#"
//! name: tiny
//! description: "a first-order plant given in normal form"
//! parameters:
//!   a: { nominal: 1.0, range: [0.5, 2.0] }
//! normal_form: { order: 1, theta_f: [a], theta_g: 1 }
//! disturbance: { bound: 0.1 }
//! controller:
//!   surface: { coefficients: [] }
//!   switching: { gain: 0.5 }
//!   adaptation: { gain: 10 }
//!   sample_time: 1.0e-3
//! "#;
//! let m = load_str(yaml, "tiny.yaml").unwrap();
//! assert_eq!(m.name.value, "tiny");
//!
//! let errs = load_str(&yaml.replace("[a]", "[b]"), "tiny.yaml").unwrap_err();
//! assert_eq!(
//!     errs.to_string(),
//!     "tiny.yaml:6:36: normal_form.theta_f[0]: unknown symbol `b` in `b`; only declared \
//!      parameters may appear here (`a`)"
//! );
//! ```
//!
//! # Locations
//!
//! Every error carries the 1-based line and column of the YAML node it is about. A syntax
//! error inside an expression points at the offending character: the column of the YAML value
//! plus the column inside the expression minus one, plus one for the opening quote when the
//! value is a quoted scalar (`"..."` or `'...'`). Escape sequences and multi-line scalars are
//! not accounted for (the column is then approximate).
//!
//! # Resource limits
//!
//! The parser refuses alias-expanded documents larger than a small budget (a "billion laughs"
//! file is refused in microseconds), documents nested deeper than 64 levels and more than one
//! YAML document per file.

mod error;
#[macro_use]
mod keywords;
mod names;
mod raw;
pub mod types;
mod validate;
mod write;

pub use error::{ModelError, ModelErrors};
pub use keywords::KeywordSet;
pub use names::{
    C_KEYWORDS, MAX_NAME_LEN, RESERVED_PREFIXES, RUST_KEYWORDS, is_keyword, prefix_problem,
    symbol_problem,
};
pub use types::*;
pub use validate::order_hint;
pub use write::to_yaml;

use raw::{Node, RawModel, S};
use serde_saphyr::{Budget, DuplicateKeyPolicy, NonFiniteFloatPolicy, Options, SnippetMode};
use std::path::Path;

/// Reads and validates the model file at `path`; `Model::file` is `path` as given.
pub fn load(path: &Path) -> Result<Model, ModelErrors> {
    let file = path.display().to_string();
    match read_bounded(path) {
        Ok(bytes) => load_str(utf8(&bytes, &file)?, &file),
        Err(e) => Err(ModelError::new(file, Loc::default(), "", e).into()),
    }
}

/// A model file larger than this is refused before it is parsed (the shipped models are 2-5
/// KB; the bound keeps a mistaken path such as a log or a device from filling memory).
pub const MAX_FILE_BYTES: u64 = 1024 * 1024;

/// Reads the file at `path` once (a pipe or `/dev/stdin` works), refusing more than
/// [`MAX_FILE_BYTES`]; the error is a one-line message.
pub fn read_bounded(path: &Path) -> Result<Vec<u8>, String> {
    use std::io::Read;
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|f| f.take(MAX_FILE_BYTES + 1).read_to_end(&mut bytes))
        .map_err(|e| format!("cannot read the model file: {e}"))?;
    if bytes.len() as u64 > MAX_FILE_BYTES {
        return Err(format!(
            "the model file is larger than {} KiB; a model is a few KiB of YAML",
            MAX_FILE_BYTES / 1024
        ));
    }
    Ok(bytes)
}

/// The model text, or an error at the line and column of the first byte that is not UTF-8.
pub fn utf8<'a>(bytes: &'a [u8], file: &str) -> Result<&'a str, ModelError> {
    std::str::from_utf8(bytes).map_err(|e| {
        let good = &bytes[..e.valid_up_to()];
        let line = good.iter().filter(|&&b| b == b'\n').count() + 1;
        let start = good.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
        let column = String::from_utf8_lossy(&good[start..]).chars().count() + 1;
        ModelError::new(
            file,
            Loc {
                line: u32::try_from(line).unwrap_or(u32::MAX),
                column: u32::try_from(column).unwrap_or(u32::MAX),
            },
            "",
            "the file is not UTF-8 text: a model is YAML in UTF-8",
        )
    })
}

/// Validates model text; `file` names it in messages and becomes `Model::file`.
pub fn load_str(text: &str, file: &str) -> Result<Model, ModelErrors> {
    if text
        .lines()
        .all(|l| l.trim().is_empty() || l.trim_start().starts_with('#'))
    {
        return Err(ModelError::new(
            file,
            Loc { line: 1, column: 1 },
            "",
            "the file is empty; a model is a mapping with `name`, `description`, a plant \
             (`train`, `equations` or `normal_form`), `disturbance` and `controller`",
        )
        .into());
    }
    let raw: S<RawModel> = match serde_saphyr::from_str_with_options(text, options(false)) {
        Ok(raw) => raw,
        Err(e) => return Err(yaml_error(&e, text, file).into()),
    };
    let mut ctx = validate::Ctx::new(file, text);
    let model = ctx.model(&raw);
    let errors = ctx.into_errors();
    match model {
        Some(m) if errors.is_empty() => Ok(m),
        _ if errors.is_empty() => Err(ModelError::new(
            file,
            Loc::default(),
            "",
            "the model is invalid (internal: no error was recorded)",
        )
        .into()),
        _ => Err(ModelErrors::new(errors)),
    }
}

impl Model {
    /// The order n of the normal form when it is known before derivation (see
    /// [`order_hint`]).
    pub fn order_hint(&self) -> Option<usize> {
        order_hint(&self.plant)
    }
}

/// Parser options: strict duplicate keys and a small budget (`for_paths`: the permissive
/// variant used only to find the key path of an error).
fn options(for_paths: bool) -> Options {
    let mut budget = Budget::default();
    budget.max_events = 200_000;
    budget.max_aliases = 1_000;
    budget.max_anchors = 1_000;
    budget.max_nodes = 100_000;
    budget.max_depth = 64;
    budget.max_documents = 1;
    budget.max_total_scalar_bytes = MAX_FILE_BYTES as usize;
    budget.max_recorded_anchor_events = 20_000;
    budget.max_recorded_anchor_bytes = 1024 * 1024;
    let mut o = Options::default();
    o.budget = Some(budget);
    o.alias_limits.max_total_replayed_events = 20_000;
    o.alias_limits.max_replay_stack_depth = 16;
    o.alias_limits.max_alias_expansions_per_anchor = 1_000;
    o.non_finite_float_policy = NonFiniteFloatPolicy::PassThrough;
    if for_paths {
        o.duplicate_keys = DuplicateKeyPolicy::PassThrough;
    }
    o
}

/// One located error from a YAML or serde error, with a one-line message.
fn yaml_error(e: &serde_saphyr::Error, text: &str, file: &str) -> ModelError {
    let loc = e
        .location()
        .map(|l| Loc {
            line: u32::try_from(l.line()).unwrap_or(u32::MAX),
            column: u32::try_from(l.column()).unwrap_or(u32::MAX),
        })
        .unwrap_or_default();
    let rendered = e.render_with_options(serde_saphyr::render_options! {
        snippets: SnippetMode::Off,
    });
    let first = rendered.lines().next().unwrap_or("invalid YAML").trim();
    // The location is reported separately: drop serde-saphyr's `at line .., column ..` and
    // `(defined at ..) (used at ..)` suffixes.
    let core = [" at line ", " (defined at ", " (used at "]
        .iter()
        .filter_map(|p| first.find(p))
        .min()
        .map_or(first, |i| &first[..i]);
    let (message, missing) = rephrase(core, &scalar_at(text, loc));
    let key = if loc.line > 0 {
        key_path(text, loc, missing.as_deref())
    } else {
        String::new()
    };
    ModelError::new(file, loc, key, message)
}

/// Rewords serde-saphyr messages in the model's terms; returns the message and, for a missing
/// key, its name.
fn rephrase(core: &str, found: &str) -> (String, Option<String>) {
    let between = |s: &str| {
        let a = s.find('`')?;
        let b = s[a + 1..].find('`')?;
        Some(s[a + 1..a + 1 + b].to_owned())
    };
    if let Some(rest) = core.strip_prefix("missing field ") {
        let name = between(rest);
        let shown = name.clone().unwrap_or_else(|| rest.to_owned());
        return (format!("missing key `{shown}`; it is required here"), name);
    }
    if let Some(rest) = core.strip_prefix("unknown field ") {
        let msg = rest.replacen(", expected", "; expected", 1);
        let msg = msg.replace("there are no fields", "no keys are allowed here");
        return (format!("unknown key {msg}"), None);
    }
    if let Some(rest) = core.strip_prefix("duplicate mapping key: ") {
        let name = rest
            .split(", set DuplicateKeyPolicy")
            .next()
            .unwrap_or(rest);
        return (
            format!("duplicate key `{name}`; each key may appear only once in a mapping"),
            None,
        );
    }
    let found = if found.is_empty() {
        String::new()
    } else {
        format!(", found `{found}`")
    };
    if let Some(ty) = core.strip_prefix("invalid ")
        && [
            "i8", "i16", "i32", "i64", "u8", "u16", "u32", "u64", "usize", "isize",
        ]
        .contains(&ty.trim())
    {
        return (format!("expected a whole number{found}"), None);
    }
    if core == "invalid floating point" || core == "invalid f64" || core == "invalid f32" {
        return (format!("expected a number{found}"), None);
    }
    if core.contains("alias replay") || core.contains("budget") || core.contains("limit exceeded") {
        return (
            format!(
                "refused: the document expands beyond the loader's budget ({core}); a model \
                 needs no large alias expansions"
            ),
            None,
        );
    }
    let expected = [
        (
            "expected mapping start",
            "expected a mapping (`key: value` entries)",
        ),
        (
            "expected sequence start",
            "expected a list (`[a, b]` or `- ` entries)",
        ),
        ("expected string scalar", "expected a string or a number"),
    ];
    if let Some((_, better)) = expected.iter().find(|(m, _)| core.starts_with(m)) {
        return (format!("{better}{found}"), None);
    }
    if core.starts_with("cannot deserialize null into string") {
        return (
            "expected a string or a number, found nothing (null)".to_owned(),
            None,
        );
    }
    let mut msg = core.to_owned();
    if let Some(c) = msg.chars().next()
        && c.is_uppercase()
    {
        msg = c.to_lowercase().chain(msg.chars().skip(1)).collect();
    }
    (msg, None)
}

/// The plain scalar text at `loc` (up to a flow indicator, a comment or the end of the line),
/// for messages.
fn scalar_at(text: &str, loc: Loc) -> String {
    let Some(line) = text.lines().nth((loc.line as usize).saturating_sub(1)) else {
        return String::new();
    };
    let rest: String = line
        .chars()
        .skip((loc.column as usize).saturating_sub(1))
        .take_while(|c| !matches!(c, ',' | ']' | '}' | '#' | '[' | '{'))
        .take(40)
        .collect();
    rest.trim().to_owned()
}

/// The dotted key path of the node at `loc`, found by re-reading the text as a plain YAML tree
/// (empty when even that fails, e.g. for malformed YAML). For a missing key the path is the
/// mapping's path plus the key.
fn key_path(text: &str, loc: Loc, missing: Option<&str>) -> String {
    let Ok(root) = serde_saphyr::from_str_with_options::<S<Node>>(text, options(true)) else {
        return String::new();
    };
    let mut entries: Vec<(Loc, String)> = Vec::new();
    collect(&root, String::new(), &mut entries);
    let path = match missing {
        Some(_) => entries
            .iter()
            .find(|(l, _)| *l == loc)
            .or_else(|| entries.iter().rev().find(|(l, _)| *l <= loc))
            .map(|(_, p)| p.clone()),
        None => entries
            .iter()
            .rev()
            .find(|(l, _)| *l <= loc)
            .map(|(_, p)| p.clone()),
    }
    .unwrap_or_default();
    match missing {
        Some(k) if path.is_empty() => k.to_owned(),
        Some(k) => format!("{path}.{k}"),
        None => path,
    }
}

/// Lists every node (and key) with its path, in document order, parents before children.
fn collect(node: &S<Node>, path: String, out: &mut Vec<(Loc, String)>) {
    out.push((validate::loc_of(node), path.clone()));
    match &node.value {
        Node::Scalar => {}
        Node::Seq(items) => {
            for (i, x) in items.iter().enumerate() {
                collect(x, format!("{path}[{i}]"), out);
            }
        }
        Node::Map(entries) => {
            for (k, v) in entries {
                let p = if path.is_empty() {
                    k.value.0.clone()
                } else {
                    format!("{path}.{}", k.value.0)
                };
                out.push((validate::loc_of(k), p.clone()));
                collect(v, p, out);
            }
        }
    }
}
