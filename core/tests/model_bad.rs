//! A table of bad models: each row names the line, column, key path and a substring of the
//! first error (in file order). Plus: several errors at once, the alias bomb, and a proptest
//! that no input makes the loader panic.
#![allow(clippy::unwrap_used)]

use gearforge_core::model::{ModelErrors, load_str};
use proptest::prelude::*;

/// A valid first-order model given in normal form (7 lines).
const NF: &str = "\
name: m
description: d
parameters:
  a: { nominal: 1, range: [0, 2] }
normal_form: { order: 1, theta_f: [a], theta_g: 1 }
disturbance: { bound: 0.1 }
controller: { surface: { coefficients: [] }, switching: { gain: 1 }, adaptation: { gain: 1 }, sample_time: 0.001 }
";

/// A valid two-body train (order 4).
const TRAIN: &str = "\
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
const EQ: &str = "\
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
fn nf_with(scenario: &str) -> String {
    format!("{NF}scenarios:\n  s: {scenario}\n")
}

struct Row {
    what: &'static str,
    yaml: String,
    line: u32,
    /// The error's column is where this text starts on `line` (plus `offset`).
    marker: &'static str,
    offset: u32,
    key: &'static str,
    message: &'static str,
}

fn edit(base: &str, from: &str, to: &str) -> String {
    assert!(base.contains(from), "`{from}` not in base");
    base.replacen(from, to, 1)
}

