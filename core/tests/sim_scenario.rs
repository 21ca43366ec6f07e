#![allow(clippy::unwrap_used)]
//! Scenario overrides: a set-up rebuilt with other true parameter values keeps its design and
//! runs exactly like the scenario written with those values.

use gearforge_core::expr::{Expr, Number};
use gearforge_core::model::{Located, Model, load};
use gearforge_core::reduce::{Derivation, derive};
use gearforge_core::scenario::{Setup, setup};
use gearforge_core::sim::Trace;
use std::collections::BTreeMap;
use std::path::Path;

fn model(name: &str) -> (Model, Derivation) {
    let m = load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../models")
            .join(name),
    )
    .unwrap();
    let d = derive(&m).unwrap();
    (m, d)
}

/// The set-up of `scenario`, shortened to `duration` seconds.
fn short(m: &Model, d: &Derivation, scenario: &str, duration: f64) -> Setup {
    let mut s = setup(m, d, scenario).unwrap();
    s.cfg.duration = duration;
    s.cfg.settle_time = 0.5 * duration;
    s
}

fn run(s: &Setup) -> Trace {
    s.clone().run_reference(1).unwrap()
}

fn overrides(values: &[(&str, f64)]) -> BTreeMap<String, f64> {
    values.iter().map(|(k, v)| ((*k).to_owned(), *v)).collect()
}

#[test]
fn overrides_equal_to_the_scenario_truth_give_the_same_trace() {
    let (m, d) = model("two_wheel.yaml");
    // soft_mesh writes `truth: { c: 7.0e5, delta: 0.38 }` on the physical train.
    let s = short(&m, &d, "soft_mesh", 0.3);
    let own = overrides(&[
        ("c", s.true_value("c", 0.0).unwrap()),
        ("delta", s.true_value("delta", 0.0).unwrap()),
    ]);
    assert_eq!(own, overrides(&[("c", 7.0e5), ("delta", 0.38)]));
    let again = s.with_truth(&own).unwrap();
    assert_eq!(again.design, s.design);
    let (a, b) = (run(&s), run(&again));
    assert!(a.diverged_at.is_none());
    assert_eq!(a, b, "the same true values must give a bit-identical trace");
    // The nominal values of every parameter, on the normal form.
    let s = short(&m, &d, "nominal", 0.3);
    let all: BTreeMap<String, f64> = m
        .parameters
        .iter()
        .map(|(k, p)| (k.clone(), p.nominal()))
        .collect();
    assert_eq!(run(&s), run(&s.with_truth(&all).unwrap()));
    // No overrides at all.
    assert_eq!(run(&s), run(&s.with_truth(&BTreeMap::new()).unwrap()));
}

#[test]
fn overrides_match_the_scenario_written_with_those_values() {
    for (file, scenario) in [
        ("two_wheel.yaml", "sine"),
        ("two_wheel.yaml", "nominal"),
        ("two_wheel.yaml", "rough_sine"),
        ("two_wheel_equations.yaml", "sine"),
    ] {
        let (m, d) = model(file);
        let values = [("c", 1.234e6), ("delta", 0.3125)];
        let overridden = short(&m, &d, scenario, 0.2)
            .with_truth(&overrides(&values))
            .unwrap();
        let mut written = m.clone();
        let sc = written.scenarios.get_mut(scenario).unwrap();
        for (p, v) in values {
            let n: Number = format!("{v:e}").parse().unwrap();
            let value = Expr::num(n);
            sc.truth.insert(
                p.to_owned(),
                Located {
                    value,
                    loc: Default::default(),
                },
            );
        }
        let expected = run(&short(&written, &d, scenario, 0.2));
        let got = run(&overridden);
        assert!(got.diverged_at.is_none(), "{file}/{scenario}");
        assert_eq!(got, expected, "{file}/{scenario}");
    }
}

#[test]
fn an_override_of_an_unknown_parameter_changes_the_trace_not_the_design() {
    let (m, d) = model("two_wheel.yaml");
    assert!(!m.parameters["c"].is_known());
    for scenario in ["sine", "nominal"] {
        let s = short(&m, &d, scenario, 0.3);
        let softer = s.with_truth(&overrides(&[("c", 8.0e5)])).unwrap();
        assert_eq!(softer.design, s.design);
        assert_eq!(softer.true_value("c", 0.0), Some(8.0e5));
        assert_eq!(
            s.true_value("c", 0.0),
            Some(1.0e6),
            "the original is unchanged"
        );
        let (a, b) = (run(&s), run(&softer));
        assert_eq!(a.t, b.t);
        assert_ne!(a.y, b.y, "{scenario}");
        // Overrides stack: back to the nominal value gives the original run.
        assert_eq!(
            run(&softer.with_truth(&overrides(&[("c", 1.0e6)])).unwrap()),
            a
        );
    }
}

