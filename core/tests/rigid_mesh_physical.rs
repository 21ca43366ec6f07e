//! `plant: physical` on a train with a rigid mesh: the bodies joined by a rigid mesh share one
//! coordinate, so the physical state has 2 x (bodies - rigid meshes) numbers. A three-body
//! train (motor -rigid mesh- wheel -shaft- load) simulated without and with an initial state
//! tracks its reference; an initial state of the wrong length is refused at load, naming the
//! right count; and for several chains the model's count agrees with the reduction's.
#![allow(clippy::unwrap_used)]

use gearforge_core::model::{Model, Plant, load_str};
use gearforge_core::reduce::derive;
use gearforge_core::scenario::setup;

/// Motor and wheel geared rigidly (i = 4), the wheel drives the load through an elastic shaft of
/// unknown stiffness. SI units. Two coordinates (motor+wheel, load): normal form of order 4.
const TRAIN: &str = "\
name: rigid_three
description: \"motor, rigid gear mesh, wheel, elastic shaft, load\"
parameters:
  J_m: { value: 1.5e-3, unit: \"kg m^2\" }
  J_w: { value: 8.0e-3, unit: \"kg m^2\" }
  J_l: { value: 5.0e-2, unit: \"kg m^2\" }
  i_g: { value: 4.0 }
  b_m: { value: 1.0e-3, unit: \"N m s/rad\" }
  b_l: { value: 1.0e-2, unit: \"N m s/rad\" }
  k_s: { nominal: 500.0, range: [350.0, 650.0], unit: \"N m/rad\" }
  b_w: { value: 2.0e-3, unit: \"N m s/rad\" }
train:
  bodies:
    - { name: motor, inertia: J_m, damping: b_m }
    - { name: wheel, inertia: J_w, damping: b_w }
    - { name: load, inertia: J_l, damping: b_l }
  couplings:
    - { kind: rigid_mesh, from: motor, to: wheel, ratio: i_g }
    - { kind: shaft, from: wheel, to: load, stiffness: k_s }
  input: motor
  output: load
disturbance: { torque: 1.0e-3 }
controller:
  bandwidth: 30
  sample_time: 1.0e-4
  actuator_limit: 5.0
scenarios:
";

const AMPLITUDE: f64 = 0.5;

fn with_scenario(name: &str, extra: &str) -> String {
    format!(
        "{TRAIN}  {name}:\n    duration: 4\n    reference: {{ kind: sine, amplitude: {AMPLITUDE}, \
         frequency: 2 }}\n    plant: physical\n{extra}"
    )
}

/// The first tracking error and max |e| over t >= 2 s (half the run), from the trace.
fn run_errors(yaml: &str, name: &str) -> (f64, f64) {
    let model = load_str(yaml, "rigid_three.yaml").unwrap_or_else(|e| panic!("{e}"));
    let d = derive(&model).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(d.normal_form.order, 4);
    assert_eq!(d.train.as_ref().unwrap().coordinates.len(), 2);
    let mut s = setup(&model, &d, name).unwrap_or_else(|e| panic!("{e}"));
    let trace = s.run_reference(1).unwrap();
    assert_eq!(trace.diverged_at, None, "{name} diverged");
    assert!(
        trace.t.last().is_some_and(|t| *t > 3.9),
        "{name} stopped early"
    );
    let settled = trace
        .t
        .iter()
        .zip(&trace.e)
        .filter(|(t, _)| **t >= 2.0)
        .map(|(_, e)| e.abs())
        .fold(0.0, f64::max);
    assert!(settled.is_finite(), "{name}: {settled}");
    (trace.e[0], settled)
}

#[test]
fn physical_scenario_without_initial_state_tracks() {
    let yaml = with_scenario("zero_start", "");
    let model = load_str(&yaml, "rigid_three.yaml").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(model.scenarios["zero_start"].initial_state, vec![0.0; 4]);
    let (first, e) = run_errors(&yaml, "zero_start");
    assert_eq!(first, 0.0);
    assert!(e < 1e-3 * AMPLITUDE, "max |e| after settling {e}");
}

#[test]
fn physical_scenario_with_initial_state_tracks() {
    // Angles of (motor+wheel, load), then their velocities; the truth differs from nominal.
    let yaml = with_scenario(
        "offset_start",
        "    initial_state: [0.4, 0.1, 0, 0]\n    truth: { k_s: 420.0 }\n",
    );
    let (first, e) = run_errors(&yaml, "offset_start");
    // w(0) = 0 and the load starts at 0.1 rad: the state's second angle is the load's.
    assert!((first + 0.1).abs() < 1e-12, "first error {first}");
    assert!(e < 1e-3 * AMPLITUDE, "max |e| after settling {e}");
}

#[test]
fn wrong_initial_state_length_is_refused_at_load() {
    // Six numbers would be two per body; the train has two coordinates, so four.
    let yaml = with_scenario("six", "    initial_state: [0, 0, 0, 0, 0, 0]\n");
    let errs = load_str(&yaml, "rigid_three.yaml").unwrap_err();
    assert_eq!(errs.len(), 1, "{errs}");
    let e = &errs.errors[0];
    let line = yaml
        .lines()
        .position(|l| l.contains("initial_state"))
        .unwrap()
        + 1;
    assert_eq!(e.loc.line as usize, line, "{errs}");
    assert_eq!(e.loc.column, 20, "{errs}");
    assert_eq!(e.key, "scenarios.six.initial_state");
    assert_eq!(
        e.message,
        "the initial state needs 4 numbers (angles then velocities of the physical plant), \
         found 6"
    );
}

fn train_dimension(model: &Model) -> usize {
    match &model.plant {
        Plant::Train(t) => t.physical_state_dimension(),
        Plant::Equations(_) | Plant::NormalForm(_) => panic!("not a train"),
    }
}

/// A chain of bodies b0..b(n-1) joined by the given coupling kinds, input b0, output b(n-1).
fn chain(kinds: &[&str]) -> String {
    let n = kinds.len() + 1;
    let mut y = String::from("name: chain\ndescription: d\nparameters:\n  J: { value: 1.0e-2 }\n");
    y += "  k: { nominal: 100.0, range: [50.0, 150.0] }\n  r: { value: 2.0 }\ntrain:\n  bodies:\n";
    for b in 0..n {
        y += &format!("    - {{ name: b{b}, inertia: J, damping: \"0.01\" }}\n");
    }
    y += "  couplings:\n";
    for (i, kind) in kinds.iter().enumerate() {
        let data = match *kind {
            "rigid_mesh" => "ratio: r",
            "shaft" => "stiffness: k",
            _ => "radii: [\"0.01\", \"0.02\"], stiffness: \"1.0e6\"",
        };
        y += &format!(
            "    - {{ kind: {kind}, from: b{i}, to: b{}, {data} }}\n",
            i + 1
        );
    }
    let elastic = kinds.iter().filter(|k| **k != "rigid_mesh").count();
    let poles = vec!["-10"; 2 * (elastic + 1) - 1].join(", ");
    y += &format!(
        "  input: b0\n  output: b{}\ndisturbance: {{ bound: 0.1 }}\ncontroller: {{ surface: \
         {{ poles: [{poles}] }}, switching: {{ gain: 1 }}, adaptation: {{ gain: 1 }}, \
         sample_time: 0.001 }}\n",
        n - 1
    );
    y
}

#[test]
fn state_dimension_agrees_with_the_reduction() {
    for kinds in [
        &["rigid_mesh", "shaft"][..],
        &["shaft", "rigid_mesh"],
        &["rigid_mesh", "rigid_mesh", "shaft"],
        &["rigid_mesh", "shaft", "rigid_mesh", "shaft"],
        &["shaft", "rigid_mesh", "rigid_mesh", "mesh", "rigid_mesh"],
        &["mesh", "shaft"],
    ] {
        let yaml = chain(kinds);
        let model = load_str(&yaml, "chain.yaml").unwrap_or_else(|e| panic!("{kinds:?}: {e}"));
        let d = derive(&model).unwrap_or_else(|e| panic!("{kinds:?}: {e}"));
        let reduced = d.train.as_ref().unwrap();
        let rigid = kinds.iter().filter(|k| **k == "rigid_mesh").count();
        let dim = train_dimension(&model);
        assert_eq!(dim, 2 * (kinds.len() + 1 - rigid), "{kinds:?}");
        assert_eq!(dim, 2 * reduced.coordinates.len(), "{kinds:?}");
        assert_eq!(model.order_hint(), Some(d.normal_form.order), "{kinds:?}");
    }
}
