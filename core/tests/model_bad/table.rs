//! The table of bad models: the base models, the row helpers, and the rows.

/// A valid first-order model given in normal form (7 lines).
pub(crate) const NF: &str = "\
name: m
description: d
parameters:
  a: { nominal: 1, range: [0, 2] }
normal_form: { order: 1, theta_f: [a], theta_g: 1 }
disturbance: { bound: 0.1 }
controller: { surface: { coefficients: [] }, switching: { gain: 1 }, adaptation: { gain: 1 }, sample_time: 0.001 }
";

/// A valid two-body train (order 4).
pub(crate) const TRAIN: &str = "\
name: m
description: d
parameters:
  J1: { value: 1 }
  J2: { value: 2 }
  k: { nominal: 3, range: [2, 4] }
train:
  bodies:
    - { name: w1, inertia: J1 }
    - { name: w2, inertia: J2 }
  couplings:
    - { kind: shaft, from: w1, to: w2, stiffness: k }
  input: w1
  output: w2
disturbance: { bound: 0.1 }
controller: { surface: { poles: [-1, -1, -1] }, switching: { gain: 1 }, adaptation: { gain: 1 }, sample_time: 0.001 }
";

/// A valid one-coordinate model given as equations.
pub(crate) const EQ: &str = "\
name: m
description: d
parameters:
  J: { value: 1 }
equations:
  coordinates: [x]
  input: u
  output: x
  equations: [\"J*x'' = u\"]
disturbance: { bound: 0.1 }
controller: { surface: { poles: [-1] }, switching: { gain: 1 }, adaptation: { gain: 1 }, sample_time: 0.001 }
";

/// `scenarios:` appended to NF.
pub(crate) fn nf_with(scenario: &str) -> String {
    format!("{NF}scenarios:\n  s: {scenario}\n")
}

pub(crate) struct Row {
    pub(crate) what: &'static str,
    pub(crate) yaml: String,
    pub(crate) line: u32,
    /// The error's column is where this text starts on `line` (plus `offset`).
    pub(crate) marker: &'static str,
    pub(crate) offset: u32,
    pub(crate) key: &'static str,
    pub(crate) message: &'static str,
}

pub(crate) fn edit(base: &str, from: &str, to: &str) -> String {
    assert!(base.contains(from), "`{from}` not in base");
    base.replacen(from, to, 1)
}

/// `at` is `(line, marker)` or `(line, marker, offset)` spelled as a tuple of the first two.
pub(crate) fn row(
    what: &'static str,
    yaml: String,
    (line, marker): (u32, &'static str),
    key: &'static str,
    message: &'static str,
) -> Row {
    Row {
        what,
        yaml,
        line,
        marker,
        offset: 0,
        key,
        message,
    }
}

/// Like [`row`] with the column `offset` characters after the marker.
pub(crate) fn row_off(
    what: &'static str,
    yaml: String,
    (line, marker, offset): (u32, &'static str, u32),
    key: &'static str,
    message: &'static str,
) -> Row {
    Row {
        offset,
        ..row(what, yaml, (line, marker), key, message)
    }
}

/// The 1-based character column of `marker` on line `line` of `yaml`.
pub(crate) fn column_of(yaml: &str, line: u32, marker: &str) -> u32 {
    let text = yaml.lines().nth(line as usize - 1).unwrap();
    let byte = text
        .find(marker)
        .unwrap_or_else(|| panic!("`{marker}` not on line {line}: {text}"));
    text[..byte].chars().count() as u32 + 1
}
