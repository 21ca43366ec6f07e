//! A body's `motion`: a table or a carriage declared `motion: linear` has its position in m and
//! its forces in N in every message (the equations are the same), and a body whose inertia's
//! unit says the other motion gets a warning at its key.
#![allow(clippy::unwrap_used)]

use gearforge_core::Project;
use gearforge_core::control::{Choice, Design};
use gearforge_core::model::Motion;

const BELLOWS: &str = include_str!("../../tests/fixtures/ball_screw_bellows.yaml");
const LINEAR: &str = "    - { name: table, inertia: m, damping: c_t, motion: linear }";
const ROTARY: &str = "    - { name: table, inertia: m, damping: c_t }";

fn project(yaml: &str) -> Project {
    Project::from_bytes(yaml.as_bytes(), "m.yaml").unwrap_or_else(|e| panic!("{e}"))
}

fn design(yaml: &str) -> Design {
    project(yaml)
        .design()
        .unwrap_or_else(|e| panic!("{e}"))
        .clone()
}

/// The design's rationale line of `quantity`.
fn choice<'a>(d: &'a Design, quantity: &str) -> &'a Choice {
    d.rationale
        .iter()
        .find(|c| c.quantity == quantity)
        .unwrap_or_else(|| panic!("no `{quantity}` in the rationale"))
}

/// Its value.
fn value(d: &Design, quantity: &str) -> String {
    choice(d, quantity).value.clone()
}

/// The key or the rule that gave it.
fn why(d: &Design, quantity: &str) -> String {
    choice(d, quantity).rule.clone()
}

#[test]
fn a_linear_table_is_in_metres_and_newtons() {
    assert!(
        BELLOWS.contains(LINEAR),
        "the fixture declares its table linear"
    );
    let p = project(BELLOWS);
    assert_eq!(p.model().output_motion(), Motion::Linear);
    assert_eq!(p.model().input_motion(), Motion::Rotary);
    let d = design(BELLOWS);
    assert_eq!(d.output_motion, Motion::Linear);
    let steady = value(&d, "steady |e| under delta_d");
    assert!(steady.ends_with(" m"), "{steady}");
    // The guide friction is a force on the table; u stays a torque on the screw.
    let delta = why(&d, "delta_d");
    assert!(delta.contains("20 N on table"), "{delta}");
    let jitter = value(&d, "u jitter from the counts");
    assert!(jitter.contains(" N m "), "{jitter}");
    let check = p.check().unwrap().to_string();
    assert!(check.contains("an encoder of step 1e-6 m"), "{check}");
    assert!(
        !d.warnings.iter().any(|w| w.to_string().contains("motion")),
        "no motion warning on a declared linear table: {:?}",
        d.warnings
    );
}

#[test]
fn a_mass_on_a_body_that_turns_is_warned_at_its_inertia() {
    let yaml = BELLOWS.replace(LINEAR, ROTARY);
    let d = design(&yaml);
    assert_eq!(d.output_motion, Motion::Rotary);
    let steady = value(&d, "steady |e| under delta_d");
    assert!(steady.ends_with(" rad"), "{steady}");
    let warnings: Vec<String> = d.warnings.iter().map(ToString::to_string).collect();
    let w = warnings
        .iter()
        .find(|w| w.contains("motion: linear"))
        .unwrap_or_else(|| panic!("no motion warning: {warnings:?}"));
    // At the table's inertia: line 22, the `m` after `inertia: `.
    let col = ROTARY.find("inertia: m").unwrap() + "inertia: ".len() + 1;
    assert!(
        w.starts_with(&format!(
            "m.yaml:22:{col}: train.bodies[2].inertia: `m` is in kg"
        )),
        "{w}"
    );
}

#[test]
fn a_moment_of_inertia_on_a_linear_body_is_warned_at_its_inertia() {
    let yaml = BELLOWS.replace(
        "    - { name: servo, inertia: J_m, damping: b_m }",
        "    - { name: servo, inertia: J_m, damping: b_m, motion: linear }",
    );
    assert_ne!(yaml, BELLOWS);
    let d = design(&yaml);
    let warnings: Vec<String> = d.warnings.iter().map(ToString::to_string).collect();
    assert!(
        warnings
            .iter()
            .any(|w| w.contains("train.bodies[0].inertia: `J_m` is in kg m^2")),
        "{warnings:?}"
    );
    // The input's u is then a force: the jitter is in N.
    let jitter = value(&d, "u jitter from the counts");
    assert!(jitter.contains(" N at nominal"), "{jitter}");
    assert!(!jitter.contains("N m"), "{jitter}");
}

#[test]
fn a_belt_axis_tracks_its_pick_in_metres() {
    // The new-user train of the README: a carriage on a timing belt, read by a 1 um scale.
    let yaml = include_str!("../../tests/fixtures/belt_axis.yaml");
    let p = project(yaml);
    let d = p.design().unwrap_or_else(|e| panic!("{e}"));
    assert!(d.warnings.is_empty(), "{:?}", d.warnings);
    let delta = why(d, "delta_d");
    assert!(delta.contains("8 N on carriage"), "{delta}");
    for name in ["pick", "heavy_pick"] {
        let mut s = p.scenario(name).unwrap_or_else(|e| panic!("{e}"));
        let t = s.run_reference(100).unwrap();
        let verdict = s.judge(&t);
        assert!(verdict.passed(), "{name}: {verdict}");
        // Within 100 counts of the 1 um scale after the settling time, and not within 10.
        let after = t.metrics.max_abs_e_after_settle;
        assert!(after > 1e-5 && after < 1e-4, "{name}: {after:e}");
    }
}
