#![allow(clippy::unwrap_used)]
//! Controller design and closed loop: the paper's section 4 against its published figures, the
//! projected law from a zero start, the physical trains with backlash and Coulomb friction, and
//! bad designs refused with their locations.

use gearforge_core::control::{ReferenceController, design};
use gearforge_core::model::{Model, load, load_str};
use gearforge_core::reduce::derive;
use gearforge_core::scenario::setup;
use gearforge_core::sim::{Controller, Trace};
use std::path::Path;

fn model(name: &str) -> Model {
    load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../models")
            .join(name),
    )
    .unwrap()
}

fn run(name: &str, scenario: &str) -> Trace {
    let m = model(name);
    let d = derive(&m).unwrap();
    let mut s = setup(&m, &d, scenario).unwrap();
    s.run_reference(1).unwrap()
}

fn min(v: &[f64]) -> f64 {
    v.iter().copied().fold(f64::INFINITY, f64::min)
}
fn max(v: &[f64]) -> f64 {
    v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
}
fn max_abs_after(t: &Trace, from: f64) -> f64 {
    t.t.iter()
        .zip(&t.e)
        .filter(|(t, _)| **t >= from)
        .map(|(_, e)| e.abs())
        .fold(0.0, f64::max)
}

#[test]
fn paper_scenario_meets_the_published_figures() {
    let t = run("vcm2012.yaml", "paper");
    assert!(t.diverged_at.is_none());
    assert_eq!(t.metrics.samples, 700_000);
    // Fig. 3: e starts at -0.2, stays within [-0.2, 0.15] and decays to 0.
    assert!((t.e[0] + 0.2).abs() < 1e-12, "e(0) = {}", t.e[0]);
    assert!(
        min(&t.e) >= -0.2 - 1e-9 && max(&t.e) <= 0.15,
        "e in [{}, {}]",
        min(&t.e),
        max(&t.e)
    );
    assert!(
        max_abs_after(&t, 35.0) < 1e-3,
        "late error {}",
        max_abs_after(&t, 35.0)
    );
    // Fig. 4: the output converges onto sin(0.1 t).
    let last = t.y.len() - 1;
    assert!((t.y[last] - (0.1 * t.t[last]).sin()).abs() < 1e-3);
    // Fig. 5: thetahat_f within about [-80, 100], not converging to (1, 2, 3).
    for j in 0..3 {
        let (lo, hi) = (min(&t.estimates[j]), max(&t.estimates[j]));
        assert!(
            lo >= -80.0 && hi <= 100.0,
            "thetahat_f{} in [{lo}, {hi}]",
            j + 2
        );
    }
    let f2_end = *t.estimates[0].last().unwrap();
    assert!(
        (f2_end - 1.0).abs() > 1.0,
        "thetahat_f2 ends at {f2_end}: it should not converge"
    );
    // Fig. 6: thetahat_g within about [0, 1.4] (we measure [0.42, 1.55]); it does not cross 0.
    let g = &t.estimates[3];
    assert!(
        min(g) > 0.3 && max(g) < 1.6,
        "thetahat_g in [{}, {}]",
        min(g),
        max(g)
    );
}

#[test]
fn paper_time_varying_scenario_still_tracks() {
    let t = run("vcm2012.yaml", "paper_time_varying");
    assert!(t.diverged_at.is_none());
    assert!(
        max_abs_after(&t, 50.0) < 1e-3,
        "{}",
        max_abs_after(&t, 50.0)
    );
    assert!(min(&t.e) >= -0.2 - 1e-9 && max(&t.e) <= 0.15);
}

#[test]
fn printed_law_diverges_from_zero_start_and_projection_fixes_it() {
    let printed = run("vcm2012.yaml", "zero_start");
    let at = printed
        .diverged_at
        .expect("the printed law diverges from x(0) = 0");
    assert!(at < 20.0, "diverged at {at}");
    // thetahat_g crossed zero on the way.
    assert!(min(&printed.estimates[3]) < 0.0);

    let projected = run("vcm2012.yaml", "zero_start_projected");
    assert!(projected.diverged_at.is_none());
    assert!(
        projected.metrics.max_abs_e < 0.06,
        "{}",
        projected.metrics.max_abs_e
    );
    assert!(max_abs_after(&projected, 35.0) < 1e-4);
    let m = model("vcm2012.yaml");
    let d = derive(&m).unwrap();
    let dsg = design(&m, &d.normal_form, None).unwrap();
    for (j, e) in dsg.estimates.iter().enumerate() {
        let (lo, hi) = (min(&projected.estimates[j]), max(&projected.estimates[j]));
        assert!(
            lo >= e.lo && hi <= e.hi,
            "{} in [{lo}, {hi}] outside [{}, {}]",
            e.name,
            e.lo,
            e.hi
        );
    }
    assert!(
        min(&projected.estimates[3]) >= 0.2,
        "thetahat_g stays away from zero"
    );
}