#[test]
fn a_constant_override_replaces_a_time_function() {
    let (m, d) = model("two_wheel.yaml");
    // time_varying writes c and delta as functions of t (normal-form plant).
    let s = short(&m, &d, "time_varying", 0.3);
    assert_ne!(s.true_value("c", 0.0), s.true_value("c", 0.5));
    let fixed = s.with_truth(&overrides(&[("c", 1.0e6)])).unwrap();
    assert_eq!(fixed.true_value("c", 0.5), Some(1.0e6));
    assert_ne!(
        fixed.true_value("delta", 0.0),
        fixed.true_value("delta", 0.5)
    );
    assert_ne!(run(&s).y, run(&fixed).y);
}

#[test]
fn an_override_of_a_name_that_is_not_a_parameter_is_refused() {
    let (m, d) = model("two_wheel.yaml");
    let s = setup(&m, &d, "sine").unwrap();
    let e = s
        .with_truth(&overrides(&[("c", 8.0e5), ("stiffnes", 1.0)]))
        .unwrap_err();
    assert_eq!(e.len(), 1);
    let err = e.iter().next().unwrap();
    assert_eq!(err.key, "scenarios.sine.truth");
    assert_eq!(
        err.message,
        "`stiffnes` is not a parameter; the parameters are: J1, J2, b1, b2, c, delta, r1, r2"
    );
    assert!(err.file.ends_with("two_wheel.yaml"));
    // `t` is the time, not a parameter.
    assert!(s.with_truth(&overrides(&[("t", 1.0)])).is_err());
    // A non-finite value.
    let e = s.with_truth(&overrides(&[("c", f64::NAN)])).unwrap_err();
    let err = e.iter().next().unwrap();
    assert_eq!(err.key, "scenarios.sine.truth.c");
    assert!(err.message.contains("finite"), "{}", err.message);
    // Values at which the plant cannot be built: a zero inertia.
    let e = s.with_truth(&overrides(&[("J1", 0.0)])).unwrap_err();
    assert!(e.to_string().contains("scenarios.sine"), "{e}");
}

#[test]
fn seed_offsets_move_the_disturbance_and_measurement_noise_only() {
    let (m, d) = model("two_wheel.yaml");
    let s = short(&m, &d, "noisy_sensors", 0.2);
    assert_eq!(run(&s), run(&s.clone().with_seed_offset(0)));
    let moved = s.clone().with_seed_offset(3);
    assert_eq!(moved.design, s.design);
    assert_ne!(run(&s).y, run(&moved).y);
    let j = short(&m, &d, "jitter", 0.2);
    assert_eq!(
        run(&j),
        run(&j.clone().with_seed_offset(3)),
        "the jitter keeps its seed"
    );
}

#[test]
fn set_ups_are_shared_across_threads() {
    fn shared<T: Send + Sync + Clone>(_: &T) {}
    let (m, d) = model("two_wheel.yaml");
    let s = short(&m, &d, "sine", 0.1);
    shared(&s);
    let expected = run(&s);
    std::thread::scope(|scope| {
        let runs: Vec<_> = (0..2)
            .map(|_| scope.spawn(|| run(&s.with_truth(&BTreeMap::new()).unwrap())))
            .collect();
        for r in runs {
            assert_eq!(r.join().unwrap(), expected);
        }
    });
}

/// Divergence is judged on the tracking error: the paper's scenario shifted by 2e6 rad (the
/// reference and the initial state) tracks as it does at 0, and the same start left at 0
/// against the shifted reference is reported diverged at once.
#[test]
fn tracking_far_from_zero_is_not_divergence() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/vcm2012.yaml"),
    )
    .unwrap();
    let shifted = text
        .replacen(
            "    reference: { kind: sine, amplitude: 1, frequency: 0.1 }\n    initial_state: [0.2, 0, 0, 0]\n    noise: { kind: uniform, bound: 0.1, seed: 1 }\n    projection: none",
            "    reference: { kind: expression, expr: \"2000000 + sin(0.1*t)\" }\n    initial_state: [2000000.2, 0, 0, 0]\n    noise: { kind: uniform, bound: 0.1, seed: 1 }\n    projection: none",
            1,
        );
    assert_ne!(shifted, text);
    let m = gearforge_core::model::load_str(&shifted, "shifted.yaml").unwrap();
    let d = derive(&m).unwrap();
    let far = run(&short(&m, &d, "paper", 20.0));
    let (m0, d0) = model("vcm2012.yaml");
    let near = run(&short(&m0, &d0, "paper", 20.0));
    assert!(far.diverged_at.is_none(), "{:?}", far.diverged_at);
    assert!(near.diverged_at.is_none());
    // The same tracking to within the rounding of positions near 2e6 (ulp 2.3e-10).
    let (a, b) = (
        far.metrics.max_abs_e_after_settle,
        near.metrics.max_abs_e_after_settle,
    );
    assert!((a - b).abs() < 1e-6 + 1e-3 * b, "{a} against {b}");
    // Started at 0 against the shifted reference: an error of 2e6 is divergence.
    let lost = shifted.replacen(
        "initial_state: [2000000.2, 0, 0, 0]",
        "initial_state: [0, 0, 0, 0]",
        1,
    );
    let m = gearforge_core::model::load_str(&lost, "lost.yaml").unwrap();
    let d = derive(&m).unwrap();
    assert_eq!(run(&short(&m, &d, "paper", 20.0)).diverged_at, Some(0.0));
}