/// `at` is `(line, marker)` or `(line, marker, offset)` spelled as a tuple of the first two.
fn row(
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
fn row_off(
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
fn column_of(yaml: &str, line: u32, marker: &str) -> u32 {
    let text = yaml.lines().nth(line as usize - 1).unwrap();
    let byte = text
        .find(marker)
        .unwrap_or_else(|| panic!("`{marker}` not on line {line}: {text}"));
    text[..byte].chars().count() as u32 + 1
}

fn rows() -> Vec<Row> {
    let sc = nf_with;
    vec![
        row(
            "malformed yaml: unclosed quote",
            edit(NF, "description: d", "description: \"d"),
            (2, "\"d"),
            "",
            "unclosed quote",
        ),
        row_off(
            "malformed yaml: mapping in a plain scalar",
            edit(NF, "description: d", "description: d\n  - x: : y"),
            (3, "x:", 1),
            "",
            "mapping values are not allowed",
        ),
        row(
            "unknown top-level key",
            edit(NF, "description: d", "description: d\ncolour: red"),
            (3, "colour"),
            "colour",
            "unknown key `colour`; expected one of `name`, `description`",
        ),
        row(
            "unknown nested key",
            edit(NF, "{ gain: 1 }", "{ gain: 1, colour: 2 }"),
            (7, "colour"),
            "controller.switching.colour",
            "unknown key `colour`; expected one of `gain`, `function`, `width`",
        ),
        row(
            "missing top-level key",
            edit(NF, "description: d\n", ""),
            (1, "name"),
            "description",
            "missing key `description`",
        ),
        row(
            "missing nested key",
            edit(NF, ", sample_time: 0.001", ""),
            (7, "{ surface"),
            "controller.sample_time",
            "missing key `sample_time`",
        ),
        row(
            "duplicate key",
            edit(NF, "name: m", "name: m\nname: n"),
            (2, "name"),
            "name",
            "duplicate key `name`",
        ),
        row(
            "duplicate parameter",
            edit(NF, "parameters:", "parameters:\n  a: { value: 1 }"),
            (5, "a:"),
            "parameters.a",
            "duplicate key `a`",
        ),
        row(
            "undeclared parameter",
            edit(NF, "[a]", "[b]"),
            (5, "b]"),
            "normal_form.theta_f[0]",
            "unknown symbol `b` in `b`; only declared parameters may appear here (`a`)",
        ),
        row(
            "coupling to a missing body",
            edit(TRAIN, "to: w2", "to: w3"),
            (12, "w3"),
            "train.couplings[0].to",
            "no body `w3`; the bodies are `w1`, `w2`",
        ),
        row(
            "input is a missing body",
            edit(TRAIN, "input: w1", "input: w9"),
            (13, "w9"),
            "train.input",
            "no body `w9`",
        ),
        row_off(
            "coupling from == to",
            edit(TRAIN, "to: w2", "to: w1"),
            (12, "to: w1", 4),
            "train.couplings[0].to",
            "two different bodies, but both ends are `w1`",
        ),
        row(
            "input == output",
            edit(TRAIN, "output: w2", "output: w1"),
            (14, "w1"),
            "train.output",
            "nothing to derive",
        ),
        row(
            "negative inertia (value)",
            edit(TRAIN, "J1: { value: 1 }", "J1: { value: -1 }"),
            (9, "J1"),
            "train.bodies[0].inertia",
            "the inertia `J1` must be > 0, but it is -1 at the nominal",
        ),
        row(
            "inertia not positive over the range",
            edit(
                TRAIN,
                "J1: { value: 1 }",
                "J1: { nominal: 1, range: [-1, 2] }",
            ),
            (9, "J1"),
            "train.bodies[0].inertia",
            "must be > 0 for every parameter value in the ranges",
        ),
        row(
            "zero radius",
            edit(
                TRAIN,
                "{ kind: shaft, from: w1, to: w2, stiffness: k }",
                "{ kind: mesh, from: w1, to: w2, radii: [J1, \"J2 - 2\"], stiffness: k }",
            ),
            (12, "\"J2 - 2\""),
            "train.couplings[0].radii[1]",
            "the radius `J2 - 2` must be > 0, but it is 0",
        ),
        row(
            "range lo > hi",
            edit(NF, "[0, 2]", "[2, 0]"),
            (4, "[2, 0]"),
            "parameters.a.range",
            "the range is empty: lo = 2 > hi = 0",
        ),
        row(
            "nominal outside range",
            edit(NF, "nominal: 1", "nominal: 3"),
            (4, "3,"),
            "parameters.a.nominal",
            "the nominal value 3 lies outside the range [0, 2]",
        ),
        row(
            ".nan",
            edit(NF, "bound: 0.1", "bound: .nan"),
            (6, ".nan"),
            "disturbance.bound",
            "`.nan` is not a finite number",
        ),
        row(
            ".inf",
            edit(NF, "sample_time: 0.001", "sample_time: .inf"),
            (7, ".inf"),
            "controller.sample_time",
            "`.inf` is not a finite number",
        ),
        row(
            "-.inf in a range",
            edit(NF, "[0, 2]", "[-.inf, 2]"),
            (4, "-.inf"),
            "parameters.a.range[0]",
            "`-.inf` is not a finite number",
        ),
        row(
            "uppercase model name",
            edit(NF, "name: m", "name: Model"),
            (1, "Model"),
            "name",
            "`Model` is not a valid model name",
        ),
        row(
            "model name with a leading digit",
            edit(NF, "name: m", "name: 2m"),
            (1, "2m"),
            "name",
            "`2m` is not a valid model name",
        ),
        row(
            "parameter name with a leading digit",
            edit(NF, "parameters:", "parameters:\n  2a: { value: 1 }"),
            (4, "2a"),
            "parameters.2a",
            "`2a` is not a valid name",
        ),
        row(
            "C keyword as a parameter name",
            edit(NF, "parameters:", "parameters:\n  int: { value: 1 }"),
            (4, "int"),
            "parameters.int",
            "`int` is a C keyword",
        ),
        row(
            "Rust keyword as the model name",
            edit(NF, "name: m", "name: fn"),
            (1, "fn"),
            "name",
            "`fn` is a Rust keyword",
        ),
        row(
            "reserved name t",
            edit(NF, "parameters:", "parameters:\n  t: { value: 1 }"),
            (4, "t:"),
            "parameters.t",
            "`t` is reserved",
        ),
        row(
            "names differing only in case",
            edit(TRAIN, "  k: {", "  j1: { value: 1 }\n  k: {"),
            (6, "j1"),
            "parameters.j1",
            "`j1` differs from the parameter `J1` (line 4) only in case",
        ),
        row(
            "body named like a parameter",
            edit(&edit(TRAIN, "name: w2", "name: k"), "to: w2", "to: k")
                .replace("output: w2", "output: k"),
            (10, "k,"),
            "train.bodies[1].name",
            "`k` is already declared as a parameter (line 6)",
        ),
        row(
            "unparseable quoted expression: column inside",
            edit(TRAIN, "stiffness: k }", "stiffness: \"k*(J1 + \" }"),
            (12, "\" }"),
            "train.couplings[0].stiffness",
            "cannot parse expression `k*(J1 +`: expected a number, a name or `(`, found the end",
        ),
        row(
            "unparseable plain expression: column inside",
            edit(TRAIN, "inertia: J1 }", "inertia: J1 * * 2 }"),
            (9, "* 2"),
            "train.bodies[0].inertia",
            "expected an operand before `*`",
        ),
        row(
            "unknown function",
            edit(NF, "theta_g: 1", "theta_g: \"sinh(a)\""),
            (5, "sinh"),
            "normal_form.theta_g",
            "unknown function `sinh`",
        ),
        row(
            "disconnected chain",
            edit(
                TRAIN,
                "    - { name: w2, inertia: J2 }",
                "    - { name: w2, inertia: J2 }\n    - { name: w3, inertia: J2 }",
            ),
            (11, "w3"),
            "train.bodies[2]",
            "not connected to the input `w1` through couplings: `w3`",
        ),
        row(
            "two plant descriptions",
            edit(
                NF,
                "disturbance:",
                "train: { bodies: [], input: a, output: b }\ndisturbance:",
            ),
            (6, "{ bodies"),
            "train",
            "`train` given together with `normal_form`; give exactly one of",
        ),
        row(
            "no plant description",
            edit(
                NF,
                "normal_form: { order: 1, theta_f: [a], theta_g: 1 }\n",
                "",
            ),
            (1, "name"),
            "",
            "the model has no plant; give exactly one of `train`, `equations` or `normal_form`",
        ),
        row(
            "bad coupling kind",
            edit(TRAIN, "kind: shaft", "kind: belt"),
            (12, "belt"),
            "train.couplings[0].kind",
            "unknown coupling kind `belt`; expected one of `mesh`, `shaft`, `rigid_mesh`",
        ),
        row(
            "mesh without radii",
            edit(TRAIN, "kind: shaft", "kind: mesh"),
            (12, "{ kind"),
            "train.couplings[0].radii",
            "a `mesh` coupling needs `radii`",
        ),
        row_off(
            "mesh with a rigid_mesh field",
            edit(
                TRAIN,
                "kind: shaft, from: w1, to: w2, stiffness: k",
                "kind: mesh, from: w1, to: w2, radii: [J1, J2], stiffness: k, ratio: J1",
            ),
            (12, "ratio: J1", 7),
            "train.couplings[0].ratio",
            "a `mesh` coupling has no `ratio`",
        ),
        row(
            "bad switching function",
            edit(NF, "{ gain: 1 }", "{ gain: 1, function: bang }"),
            (7, "bang"),
            "controller.switching.function",
            "unknown value `bang`; expected one of `sign`, `saturation`, `tanh`",
        ),
        row(
            "saturation without width",
            edit(NF, "{ gain: 1 }", "{ gain: 1, function: saturation }"),
            (7, "{ gain: 1, function"),
            "controller.switching.width",
            "`function: saturation` needs a boundary-layer `width` > 0",
        ),
        row_off(
            "non-positive switching gain",
            edit(NF, "{ gain: 1 }", "{ gain: 0 }"),
            (7, "gain: 0", 6),
            "controller.switching.gain",
            "must be > 0, found 0",
        ),
        row(
            "equation without `=`",
            edit(EQ, "J*x'' = u", "J*x'' - u"),
            (9, "\"J"),
            "equations.equations[0]",
            "exactly one `=` (found 0)",
        ),
        row(
            "equation with two `=`",
            edit(EQ, "J*x'' = u", "J*x'' = u = 0"),
            (9, "\"J"),
            "equations.equations[0]",
            "exactly one `=` (found 2)",
        ),
        row(
            "wrong number of equations",
            edit(EQ, "[x]", "[x, y]"),
            (9, "[\"J"),
            "equations.equations",
            "2 coordinates need 2 equations (one per coordinate), found 1",
        ),
        row(
            "output not a coordinate",
            edit(EQ, "output: x", "output: z"),
            (8, "z"),
            "equations.output",
            "the output `z` is not a coordinate; expected one of `x`",
        ),
        row(
            "derivative of a parameter",
            edit(EQ, "J*x'' = u", "J'*x'' = u"),
            (9, "\"J"),
            "equations.equations[0]",
            "only allowed on a coordinate (`x`), found `(J)'`",
        ),
        row(
            "parse error in an equation's right-hand side",
            edit(EQ, "J*x'' = u", "J*x'' = u +"),
            (9, "\"]"),
            "equations.equations[0]",
            "cannot parse expression `u +`",
        ),
        row(
            "derivative outside equations",
            edit(NF, "[a]", "[\"a'\"]"),
            (5, "\"a'"),
            "normal_form.theta_f[0]",
            "only allowed in `equations`",
        ),
        row(
            "theta_f length mismatch",
            edit(NF, "order: 1", "order: 2"),
            (5, "[a]"),
            "normal_form.theta_f",
            "theta_f needs exactly `order` = 2 expressions",
        ),
        row(
            "order zero",
            edit(NF, "order: 1, theta_f: [a]", "order: 0, theta_f: []"),
            (5, "0,"),
            "normal_form.order",
            "the order must be at least 1, found 0",
        ),
        row(
            "surface of the wrong length",
            edit(TRAIN, "[-1, -1, -1]", "[-1, -1]"),
            (16, "[-1, -1]"),
            "controller.surface.poles",
            "the plant has order 4, so the surface needs 3 poles, found 2",
        ),
        row(
            "non-finite pole",
            edit(TRAIN, "[-1, -1, -1]", "[-1, .nan, -1]"),
            (16, ".nan"),
            "controller.surface.poles[1]",
            "`.nan` is not a finite number",
        ),
        row(
            "poles and coefficients",
            edit(
                NF,
                "{ coefficients: [] }",
                "{ coefficients: [], poles: [] }",
            ),
            (7, "[], poles"),
            "controller.surface.coefficients",
            "give either `poles` or `coefficients`, not both",
        ),
        row(
            "gain matrix not square",
            edit(
                NF,
                "adaptation: { gain: 1 }",
                "adaptation: { gain: [[1, 0], [0]] }",
            ),
            (7, "[0]]"),
            "controller.adaptation.gain[1]",
            "a gain matrix must be square: 2 rows, but row 1 has 1 entries",
        ),
        row(
            "bad scenario reference kind",
            sc("{ duration: 1, reference: { kind: square, amplitude: 1 } }"),
            (9, "square"),
            "scenarios.s.reference.kind",
            "unknown reference kind `square`; expected one of `sine`, `smooth_step`, `expression`",
        ),
        row(
            "sine without frequency",
            sc("{ duration: 1, reference: { kind: sine, amplitude: 1 } }"),
            (9, "{ kind"),
            "scenarios.s.reference.frequency",
            "a `sine` reference needs `frequency`",
        ),
        row(
            "reference expression with a parameter",
            sc("{ duration: 1, reference: { kind: expression, expr: \"a*t\" } }"),
            (9, "\"a*t"),
            "scenarios.s.reference.expr",
            "unknown symbol `a` in `a*t`; only the time `t`",
        ),
        row(
            "truth for an undeclared parameter",
            sc(
                "{ duration: 1, reference: { kind: sine, amplitude: 1, frequency: 1 }, truth: { zz: 1 } }",
            ),
            (9, "zz"),
            "scenarios.s.truth.zz",
            "`zz` is not a declared parameter",
        ),
        row(
            "initial state of the wrong length",
            sc(
                "{ duration: 1, reference: { kind: sine, amplitude: 1, frequency: 1 }, initial_state: [0, 0] }",
            ),
            (9, "[0, 0]"),
            "scenarios.s.initial_state",
            "the initial state needs 1 numbers",
        ),
        row(
            "physical plant of a normal form",
            sc(
                "{ duration: 1, reference: { kind: sine, amplitude: 1, frequency: 1 }, plant: physical }",
            ),
            (9, "physical"),
            "scenarios.s.plant",
            "`plant: physical` needs a `train` or `equations`",
        ),
        row(
            "step longer than the sample time",
            sc(
                "{ duration: 1, step: 0.01, reference: { kind: sine, amplitude: 1, frequency: 1 } }",
            ),
            (9, "0.01"),
            "scenarios.s.step",
            "exceeds the sample time",
        ),
        row(
            "duration shorter than the sample time",
            sc("{ duration: 0.0001, reference: { kind: sine, amplitude: 1, frequency: 1 } }"),
            (9, "0.0001"),
            "scenarios.s.duration",
            "shorter than one controller sample time",
        ),
        row(
            "backlash in a normal-form scenario",
            sc(
                "{ duration: 1, reference: { kind: sine, amplitude: 1, frequency: 1 }, backlash: [{ coupling: 0, width: 0.1 }] }",
            ),
            (9, "{ coupling"),
            "scenarios.s.backlash[0]",
            "only in the physical train",
        ),
        row(
            "wrong scalar type",
            edit(NF, "order: 1", "order: one"),
            (5, "one"),
            "normal_form.order",
            "expected a whole number, found `one`",
        ),
        row(
            "null where a string is needed",
            edit(NF, "description: d", "description: ~"),
            (2, "~"),
            "description",
            "expected a string or a number, found nothing (null)",
        ),
    ]
}

fn first_error(yaml: &str) -> ModelErrors {
    match load_str(yaml, "bad.yaml") {
        Ok(_) => panic!("loaded but should not:\n{yaml}"),
        Err(e) => e,
    }
}

#[test]
fn bases_are_valid() {
    for base in [NF, TRAIN, EQ] {
        load_str(base, "base.yaml").unwrap_or_else(|e| panic!("{e}\n{base}"));
    }
}

#[test]
fn bad_model_table() {
    let rows = rows();
    assert!(rows.len() >= 35);
    let mut failures = Vec::new();
    for r in &rows {
        let errs = first_error(&r.yaml);
        let e = &errs.errors[0];
        let column = column_of(&r.yaml, r.line, r.marker) + r.offset;
        let ok = e.file == "bad.yaml"
            && (e.loc.line, e.loc.column) == (r.line, column)
            && e.key == r.key
            && e.message.contains(r.message)
            && !e.message.contains('\n')
            && e.message.chars().next().is_some_and(|c| !c.is_uppercase());
        if !ok {
            failures.push(format!(
                "{}: expected {}:{} `{}` ~ `{}`\n   got {}",
                r.what, r.line, column, r.key, r.message, errs
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn display_is_file_line_col_key_message() {
    let errs = first_error(&edit(NF, "[a]", "[b]"));
    assert_eq!(
        errs.to_string(),
        "bad.yaml:5:36: normal_form.theta_f[0]: unknown symbol `b` in `b`; only declared \
         parameters may appear here (`a`)"
    );
}

#[test]
fn all_independent_errors_are_reported() {
    let yaml = edit(
        &edit(&edit(TRAIN, "name: m", "name: M"), "to: w2", "to: w3"),
        "bound: 0.1",
        "bound: -1",
    );
    let errs = first_error(&yaml);
    let got: Vec<(u32, &str)> = errs.iter().map(|e| (e.loc.line, e.key.as_str())).collect();
    assert_eq!(
        got,
        [
            (1, "name"),
            (12, "train.couplings[0].to"),
            (15, "disturbance.bound")
        ],
        "{errs}"
    );
    assert_eq!(errs.to_string().lines().count(), 3);
}

#[test]
fn alias_bomb_is_refused_quickly() {
    // The classic "billion laughs": 9 levels of 9 aliases (9^9 nodes when expanded).
    let mut yaml = String::from(
        "name: m\ndescription: d\nbomb:\n  a0: &a0 [\"lol\", \"lol\", \"lol\", \"lol\", \"lol\", \"lol\", \"lol\", \"lol\", \"lol\"]\n",
    );
    for i in 1..10 {
        let p = i - 1;
        yaml.push_str(&format!(
            "  a{i}: &a{i} [*a{p}, *a{p}, *a{p}, *a{p}, *a{p}, *a{p}, *a{p}, *a{p}, *a{p}]\n"
        ));
    }
    let start = std::time::Instant::now();
    let errs = first_error(&yaml);
    assert!(start.elapsed().as_secs() < 2, "took {:?}", start.elapsed());
    assert_eq!(errs.len(), 1, "{errs}");

    // A wide bomb in a place the loader really expands (a gain matrix): 500 aliases of a
    // 100-number row. Refused by the alias-replay budget, with a location.
    let row = vec!["1"; 100].join(", ");
    let aliases = vec!["*r"; 500].join(", ");
    let yaml = edit(
        NF,
        "adaptation: { gain: 1 }",
        &format!("adaptation: {{ gain: [&r [{row}], {aliases}] }}"),
    );
    let start = std::time::Instant::now();
    let errs = first_error(&yaml);
    assert!(start.elapsed().as_secs() < 2, "took {:?}", start.elapsed());
    assert_eq!(errs.len(), 1, "{errs}");
    let e = &errs.errors[0];
    assert_eq!(e.loc.line, 7, "{errs}");
    assert!(
        e.message.contains("alias") || e.message.contains("budget"),
        "{errs}"
    );
    eprintln!("{errs}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn arbitrary_text_never_panics(s in "\\PC*") {
        let _ = load_str(&s, "fuzz.yaml");
    }

    #[test]
    fn arbitrary_bytes_never_panic(b in proptest::collection::vec(any::<u8>(), 0..400)) {
        let s = String::from_utf8_lossy(&b);
        let _ = load_str(&s, "fuzz.yaml");
    }

    #[test]
    fn mutated_models_never_panic(cut in 0usize..400, ins in "[ -~\\n]{0,8}") {
        let base = TRAIN;
        let mut at = cut.min(base.len());
        while !base.is_char_boundary(at) { at -= 1; }
        let s = format!("{}{}{}", &base[..at], ins, &base[at..]);
        let _ = load_str(&s, "fuzz.yaml");
    }
}