/// Error bounds measured on the shipped physical scenarios, kept as invariants (the measured
/// value, with some margin, is in the comment).
#[test]
fn physical_trains_track_with_backlash_and_coulomb_friction() {
    let table = [
        // (model, scenario, bound on |e| after the settling time (half the duration))
        ("two_wheel.yaml", "sine", 2e-6),        // measured 3.6e-7
        ("two_wheel.yaml", "smooth_step", 0.05), // measured 3.4e-2 (backlash limit cycle)
        ("two_wheel.yaml", "rough_sine", 0.15),  // measured 1.04e-1
        ("two_wheel.yaml", "soft_mesh", 2e-6),   // measured 3.7e-7
        ("three_body.yaml", "sine", 1e-4),       // measured 1.8e-5
        ("three_body.yaml", "rough_step", 0.13), // measured 9.9e-2
        ("three_body.yaml", "rough_sine", 0.16), // measured 1.1e-1
        ("two_wheel_equations.yaml", "sine", 2e-6), // measured 3.6e-7
        ("gearbox2.yaml", "rough_index", 1e-2),  // measured 5.2e-3
        ("robot_joint.yaml", "rough_move", 5e-3), // measured 2.0e-3
        ("conveyor4.yaml", "rough_index", 5e-3), // measured 2.0e-3
    ];
    for (name, scenario, bound) in table {
        let m = model(name);
        let d = derive(&m).unwrap();
        let mut s = setup(&m, &d, scenario).unwrap();
        let t = s.run_reference(1).unwrap();
        assert!(t.diverged_at.is_none(), "{name}/{scenario}");
        let late = max_abs_after(&t, s.cfg.settle_time);
        assert!(
            late <= bound,
            "{name}/{scenario}: |e| after settling {late:e} > {bound:e}"
        );
        // Estimates stay in their projection boxes, u within the actuator limit.
        for (j, e) in s.design.estimates.iter().enumerate() {
            let (lo, hi) = (min(&t.estimates[j]), max(&t.estimates[j]));
            assert!(
                lo >= e.lo && hi <= e.hi,
                "{name}/{scenario}: {} in [{lo}, {hi}]",
                e.name
            );
        }
        if let Some(l) = s.design.actuator_limit {
            assert!(t.metrics.max_abs_u <= l);
        }
    }
}

#[test]
fn sliding_surface_reaches_zero_with_exact_parameters() {
    // Order 2, known theta: s' = -beta sgn(s) - d with d = 0, so |s| falls at rate beta
    // until the sampling chatter band.
    let yaml = r#"
name: integrator
description: "double integrator with friction"
parameters:
  a: { value: -0.5 }
  g: { value: 2.0 }
normal_form: { order: 2, theta_f: ["0", a], theta_g: g }
disturbance: { bound: 0 }
controller:
  surface: { poles: [-3] }
  switching: { gain: 1.0 }
  adaptation: { gain: 1 }
  sample_time: 0.001
scenarios:
  start:
    duration: 3
    reference: { kind: sine, amplitude: 0, frequency: 1 }
    initial_state: [0.4, 0.0]
"#;
    let m = load_str(yaml, "double.yaml").unwrap();
    let d = derive(&m).unwrap();
    let mut s = setup(&m, &d, "start").unwrap();
    let t = s.run_reference(1).unwrap();
    // s(0) = a1 e + e' = 3 * (-0.4) = -1.2; reaching time |s0| / beta = 1.2 s.
    assert!((t.s[0] + 1.2).abs() < 1e-12);
    let k = t.t.iter().position(|x| *x >= 0.6).unwrap();
    assert!((t.s[k] + 0.6).abs() < 2e-3, "s(0.6) = {}", t.s[k]);
    let late = t.t.iter().position(|x| *x >= 1.3).unwrap();
    assert!(t.s[late..].iter().all(|s| s.abs() < 2e-3));
    // On the surface e' = -3 e: e decays like exp(-3 (t - 1.2)).
    let end = t.e.len() - 1;
    assert!(t.e[end].abs() < 0.4 * (-3.0f64 * 1.7).exp() * 2.0);
}

