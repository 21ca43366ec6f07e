//! Every error of a model is reported at once: several unknown keys, several wrong scalars, and
//! the semantic errors of the rest of the file alongside them, each at its own location.
#![allow(clippy::unwrap_used)]

use gearforge_core::model::load_str;

#[path = "model_bad/table.rs"]
#[allow(dead_code)]
mod table;

use table::*;

/// The errors of `yaml`, one displayed line each.
fn errors(yaml: &str) -> Vec<String> {
    match load_str(yaml, "bad.yaml") {
        Ok(_) => panic!("loaded but should not:\n{yaml}"),
        Err(e) => e.iter().map(ToString::to_string).collect(),
    }
}

#[test]
fn every_unknown_key_is_reported() {
    let yaml = edit(
        &edit(
            &edit(NF, "description: d", "description: d\ncolour: red"),
            "{ gain: 1 }, adaptation",
            "{ gain: 1, shade: 2 }, adaptation",
        ),
        "a: { nominal: 1,",
        "a: { nominal: 1, hue: 3,",
    );
    assert_eq!(
        errors(&yaml),
        [
            "bad.yaml:3:1: colour: unknown key `colour`; expected one of `name`, `description`, \
             `parameters`, `train`, `equations`, `normal_form`, `disturbance`, `controller`, \
             `sensors`, `scenarios`",
            "bad.yaml:5:20: parameters.a.hue: unknown key `hue`; expected one of `value`, \
             `nominal`, `range`, `unit`",
            "bad.yaml:8:68: controller.switching.shade: unknown key `shade`; expected one of \
             `gain`, `margin`, `function`, `width`",
        ]
    );
}

#[test]
fn an_unknown_key_does_not_hide_a_semantic_error() {
    let yaml = edit(
        &edit(TRAIN, "name: m", "name: m\ncolour: red"),
        "surface: { poles: [-1, -1, -1] }",
        "surface: { coefficients: [1, 1, 0.5] }",
    );
    assert_eq!(
        errors(&yaml),
        [
            "bad.yaml:2:1: colour: unknown key `colour`; expected one of `name`, `description`, \
             `parameters`, `train`, `equations`, `normal_form`, `disturbance`, `controller`, \
             `sensors`, `scenarios`",
            "bad.yaml:17:40: controller.surface.coefficients: p(lambda) is not Hurwitz: its \
             roots are -0.803761, 0.151880-1.105026i, 0.151880+1.105026i; every root must have \
             a negative real part",
        ]
    );
    // Misspelling a required key reports both the unknown and the missing key.
    let yaml = edit(NF, "sample_time:", "sample_tme:");
    assert_eq!(
        errors(&yaml),
        [
            "bad.yaml:7:13: controller.sample_time: missing key `sample_time`; it is required \
             here",
            "bad.yaml:7:95: controller.sample_tme: unknown key `sample_tme`; expected one of \
             `bandwidth`, `surface`, `switching`, `adaptation`, `sample_time`, \
             `actuator_limit`, `fault_output`, `saturation_fault_after`, \
             `layer_fault_after`, `estimator`, `reference_filter`, `zeros`, `backlash`",
        ]
    );
}

#[test]
fn every_wrong_number_is_reported_once() {
    // Two on one line (the first replaced by a longer placeholder must not shift the second),
    // one on another line, and a semantic error elsewhere: nothing follows from the wrong
    // numbers themselves (the sample time is used by the scenario's checks).
    let yaml = edit(
        &edit(
            &edit(
                NF,
                "{ gain: 1 }, adaptation",
                "{ gain: x, width: yy }, adaptation",
            ),
            "bound: 0.1",
            "bound: lots",
        ),
        "range: [0, 2]",
        "range: [3, 2]",
    );
    let yaml = format!(
        "{}scenarios:\n  s: {{ duration: 1, step: 0.0001, reference: {{ kind: sine, amplitude: 1, \
         frequency: 1 }} }}\n",
        edit(&yaml, "sample_time: 0.001", "sample_time: fast")
    );
    assert_eq!(
        errors(&yaml),
        [
            "bad.yaml:4:27: parameters.a.range: the range is empty: lo = 3 > hi = 2; write \
             `[lo, hi]` with lo <= hi",
            "bad.yaml:6:23: disturbance.bound: expected a number, found `lots`",
            "bad.yaml:7:65: controller.switching.gain: expected a number, found `x`",
            "bad.yaml:7:75: controller.switching.width: expected a number, found `yy`",
            "bad.yaml:7:119: controller.sample_time: expected a number, found `fast`",
        ]
    );
}

