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
//! file is refused in microseconds), files of more than 200,000 YAML events or 100,000 nodes,
//! documents nested deeper than 64 levels and more than one YAML document per file; each with
//! a message naming the limit. Comments are not counted.
//!
//! # Every error at once
//!
//! Unknown keys do not stop the parse: each is reported, and the rest of the file is still
//! validated. A wrong number (`bandwidth: forty`) is reported and the file read again with a
//! placeholder in its place, so that every wrong number is reported with the semantic errors
//! of the rest; after a wrong whole number only the remaining YAML errors are reported. At
//! most 100 unknown keys and wrong scalars are listed.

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

use raw::{Node, RawModel, S, Shape, Ty};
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

/// The largest surface pole magnitude and controller bandwidth accepted, in rad/s: far beyond
/// any sampled gear-train controller (|p| Ts <= 0.5 would need Ts <= 0.5 ns), and small enough
/// that the surface polynomial of a long train stays finite.
pub const MAX_RATE: f64 = 1.0e9;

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
    let mut errors = Vec::new();
    if let Ok(root) = serde_saphyr::from_str_with_options::<S<Node>>(text, options(true)) {
        unknown_keys(&root, Shape::Struct(Ty::Model), "", file, &mut errors);
    }
    // A wrong scalar stops serde: it is reported, replaced by a placeholder and the file read
    // again, so that every wrong number is reported at once.
    let mut work = Patched::new(text);
    let mut validate = true;
    // Each reading costs two parses (the model and the key path of its error): bounded to
    // REREAD_BYTES of text in all, a few readings of a 1 MiB file, a hundred of a model.
    let mut reread = REREAD_BYTES;
    // A missing key is inserted with a placeholder value (the first of MISSING_PLACEHOLDERS
    // that its type reads) so that the rest of the file is read too: (the value's location and
    // byte offset, the candidate tried).
    let mut inserted: Option<(Loc, usize, usize)> = None;
    let raw = loop {
        match serde_saphyr::from_str_with_options::<S<RawModel>>(&work.text, options(false)) {
            Ok(raw) => break Some(raw),
            Err(e) => {
                let mut err = yaml_error(&e, &work.text, file);
                let at = err.loc;
                reread = reread.saturating_sub(2 * text.len());
                if let Some((vloc, from, tried)) = inserted
                    && at.line == vloc.line
                    && at.column >= vloc.column
                {
                    // The placeholder's type is wrong: the next one, or stop.
                    let next = tried + 1;
                    match MISSING_PLACEHOLDERS.get(next) {
                        Some(value) if reread > 0 => {
                            work.set(vloc, from, MISSING_PLACEHOLDERS[tried], value);
                            inserted = Some((vloc, from, next));
                            continue;
                        }
                        _ => break None,
                    }
                }
                inserted = None;
                err.loc = work.original(at);
                if err.message.starts_with("missing key") {
                    // The name from the message: the key path is empty when the file cannot
                    // be walked (a second document, say).
                    let key = err.message.split('`').nth(1).unwrap_or_default().to_owned();
                    let again = errors.contains(&err);
                    if !again {
                        errors.push(err);
                    }
                    // The placeholder would only cause further, false errors in validation.
                    validate = false;
                    if again || key.is_empty() || errors.len() >= MAX_ERRORS || reread == 0 {
                        break None;
                    }
                    match work.insert_key(at, &key, MISSING_PLACEHOLDERS[0]) {
                        Some((vloc, from)) => inserted = Some((vloc, from, 0)),
                        None => break None,
                    }
                    continue;
                }
                let placeholder = if err.message.starts_with("expected a number") {
                    // `.nan` is refused by validation at the same place, without consequences
                    // elsewhere.
                    Some(".nan")
                } else if err.message.starts_with("expected a whole number") {
                    validate = false;
                    Some("0")
                } else {
                    None
                };
                let again = errors.contains(&err);
                if !again {
                    errors.push(err);
                }
                let patched = match placeholder {
                    Some(p) if !again && errors.len() < MAX_ERRORS && reread > 0 => {
                        work.replace(at, p)
                    }
                    _ => false,
                };
                if !patched {
                    break None;
                }
            }
        }
    };
    if let (Some(raw), true) = (raw, validate) {
        let mut ctx = validate::Ctx::new(file, &work.text);
        let model = ctx.model(&raw);
        let found = ctx.into_errors();
        match model {
            Some(m) if found.is_empty() && errors.is_empty() => return Ok(m),
            _ => {}
        }
        for mut e in found {
            e.loc = work.original(e.loc);
            if !work.placeholders.contains(&e.loc) {
                errors.push(e);
            }
        }
    }
    if errors.is_empty() {
        errors.push(ModelError::new(
            file,
            Loc::default(),
            "",
            "the model is invalid (internal: no error was recorded)",
        ));
    }
    errors.sort_by_key(|e| e.loc);
    Err(ModelErrors::new(errors))
}