#[test]
fn one_step_of_the_law_by_hand() {
    let m = model("vcm2012.yaml");
    let d = derive(&m).unwrap();
    let dsg = design(
        &m,
        &d.normal_form,
        Some(gearforge_core::model::Projection::None),
    )
    .unwrap();
    let mut c = ReferenceController::new(dsg);
    let w = [0.1, 0.2, 0.3, 0.4, 0.5];
    let x = [0.0, 0.1, -0.1, 0.2];
    let u = c.step(&w, &x);
    // e = (0.1, 0.1, 0.4, 0.2); s = 125*0.1 + 75*0.1 + 15*0.4 + 0.2 = 26.2;
    // v = 125*0.1 + 75*0.4 + 15*0.2 + 0.5 + 1*sgn(s) = 47; thetahat_f = 0, thetahat_g = 1.
    assert!((c.surface() - 26.2).abs() < 1e-12);
    assert!((u - 47.0).abs() < 1e-12, "u = {u}");
    // thetahat_f += -Ts F x s, thetahat_g += -Ts gamma u s.
    let est = c.estimates();
    let ts = 1e-4;
    assert!((est[0] - (-ts * 50.0 * 0.1 * 26.2)).abs() < 1e-15);
    assert!((est[1] - (-ts * 50.0 * -0.1 * 26.2)).abs() < 1e-15);
    assert!((est[3] - (1.0 - ts * 0.1 * 47.0 * 26.2)).abs() < 1e-15);
    // A NaN measurement outputs 0 (`fault_output: zero`, the default), raises the fault flag
    // and keeps the estimates.
    let before = c.estimates().to_vec();
    let u2 = c.step(&w, &[f64::NAN, 0.0, 0.0, 0.0]);
    assert_eq!(u2, 0.0);
    assert_eq!(
        c.faults() & gearforge_core::control::FAULT_NONFINITE_INPUT,
        1
    );
    assert_eq!(c.estimates(), &before[..]);
}

fn bad(controller: &str, disturbance: f64) -> String {
    format!(
        r#"
name: bad
description: "bad designs"
parameters:
  f2: {{ nominal: 1, range: [0, 2] }}
  f3: {{ nominal: 1, range: [0, 2] }}
  g: {{ nominal: 1, range: [0.5, 2] }}
normal_form: {{ order: 3, theta_f: ["0", f2, f3], theta_g: g }}
disturbance: {{ bound: {disturbance} }}
controller:
{controller}
  sample_time: 0.001
"#
    )
}

#[test]
fn bad_designs_are_refused_with_locations() {
    let table = [
        (
            "  surface: { poles: [-1, -2] }\n  switching: { gain: 0.5 }\n  adaptation: { structure: per_coefficient, gain: 1, gamma: 1 }",
            0.5,
            "controller.switching.gain",
            "must exceed the disturbance bound",
        ),
        (
            "  surface: { poles: [-1, -2] }\n  switching: { gain: 1 }\n  adaptation: { structure: per_coefficient, gain: [[1, 2], [2, 1]], gamma: 1 }",
            0.5,
            "controller.adaptation.gain",
            "not positive definite: its eigenvalues are -1.000000, 3.000000",
        ),
        (
            "  surface: { poles: [-1, -2] }\n  switching: { gain: 1 }\n  adaptation: { structure: per_coefficient, gain: [[1, 0.5], [0.4, 1]], gamma: 1 }",
            0.5,
            "controller.adaptation.gain",
            "not symmetric",
        ),
        (
            "  surface: { poles: [-1, -2] }\n  switching: { gain: 1 }\n  adaptation: { structure: per_coefficient, gain: [1, 2, 3], gamma: 1 }",
            0.5,
            "controller.adaptation.gain",
            "2 diagonal entries",
        ),
        (
            "  surface: { poles: [-1, -2] }\n  switching: { gain: 1, function: saturation, width: 1.0e-4 }\n  adaptation: { structure: per_coefficient, gain: 1, gamma: 1 }",
            0.5,
            "controller.switching.width",
            "is thinner than beta Ts / 2 = 5.0000e-4: inside it the sampled surface is multiplied by 1 - Ts beta / phi = -9.000 per sample",
        ),
        (
            "  surface: { poles: [-1, -2] }\n  switching: { margin: 2 }",
            0.0,
            "controller.switching",
            "the disturbance bound is 0, so beta = margin x delta_d would be 0",
        ),
        (
            "  surface: { poles: [-1e-4, -2] }\n  switching: { gain: 1 }",
            0.5,
            "controller.surface.poles",
            "the slowest surface pole, 1.000000e-4 rad/s, is too slow for the sample time 0.001 s",
        ),
        (
            "  surface: { poles: [-1, -2] }\n  switching: { gain: 1 }\n  adaptation: { structure: per_coefficient, gain: 1, gamma: 1, initial: { theta_h: 1 } }",
            0.5,
            "controller.adaptation.initial.theta_h",
            "the estimates are: theta_f2, theta_f3, theta_g",
        ),
    ];
    for (controller, disturbance, key, needle) in table {
        let m =
            load_str(&bad(controller, disturbance), "bad.yaml").unwrap_or_else(|e| panic!("{e}"));
        let d = derive(&m).unwrap();
        let errs = design(&m, &d.normal_form, None).unwrap_err();
        let e = errs
            .iter()
            .find(|e| e.key == key)
            .unwrap_or_else(|| panic!("no {key} in {errs}"));
        assert!(e.message.contains(needle), "{key}: {e}");
        assert!(
            e.loc.line >= 10,
            "{e}: the location points into the controller block"
        );
        assert!(e.to_string().starts_with("bad.yaml:"), "{e}");
    }
}

