//! A plant-only model is a model: without `disturbance`, `controller` and `scenarios` it loads,
//! derives and checks; designing it names every missing section at once, located; scenarios
//! without a controller are refused at load.

use gearforge_core::{Project, Stage};

/// The motor-gearbox-drum train of a conveyor, plant only (SI units).
const PLANT: &str = "\
name: drum
description: servo motor, rigid gearbox, elastic coupling, drum
parameters:
  J_m: { value: 3.0e-4 }
  J_h: { value: 2.0e-2 }
  J_d: { value: 0.6 }
  i_g: { value: 8.0 }
  k_c: { nominal: 1200.0, range: [900.0, 1500.0] }
train:
  bodies:
    - { name: motor, inertia: J_m }
    - { name: hub, inertia: J_h }
    - { name: drum, inertia: J_d }
  couplings:
    - { kind: rigid_mesh, from: motor, to: hub, ratio: i_g }
    - { kind: shaft, from: hub, to: drum, stiffness: k_c }
  input: motor
  output: drum
";

#[test]
fn a_plant_only_model_derives_and_checks() {
    let p = Project::from_bytes(PLANT.as_bytes(), "drum.yaml").expect("loads");
    assert!(p.is_plant_only());
    let d = p.derivation().expect("derives");
    // Two coordinates (motor and hub share one): order 4, with the coupling stiffness unknown.
    assert_eq!(d.normal_form.order, 4);
    let report = p.check().expect("checks");
    assert_eq!(report.controller, None);
    assert!(
        report
            .to_string()
            .contains("controller: none (a plant-only model")
    );
    // Designing names both missing sections, at the model's name (line 1, column 7).
    let e = p.design().expect_err("nothing to design");
    assert_eq!(e.stage, Stage::Design);
    let details = e.details();
    assert_eq!(details.len(), 2, "{details:?}");
    assert!(details[0].starts_with("drum.yaml:1:7: disturbance: the model has no `disturbance`"));
    assert!(details[1].starts_with("drum.yaml:1:7: controller: the model has no `controller`"));
    // Nothing to simulate either.
    let e = p.select(None).expect_err("no scenarios");
    assert_eq!(e.stage, Stage::NoScenarios);
    assert_eq!(e.cause(), "model `drum` has no scenarios to run");
}

#[test]
fn scenarios_without_a_controller_are_refused_at_load() {
    let text = format!(
        "{PLANT}disturbance: {{ bound: 1 }}\nscenarios:\n  step:\n    duration: 1\n    reference: {{ kind: smooth_step, amplitude: 1, rise_time: 0.5 }}\n"
    );
    let e = Project::from_bytes(text.as_bytes(), "drum.yaml").expect_err("refused");
    assert_eq!(e.stage, Stage::Load);
    let details = e.details();
    assert_eq!(details.len(), 1, "{details:?}");
    assert!(
        details[0].starts_with("drum.yaml:21:3: scenarios.step: scenarios run the designed controller, and the model has no `controller`; add it"),
        "{details:?}"
    );
}