/// The values tried, in turn, for a missing key inserted to read on: a number, a name, a
/// list, a mapping, a pair (radii).
const MISSING_PLACEHOLDERS: [&str; 5] = [".nan", "x", "[]", "{}", "[.nan, .nan]"];

/// At most this many unknown keys and wrong scalars are listed (a generated file could have
/// thousands).
const MAX_ERRORS: usize = 100;

/// The text the loader parses again to find further wrong scalars, in bytes.
const REREAD_BYTES: usize = 16 * MAX_FILE_BYTES as usize;

/// The model text with wrong scalars replaced by placeholders, and the way back to the
/// locations of the original text.
struct Patched {
    text: String,
    /// Each edit in the order made, in the locations of the text it was made in.
    edits: Vec<Edit>,
    /// The original locations of the placeholders.
    placeholders: Vec<Loc>,
}

impl Patched {
    fn new(text: &str) -> Self {
        Patched {
            text: text.to_owned(),
            edits: Vec::new(),
            placeholders: Vec::new(),
        }
    }

    /// Replaces the plain scalar at `at` with `placeholder`; false when there is none (a quoted
    /// scalar, a collection, or a place off the text).
    fn replace(&mut self, at: Loc, placeholder: &str) -> bool {
        let old = scalar_at(&self.text, at);
        if old.is_empty() || old.starts_with(['"', '\'', '|', '>', '&', '*', '!']) {
            return false;
        }
        let Some(start) = line_start(&self.text, at.line) else {
            return false;
        };
        let Some((col, _)) = self.text[start..]
            .char_indices()
            .nth((at.column as usize).saturating_sub(1))
        else {
            return false;
        };
        let from = start + col;
        if !self.text[from..].starts_with(&old) {
            return false;
        }
        self.placeholders.push(self.original(at));
        self.text.replace_range(from..from + old.len(), placeholder);
        let delta = placeholder.chars().count() as i64 - old.chars().count() as i64;
        self.edits.push(Edit::Column(at, delta));
        true
    }

    /// The byte offset of `loc` (1-based line and column in characters).
    fn offset(&self, loc: Loc) -> Option<usize> {
        let start = line_start(&self.text, loc.line)?;
        let (col, _) = self.text[start..]
            .char_indices()
            .nth((loc.column as usize).checked_sub(1)?)?;
        Some(start + col)
    }

    /// Inserts the entry `key: value` into the mapping whose first key (or `{`) is at `at`, where
    /// serde found `key` missing: in a flow mapping before its first entry, in a block mapping
    /// on a line of its own at the mapping's column. Returns the inserted value's location and
    /// byte offset, for [`Patched::set`].
    fn insert_key(&mut self, at: Loc, key: &str, value: &str) -> Option<(Loc, usize)> {
        let from = self.offset(at)?;
        let before = self.text[..from].trim_end_matches([' ', '\t']);
        let entry = format!("{key}: ");
        let width = entry.chars().count() as u32;
        if self.text[from..].starts_with('{') {
            // A flow mapping: the entry first after `{` (followed by `,` unless it is empty).
            let inner = Loc {
                line: at.line,
                column: at.column + 1,
            };
            let empty = self.text[from + 1..].trim_start().starts_with('}');
            let text = format!("{entry}{value}{}", if empty { "" } else { ", " });
            self.text.insert_str(from + 1, &text);
            self.edits
                .push(Edit::Column(inner, text.chars().count() as i64));
            return Some((
                Loc {
                    line: at.line,
                    column: inner.column + width,
                },
                from + 1 + entry.len(),
            ));
        }
        if before.ends_with(['{', ',']) {
            let text = format!("{entry}{value}, ");
            self.text.insert_str(from, &text);
            self.edits
                .push(Edit::Column(at, text.chars().count() as i64));
        } else {
            // A block mapping: the line is split at its first key, which moves to the next
            // line at the same column.
            let pad = " ".repeat((at.column as usize).saturating_sub(1));
            self.text
                .insert_str(from, &format!("{entry}{value}\n{pad}"));
            self.edits.push(Edit::Split(at));
        }
        Some((
            Loc {
                line: at.line,
                column: at.column + width,
            },
            from + entry.len(),
        ))
    }