#[test]
fn bad_timing_and_surface_size_are_refused_at_load() {
    let ok = bad(
        "  surface: { poles: [-1, -2] }\n  switching: { gain: 1 }\n  adaptation: { structure: per_coefficient, gain: 1, gamma: 1 }",
        0.5,
    );
    let zero = ok.replace("sample_time: 0.001", "sample_time: 0");
    let e = load_str(&zero, "bad.yaml").unwrap_err().to_string();
    assert!(e.contains("controller.sample_time"), "{e}");
    let long = format!(
        "{ok}scenarios:\n  short:\n    duration: 0.0005\n    reference: {{ kind: sine, amplitude: 1, frequency: 1 }}\n"
    );
    let e = load_str(&long, "bad.yaml").unwrap_err().to_string();
    assert!(e.contains("scenarios.short.duration"), "{e}");
    let poles = ok.replace("poles: [-1, -2]", "poles: [-1, -2, -3]");
    let e = load_str(&poles, "bad.yaml").unwrap_err().to_string();
    assert!(
        e.contains("bad.yaml:11:") && e.contains("needs 2 poles"),
        "{e}"
    );
    // The surface alone decides these: refused at load, at the pole or the coefficients.
    let unstable = ok.replace("poles: [-1, -2]", "poles: [-1, 2]");
    let e = load_str(&unstable, "bad.yaml").unwrap_err().to_string();
    assert_eq!(
        e,
        "bad.yaml:11:26: controller.surface.poles[1]: pole 2 is not in the open left \
         half-plane; every pole must be negative (give complex poles as coefficients)"
    );
    let unstable = ok.replace("poles: [-1, -2]", "coefficients: [1, -1]");
    let e = load_str(&unstable, "bad.yaml").unwrap_err().to_string();
    assert_eq!(
        e,
        "bad.yaml:11:28: controller.surface.coefficients: p(lambda) is not Hurwitz: its roots \
         are 0.500000-0.866025i, 0.500000+0.866025i; every root must have a negative real part"
    );
}

#[test]
fn lumped_and_per_coefficient_agree_with_exact_estimates() {
    // With no adaptation movement (estimates start at nominal = truth, tiny gain), both
    // structures apply the same u: the law is the same function of the true coefficients.
    let m = model("two_wheel.yaml");
    let d = derive(&m).unwrap();
    let mut m1 = m.clone();
    let c1 = m1.controller.as_mut().expect("controller");
    c1.adaptation.gain = Some(gearforge_core::model::Located {
        value: gearforge_core::model::Gain::Scalar(1e-30),
        loc: Default::default(),
    });
    let lumped = design(&m1, &d.normal_form, None).unwrap();
    let mut m2 = m.clone();
    let c2 = m2.controller.as_mut().expect("controller");
    c2.adaptation.structure = gearforge_core::model::Structure::PerCoefficient;
    c2.adaptation.gamma = Some(gearforge_core::model::Located {
        value: 1e-30,
        loc: Default::default(),
    });
    c2.adaptation.gain = Some(gearforge_core::model::Located {
        value: gearforge_core::model::Gain::Scalar(1e-30),
        loc: Default::default(),
    });
    let per = design(&m2, &d.normal_form, None).unwrap();
    let mut a = ReferenceController::new(lumped);
    let mut b = ReferenceController::new(per);
    let w = [0.3, 0.1, -0.2, 0.05, 0.01];
    for k in 0..5 {
        let x = [0.01 * k as f64, 0.02, -0.01, 0.3];
        let (ua, ub) = (a.step(&w, &x), b.step(&w, &x));
        assert!(
            (ua - ub).abs() <= 1e-9 * ua.abs().max(1e-12),
            "{ua} vs {ub}"
        );
    }
}