#[test]
fn wrong_whole_numbers_are_all_reported() {
    let yaml = format!(
        "{}scenarios:\n  s: {{ duration: 1, reference: {{ kind: sine, amplitude: 1, frequency: 1 \
         }}, noise: {{ bound: 0.1, seed: many }} }}\n",
        edit(NF, "order: 1", "order: one")
    );
    assert_eq!(
        errors(&yaml),
        [
            "bad.yaml:5:23: normal_form.order: expected a whole number, found `one`",
            "bad.yaml:9:103: scenarios.s.noise.seed: expected a whole number, found `many`",
        ]
    );
}

/// An unknown key `zz` in every kind of mapping of the language is reported (the table of raw
/// structs the loader walks is complete).
#[test]
fn unknown_keys_are_found_in_every_section() {
    let yaml = "\
name: m
description: d
zz: 0
parameters:
  J1: { value: 1, zz: 0 }
train:
  bodies: [{ name: w1, inertia: J1, zz: 0 }]
  couplings: [{ kind: shaft, from: w1, to: w2, stiffness: J1, zz: 0 }]
  input: w1
  output: w1
  zz: 0
equations: { coordinates: [x], input: u, output: x, equations: [\"x'' = u\"], zz: 0 }
normal_form: { order: 1, theta_f: [J1], theta_g: 1, zz: 0 }
disturbance: { torques: [{ torque: 1, zz: 0 }], zz: 0 }
sensors: [{ body: w1, kind: angle, zz: 0 }]
controller:
  surface: { poles: [-1], zz: 0 }
  switching: { gain: 1, zz: 0 }
  adaptation: { gain: 1, initial: { zz: 0 }, zz: 0 }
  estimator: { bandwidth: 1, zz: 0 }
  reference_filter: { bandwidth: 1, zz: 0 }
  sample_time: 0.001
  zz: 0
scenarios:
  s:
    duration: 1
    reference: { kind: sine, amplitude: 1, frequency: 1, zz: 0 }
    truth: { zz: 0 }
    noise: { bound: 0, zz: 0 }
    measurement_noise: { bound: 0, zz: 0 }
    jitter: { bound: 0, zz: 0 }
    backlash: [{ coupling: 0, width: 0, zz: 0 }]
    coulomb: [{ body: w1, torque: 0, zz: 0 }]
    expect: { max_error: 1, zz: 0 }
    zz: 0
";
    let unknown: Vec<String> = load_str(yaml, "bad.yaml")
        .unwrap_err()
        .iter()
        .filter(|e| e.message.starts_with("unknown key `zz`"))
        .map(|e| e.key.clone())
        .collect();
    assert_eq!(
        unknown,
        [
            "zz",
            "parameters.J1.zz",
            "train.bodies[0].zz",
            "train.couplings[0].zz",
            "train.zz",
            "equations.zz",
            "normal_form.zz",
            "disturbance.torques[0].zz",
            "disturbance.zz",
            "sensors[0].zz",
            "controller.surface.zz",
            "controller.switching.zz",
            "controller.adaptation.zz",
            "controller.estimator.zz",
            "controller.reference_filter.zz",
            "controller.zz",
            "scenarios.s.reference.zz",
            "scenarios.s.noise.zz",
            "scenarios.s.measurement_noise.zz",
            "scenarios.s.jitter.zz",
            "scenarios.s.backlash[0].zz",
            "scenarios.s.coulomb[0].zz",
            "scenarios.s.expect.zz",
            "scenarios.s.zz",
        ]
    );
}

#[test]
fn the_number_of_listed_unknown_keys_is_bounded() {
    let keys: String = (0..500).map(|i| format!("k{i}: 0\n")).collect();
    let errs = load_str(&format!("{NF}{keys}"), "bad.yaml").unwrap_err();
    assert_eq!(errs.len(), 100, "{errs}");
}

#[test]
fn each_parser_limit_is_named() {
    let two = format!("{NF}---\n{NF}");
    assert_eq!(
        load_str(&two, "bad.yaml").unwrap_err().to_string(),
        "bad.yaml:8:1: a model file holds one YAML document; this is the start of a second one \
         (`---` or `...`): split the file or remove it"
    );
    let nodes = format!("{NF}bomb: [{}]\n", vec!["0"; 150_000].join(","));
    assert_eq!(
        load_str(&nodes, "bad.yaml").unwrap_err().to_string(),
        "bad.yaml:8:199916: refused: the file has more than 100000 YAML nodes; a model has a few \
         hundred"
    );
    let deep = format!("{NF}bomb: {}{}\n", "[".repeat(70), "]".repeat(70));
    assert_eq!(
        load_str(&deep, "bad.yaml").unwrap_err().to_string(),
        "bad.yaml:8:70: refused: the file nests collections deeper than 64 levels; a model nests \
         a few"
    );
}

#[test]
fn a_long_comment_block_is_accepted() {
    let comments: String = (0..2000).map(|i| format!("  # note {i}\n")).collect();
    let long = edit(TRAIN, "train:\n", &format!("train:\n{comments}"));
    load_str(&long, "long.yaml").unwrap();
    // Comments count towards nothing but the file size.
    let comments: String = (0..60_000).map(|i| format!("# {i}\n")).collect();
    load_str(&format!("{comments}{NF}{comments}"), "long.yaml").unwrap();
}

#[test]
fn a_scenario_name_over_64_characters_is_refused_at_the_name() {
    let name = "s".repeat(65);
    let yaml = format!(
        "{NF}scenarios:\n  {name}: {{ duration: 1, reference: {{ kind: sine, amplitude: 1, \
         frequency: 1 }} }}\n"
    );
    assert_eq!(
        errors(&yaml),
        [format!(
            "bad.yaml:9:3: scenarios.{name}: `{name}` is too long (65 characters); a name in \
             generated code has at most 64 characters"
        )]
    );
    let name = "s".repeat(64);
    load_str(&yaml.replace(&"s".repeat(65), &name), "ok.yaml").unwrap();
}

/// TRAIN with a third body and the couplings `couplings` (one list entry per line).
fn three_bodies(couplings: &str) -> String {
    edit(
        &edit(
            &edit(TRAIN, "  k: {", "  J3: { value: 3 }\n  k: {"),
            "    - { name: w2, inertia: J2 }\n",
            "    - { name: w2, inertia: J2 }\n    - { name: w3, inertia: J3 }\n",
        ),
        "    - { kind: shaft, from: w1, to: w2, stiffness: k }\n",
        couplings,
    )
}

#[test]
fn a_cycle_of_couplings_is_refused_as_a_cycle() {
    let yaml = three_bodies(
        "    - { kind: shaft, from: w1, to: w2, stiffness: k }\n    \
         - { kind: shaft, from: w2, to: w3, stiffness: k }\n    \
         - { kind: shaft, from: w3, to: w1, stiffness: k }\n",
    );
    assert_eq!(
        errors(&yaml),
        [
            "bad.yaml:16:7: train.couplings[2]: the couplings form a cycle: w3 -> w1 -> w2 -> w3; \
          a train is a chain with the input at one end, so remove one of the couplings of the \
          cycle"
        ]
    );
    // Two couplings between the same bodies act in parallel: no cycle.
    let yaml = three_bodies(
        "    - { kind: shaft, from: w1, to: w2, stiffness: k }\n    \
         - { kind: shaft, from: w2, to: w3, stiffness: k }\n    \
         - { kind: shaft, from: w3, to: w2, stiffness: k }\n",
    );
    let yaml = edit(&yaml, "poles: [-1, -1, -1]", "poles: [-1, -1, -1, -1, -1]");
    load_str(&yaml, "parallel.yaml").unwrap();
}

#[test]
fn a_name_of_a_function_is_refused_where_it_is_declared() {
    for f in ["exp", "sin", "cos", "tan", "log", "sqrt"] {
        let yaml = edit(NF, "  a: {", &format!("  {f}: {{ value: 1 }}\n  a: {{"));
        assert_eq!(
            errors(&yaml),
            [format!(
                "bad.yaml:4:3: parameters.{f}: `{f}` is a function of expressions (`{f}(x)`), so \
                 it cannot name a symbol in them; choose another name"
            )]
        );
    }
    let yaml = edit(EQ, "coordinates: [x]", "coordinates: [log]");
    let yaml = edit(
        &edit(&yaml, "output: x", "output: log"),
        "x'' = u",
        "log'' = u",
    );
    assert_eq!(
        errors(&yaml)[0],
        "bad.yaml:6:17: equations.coordinates[0]: `log` is a function of expressions \
         (`log(x)`), so it cannot name a symbol in them; choose another name"
    );
    // `t` is time.
    let yaml = edit(NF, "  a: {", "  t: { value: 1 }\n  a: {");
    assert_eq!(
        errors(&yaml),
        [
            "bad.yaml:4:3: parameters.t: `t` is reserved (`t` is time, `u` the input torque); \
          choose another name"
        ]
    );
}

#[test]
fn a_scenario_of_too_many_integration_steps_is_refused_at_load() {
    // 1000 samples of 1e8 substeps each: each count is allowed, the product is not.
    let yaml = nf_with(
        "{ duration: 1, step: 1.0e-11, reference: { kind: sine, amplitude: 1, frequency: 1 } }",
    );
    assert_eq!(
        errors(&yaml),
        [
            "bad.yaml:9:27: scenarios.s.step: the run would take 1.000e11 integration steps (1000 \
          samples of 100000000 steps), more than the 1e8 a scenario may take; use a longer step \
          or a shorter duration"
        ]
    );
    let yaml =
        nf_with("{ duration: 1.0e6, reference: { kind: sine, amplitude: 1, frequency: 1 } }");
    assert_eq!(
        errors(&yaml),
        [
            "bad.yaml:9:18: scenarios.s.duration: the run would take 1.000e9 integration steps \
          (1000000000 samples of 1 steps), more than the 1e8 a scenario may take; use a longer \
          step or a shorter duration"
        ]
    );
    // At the cap it loads.
    let yaml = nf_with(
        "{ duration: 1, step: 1.0e-8, reference: { kind: sine, amplitude: 1, frequency: 1 } }",
    );
    load_str(&yaml, "ok.yaml").unwrap();
    // The simulator refuses such a run too: one sample of 1e9 substeps.
    let cfg = gearforge_core::sim::SimConfig {
        duration: 1.0e-3,
        sample_time: 1.0e-3,
        step: 1.0e-12,
        record_every: 1,
        settle_time: 0.0,
    };
    assert_eq!(
        cfg.validate().unwrap_err().to_string(),
        "1e9 integration steps requested (samples x substeps), at most 1e8 are allowed"
    );
}

/// Wrong numbers in a large file: the file is read again for each, within a bounded amount of
/// text (a few readings of 1 MiB, not a hundred).
#[test]
fn rereading_a_large_file_is_bounded() {
    let wrong: String = (0..100)
        .map(|i| format!("  p{i}: {{ value: x }}\n"))
        .collect();
    let yaml = format!(
        "{}description: \"{}\"\n",
        edit(NF, "description: d\n", "").replace("parameters:\n", &format!("parameters:\n{wrong}")),
        "d".repeat(1_000_000)
    );
    let start = std::time::Instant::now();
    let errs = load_str(&yaml, "big.yaml").unwrap_err();
    assert!(start.elapsed().as_secs() < 10, "took {:?}", start.elapsed());
    assert!((2..=10).contains(&errs.len()), "{} errors", errs.len());
    assert_eq!(
        errs.errors[1].to_string(),
        "big.yaml:4:16: parameters.p1.value: expected a number, found `x`"
    );
}

/// Every missing key is reported, not only the first: each is inserted with a placeholder so
/// that the rest of the file is read (block and flow mappings, mappings in lists, an empty
/// flow mapping), and the errors after an inserted line keep their own lines and columns.
#[test]
fn every_missing_key_is_reported() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../models/two_wheel.yaml"
    ))
    .unwrap();
    let yaml = text
        .replacen("description: \"two wheels", "descr: \"two wheels", 1)
        .replacen(
            "    - { name: wheel1, inertia: J1, damping: b1 }",
            "    - { name: wheel1, damping: b1 }",
            1,
        )
        .replacen("  output: wheel2\n", "", 1)
        .replacen("  sample_time: 1.0e-4 ", "  sample_time: soon ", 1)
        .replacen("  bandwidth: 40 ", "  bandwith: 40 ", 1);
    let got = errors(&yaml);
    let at = |needle: &str| {
        let line = yaml.lines().position(|l| l.contains(needle)).unwrap() + 1;
        let col = yaml
            .lines()
            .nth(line - 1)
            .unwrap()
            .find(|c: char| c != ' ' && c != '-')
            .unwrap()
            + 1;
        format!("bad.yaml:{line}:{col}:")
    };
    let expected = [
        format!(
            "{} description: missing key `description`",
            at("name: two_wheel")
        ),
        format!("{} descr: unknown key `descr`", at("descr:")),
        format!("{} train.output: missing key `output`", at("  bodies:")),
        format!(
            "{} train.bodies[0].inertia: missing key `inertia`",
            at("{ name: wheel1")
        ),
        format!(
            "{} controller.bandwith: unknown key `bandwith`",
            at("bandwith:")
        ),
    ];
    for e in &expected {
        assert!(
            got.iter().any(|g| g.starts_with(e.as_str())),
            "{e}\nnot in\n{got:#?}"
        );
    }
    // The wrong number after the inserted lines is at its own place in the file.
    let line = yaml
        .lines()
        .position(|l| l.contains("sample_time: soon"))
        .unwrap()
        + 1;
    assert!(
        got.iter().any(|g| g.starts_with(&format!(
            "bad.yaml:{line}:16: controller.sample_time: expected a number"
        ))),
        "{got:#?}"
    );

    // With a second document the keys cannot be walked for their paths, but every missing
    // key and the second document are still reported.
    let two = "name: x\ntrain: { bodies: [] }\n---\nname: y\n";
    assert_eq!(
        errors(two),
        [
            "bad.yaml:1:1: missing key `description`; it is required here",
            "bad.yaml:2:8: missing key `input`; it is required here",
            "bad.yaml:2:8: missing key `output`; it is required here",
            "bad.yaml:3:1: a model file holds one YAML document; this is the start of a second \
             one (`---` or `...`): split the file or remove it",
        ]
    );

    let empty = "name: x\ndescription: d\ntrain: {}\n";
    assert_eq!(
        errors(empty),
        [
            "bad.yaml:3:8: train.bodies: missing key `bodies`; it is required here",
            "bad.yaml:3:8: train.input: missing key `input`; it is required here",
            "bad.yaml:3:8: train.output: missing key `output`; it is required here",
        ]
    );
}