    /// Replaces the `old` text at byte offset `from` (location `at`) by `value`.
    fn set(&mut self, at: Loc, from: usize, old: &str, value: &str) {
        self.text.replace_range(from..from + old.len(), value);
        let delta = value.chars().count() as i64 - old.chars().count() as i64;
        self.edits.push(Edit::Column(at, delta));
    }

    /// The location in the original text of `loc` in the patched one.
    fn original(&self, mut loc: Loc) -> Loc {
        for edit in self.edits.iter().rev() {
            match *edit {
                Edit::Column(at, delta) => {
                    if loc.line == at.line && loc.column > at.column {
                        let col = (i64::from(loc.column) - delta).max(i64::from(at.column));
                        loc.column = u32::try_from(col).unwrap_or(at.column);
                    }
                }
                Edit::Split(at) => {
                    if loc.line > at.line + 1 {
                        loc.line -= 1;
                    } else if loc.line == at.line + 1 {
                        loc.line = at.line;
                    } else if loc.line == at.line && loc.column >= at.column {
                        loc = at;
                    }
                }
            }
        }
        loc
    }
}

/// One edit of [`Patched`].
#[derive(Clone, Copy, Debug)]
enum Edit {
    /// The text after this place on its line changed length by so many characters.
    Column(Loc, i64),
    /// A line was inserted here: the text from this place on moved to the next line, at the
    /// same column.
    Split(Loc),
}

/// The byte offset at which 1-based line `line` starts.
fn line_start(text: &str, line: u32) -> Option<usize> {
    if line == 0 {
        return None;
    }
    if line == 1 {
        return Some(0);
    }
    text.match_indices('\n')
        .nth(line as usize - 2)
        .map(|(i, _)| i + 1)
}

/// Reports every key of a mapping that its struct does not have (serde skips them), walking
/// the plain YAML tree along the raw structs.
fn unknown_keys(node: &S<Node>, shape: Shape, path: &str, file: &str, out: &mut Vec<ModelError>) {
    let join = |k: &str| {
        if path.is_empty() {
            k.to_owned()
        } else {
            format!("{path}.{k}")
        }
    };
    match (shape, &node.value) {
        (Shape::Struct(ty), Node::Map(entries)) => {
            for (k, v) in entries {
                let name = k.value.0.as_str();
                if ty.keys().contains(&name) {
                    unknown_keys(v, ty.child(name), &join(name), file, out);
                } else if out.len() < MAX_ERRORS {
                    let keys = ty.keys();
                    let expected = match keys {
                        [one] => format!("expected `{one}`"),
                        _ => format!("expected one of {}", validate::list(keys)),
                    };
                    out.push(ModelError::new(
                        file,
                        validate::loc_of(k),
                        join(name),
                        format!("unknown key `{name}`; {expected}"),
                    ));
                }
            }
        }
        (Shape::Names(ty), Node::Map(entries)) => {
            for (k, v) in entries {
                unknown_keys(v, Shape::Struct(ty), &join(&k.value.0), file, out);
            }
        }
        (Shape::List(ty), Node::Seq(items)) => {
            for (i, x) in items.iter().enumerate() {
                unknown_keys(x, Shape::Struct(ty), &format!("{path}[{i}]"), file, out);
            }
        }
        _ => {}
    }
}

impl Model {
    /// The order n of the normal form when it is known before derivation (see
    /// [`order_hint`]).
    pub fn order_hint(&self) -> Option<usize> {
        order_hint(&self.plant)
    }

    /// How the body `name` moves ([`Motion::Rotary`] for a body that is not a train's, and
    /// for every coordinate of `equations:` and a normal form).
    pub fn motion_of(&self, name: &str) -> Motion {
        match &self.plant {
            Plant::Train(t) => t
                .bodies
                .iter()
                .find(|b| b.name.value == name)
                .map_or(Motion::Rotary, |b| b.motion),
            _ => Motion::Rotary,
        }
    }

    /// How the output moves: the units of y, e and the reference.
    pub fn output_motion(&self) -> Motion {
        match &self.plant {
            Plant::Train(t) => self.motion_of(&t.output.value),
            _ => Motion::Rotary,
        }
    }