/// The fault scenarios of two_wheel.yaml (README, "Faults in closed loop"): bounds measured
/// with the projected law, and the printed law (no projection) on the rough plant.
#[test]
fn fault_scenarios_stay_within_their_measured_bounds() {
    let m = model("two_wheel.yaml");
    let d = derive(&m).unwrap();
    let table = [
        // (scenario, bound on |e| after settling, measured)
        ("noisy_sensors", 2e-4),  // 7.5e-5
        ("stiffness_loss", 2e-6), // 3.7e-7
        ("time_varying", 2e-6),   // 3.6e-7
        ("saturation", 2e-6),     // 2.0e-7
        ("jitter", 2e-6),         // 3.6e-7
    ];
    for (scenario, bound) in table {
        let mut s = setup(&m, &d, scenario).unwrap();
        let t = s.run_reference(1).unwrap();
        assert!(t.diverged_at.is_none(), "{scenario}");
        let late = max_abs_after(&t, s.cfg.settle_time);
        assert!(late <= bound, "{scenario}: {late:e} > {bound:e}");
        let e = &s.design.estimates[0];
        assert!(min(&t.estimates[0]) >= e.lo && max(&t.estimates[0]) <= e.hi);
        if scenario == "saturation" {
            assert_eq!(t.metrics.max_abs_u, 0.15, "the limit is reached and held");
        }
    }
    // Without projection, backlash and friction drive kappa-hat negative and tracking is lost;
    // with it, the error stays bounded (0.10 rad).
    let mut printed = m.clone();
    printed.scenarios.get_mut("rough_sine").unwrap().projection =
        Some(gearforge_core::model::Projection::None);
    let mut s = setup(&printed, &d, "rough_sine").unwrap();
    let t = s.run_reference(1).unwrap();
    assert!(
        min(&t.estimates[0]) < 0.0,
        "kappa-hat crosses zero without projection"
    );
    assert!(max_abs_after(&t, 2.5) > 1.0);
}

#[test]
fn initial_estimates_outside_their_box_are_refused_at_their_value() {
    let yaml = bad(
        "  surface: { poles: [-1, -2] }\n  switching: { gain: 1 }\n  adaptation: { structure: per_coefficient, gain: 1, gamma: 1, initial: { theta_f2: 5, theta_f3: 2, theta_g: -1 } }",
        0.5,
    );
    let m = load_str(&yaml, "bad.yaml").unwrap();
    let d = derive(&m).unwrap();
    let errs = design(&m, &d.normal_form, None).unwrap_err();
    assert_eq!(
        errs.to_string(),
        "bad.yaml:13:85: controller.adaptation.initial.theta_f2: the initial estimate theta_f2 = \
         5 lies outside its box [0, 2] (where the parameter ranges put it); give a value inside \
         the box\n\
         bad.yaml:13:110: controller.adaptation.initial.theta_g: the initial estimate theta_g = \
         -1 lies outside its box [0.5, 2] (where the parameter ranges put it); theta_g divides \
         the control law and is positive over the ranges; give a value inside the box"
    );
    // A lumped estimate's box is a ratio to its nominal value.
    let m = model("two_wheel.yaml");
    let d = derive(&m).unwrap();
    let mut m = m.clone();
    m.controller.as_mut().unwrap().adaptation.initial.insert(
        "kappa".into(),
        gearforge_core::model::Located {
            value: 5.0,
            loc: gearforge_core::model::Loc { line: 3, column: 4 },
        },
    );
    let errs = design(&m, &d.normal_form, None).unwrap_err();
    assert_eq!(
        errs.to_string(),
        format!(
            "{}:3:4: controller.adaptation.initial.kappa: the initial estimate kappa = 5 lies \
             outside its box [0.57684, 1.448] (where the parameter ranges put it, as a ratio to \
             its nominal value 882420); give a value inside the box",
            m.file
        )
    );
}
