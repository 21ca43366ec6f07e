//! A scenario's `compliance`: a rigid mesh the design takes as rigid, simulated elastic. The
//! ball-screw stage's bellows coupling: far stiffer than it is, the run is the rigid one's; at
//! its own stiffness the loop grows at rest, which the verdict names although the error stays
//! within its bound; a mode the integration step does not resolve is refused with the step
//! that does; and the key is checked where it cannot apply.

use gearforge_core::model::load_str;
use gearforge_core::reduce::derive;
use gearforge_core::scenario::{Judgement, setup};

#[path = "common/key_error.rs"]
mod key_error;

const BELLOWS: &str = include_str!("../../tests/fixtures/ball_screw_bellows.yaml");

/// The scenario's set-up dimension, max |e| after settling, and verdict.
fn run(yaml: &str, scenario: &str) -> (usize, f64, Judgement) {
    let m = load_str(yaml, "bs.yaml").expect("load");
    let d = derive(&m).expect("derive");
    let mut s = setup(&m, &d, scenario).expect("setup");
    let dim = s.plant.dim();
    let t = s.run_reference(1).expect("run");
    let verdict = s.judge(&t);
    (dim, t.metrics.max_abs_e_after_settle, verdict)
}

#[test]
fn a_stiff_compliance_is_the_rigid_train_and_adds_its_coordinate() {
    // The design's train: servo and screw one coordinate, the table another (4 states); with
    // the coupling elastic, servo and screw apart (6), at 100 times its stiffness (a mode near
    // 7e4 rad/s, integrated at T_s / 64).
    let (rigid_dim, rigid, v) = run(BELLOWS, "traverse");
    assert!(v.passed(), "{v}");
    let (dim, stiff, v) = run(BELLOWS, "stiff_bellows");
    assert!(v.passed(), "{v}");
    assert_eq!((rigid_dim, dim), (4, 6));
    // Measured: 2.46e-6 and 2.26e-6 m.
    assert!(
        (stiff - rigid).abs() < 0.2 * rigid,
        "{stiff:e} vs {rigid:e}"
    );
}

#[test]
fn the_coupling_the_design_neglects_grows_at_rest_within_the_bound() {
    // At 2000 N m/rad the loop is unstable: u's swing grows in each fifth of the rest, and
    // the error is still within a bound of 1e-2 m when the run ends, so the bound alone
    // would have passed it.
    let tracking = BELLOWS.replace(
        "    expect: { diverges: true }\n",
        "    expect: { max_error: 1.0e-2 }\n",
    );
    let (_, error, v) = run(&tracking, "bellows");
    assert!(error < 1.0e-2, "{error:e}");
    match &v {
        Judgement::Lost { reason } => {
            assert!(reason.contains("the loop is unstable"), "{reason}")
        }
        other => panic!("{other}"),
    }
    let (_, _, v) = run(BELLOWS, "bellows");
    assert!(v.passed(), "as expected: {v}");
}

#[test]
fn a_mode_the_step_does_not_resolve_is_refused_with_the_step_that_does() {
    let coarse = BELLOWS.replace("    step: 4.8828125e-7\n", "");
    let m = load_str(&coarse, "bs.yaml").expect("load");
    let d = derive(&m).expect("derive");
    let e = match setup(&m, &d, "stiff_bellows") {
        Ok(_) => panic!("set up, but the step does not resolve the mode"),
        Err(e) => e.to_string(),
    };
    assert!(
        e.contains("scenarios.stiff_bellows.step")
            && e.contains("does not resolve")
            && e.contains("give `step: 3.90625e-6` (T_s / 8)"),
        "{e}"
    );
    let at = coarse.replace(
        "    compliance: [{ coupling: 0, stiffness: 2.0e5 }]\n",
        "    compliance: [{ coupling: 0, stiffness: 2.0e5 }]\n    step: 3.90625e-6\n",
    );
    let (_, error, v) = run(&at, "stiff_bellows");
    assert!(v.passed() && error < 3.0e-6, "{v}");
}

#[test]
fn compliance_is_refused_where_it_cannot_apply() {
    let on = |compliance: &str| {
        BELLOWS.replace(
            "    compliance: [{ coupling: 0, stiffness: 2.0e3 }]\n",
            &format!("    compliance: [{compliance}]\n"),
        )
    };
    for (yaml, key, needle) in [
        (
            on("{ coupling: 1, stiffness: 2.0e3 }"),
            "scenarios.bellows.compliance[0].coupling",
            "elastic in the model already",
        ),
        (
            on("{ coupling: 2, stiffness: 2.0e3 }"),
            "scenarios.bellows.compliance[0].coupling",
            "no coupling 2",
        ),
        (
            on("{ coupling: 0, stiffness: 0 }"),
            "scenarios.bellows.compliance[0].stiffness",
            "must be > 0",
        ),
        (
            on("{ coupling: 0, stiffness: 2.0e3 }, { coupling: 0, stiffness: 1.0e3 }"),
            "scenarios.bellows.compliance[1].coupling",
            "given twice",
        ),
        (
            BELLOWS.replace(
                "    compliance: [{ coupling: 0, stiffness: 2.0e3 }]\n    expect: { diverges: true }\n",
                "    compliance: [{ coupling: 0, stiffness: 2.0e3 }]\n    plant: normal_form\n",
            )
            .replace("    plant: physical\n    compliance: [{ coupling: 0, stiffness: 2.0e3 }]", "    compliance: [{ coupling: 0, stiffness: 2.0e3 }]"),
            "scenarios.bellows.compliance[0]",
            "is simulated only in the physical train",
        ),
    ] {
        key_error::refused_at(&yaml, key, needle);
    }
}