    /// How the input moves: the unit of u (N m, or N for a linear motor).
    pub fn input_motion(&self) -> Motion {
        match &self.plant {
            Plant::Train(t) => self.motion_of(&t.input.value),
            _ => Motion::Rotary,
        }
    }
}

/// Parser options: strict duplicate keys and a small budget (`for_paths`: the permissive
/// variant used only to find the key path of an error).
fn options(for_paths: bool) -> Options {
    let mut budget = Budget::default();
    budget.max_events = MAX_EVENTS;
    budget.max_aliases = MAX_ANCHORS;
    budget.max_anchors = MAX_ANCHORS;
    budget.max_nodes = MAX_NODES;
    budget.max_depth = MAX_DEPTH;
    budget.max_documents = 1;
    budget.max_total_scalar_bytes = MAX_FILE_BYTES as usize;
    budget.max_recorded_anchor_events = 20_000;
    budget.max_recorded_anchor_bytes = 1024 * 1024;
    let mut o = Options::default();
    o.budget = Some(budget);
    o.alias_limits.max_total_replayed_events = MAX_REPLAYED_EVENTS;
    o.alias_limits.max_replay_stack_depth = 16;
    o.alias_limits.max_alias_expansions_per_anchor = 1_000;
    o.non_finite_float_policy = NonFiniteFloatPolicy::PassThrough;
    // Comments are read and checked as YAML, but not kept: a long comment block is no cost.
    o.emit_comments = false;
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
    let (message, missing) = match limit_message(e) {
        Some(m) => (m, None),
        None => rephrase(core, &scalar_at(text, loc)),
    };
    let key = if loc.line > 0 {
        key_path(text, loc, missing.as_deref())
    } else {
        String::new()
    };
    ModelError::new(file, loc, key, message)
}

/// The loader's limits (see [`options`]), as many as a model file of a few KiB never comes
/// near.
const MAX_EVENTS: usize = 200_000;
const MAX_NODES: usize = 100_000;
const MAX_DEPTH: usize = 64;
const MAX_ANCHORS: usize = 1_000;
const MAX_REPLAYED_EVENTS: usize = 20_000;

/// Which of the parser's limits a file breached, in words, if it breached one.
fn limit_message(e: &serde_saphyr::Error) -> Option<String> {
    use serde_saphyr::Error as E;
    use serde_saphyr::budget::BudgetBreach as B;
    let mut e = e;
    while let E::AliasError { error, .. } | E::WithSnippet { error, .. } = e {
        e = error;
    }
    let aliases = || {
        format!(
            "refused: the aliases (`*name`) expand to more than {MAX_REPLAYED_EVENTS} YAML \
             events; a model needs no large alias expansions"
        )
    };
    Some(match e {
        E::Budget { breach, .. } => match breach {
            B::Documents { .. } => "a model file holds one YAML document; this is the start of \
                                    a second one (`---` or `...`): split the file or remove it"
                .to_owned(),
            B::Events { .. } => format!(
                "refused: the file has more than {MAX_EVENTS} YAML events (values, keys, \
                 collections); a model has a few hundred"
            ),
            B::Nodes { .. } => format!(
                "refused: the file has more than {MAX_NODES} YAML nodes; a model has a few \
                 hundred"
            ),
            B::Depth { .. } => format!(
                "refused: the file nests collections deeper than {MAX_DEPTH} levels; a model \
                 nests a few"
            ),
            B::Aliases { .. } | B::Anchors { .. } | B::AliasAnchorRatio { .. } => format!(
                "refused: the file has more than {MAX_ANCHORS} anchors (`&name`) or aliases \
                 (`*name`), or many more aliases than anchors; a model needs few"
            ),
            B::RecordedAnchorEvents { .. } | B::RecordedAnchorBytes { .. } => {
                "refused: the anchored (`&name`) collections are too large to be reused; a \
                 model needs no large anchors"
                    .to_owned()
            }
            B::ScalarBytes { .. } => format!(
                "refused: the text of the values totals more than {} KiB",
                MAX_FILE_BYTES / 1024
            ),
            other => format!("refused: the file exceeds a limit of the YAML parser ({other:?})"),
        },
        E::AliasReplayLimitExceeded { .. }
        | E::AliasExpansionLimitExceeded { .. }
        | E::AliasReplayStackDepthExceeded { .. }
        | E::AliasReplayCounterOverflow { .. } => aliases(),
        _ => return None,
    })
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
