#![allow(clippy::unwrap_used)]
//! Damped couplings: the zeros of y / u, their proof of stability over the box, the reduced
//! design (`controller.zeros: neglect`), the compensated one (`controller.zeros: compensate`)
//! and the errors that refuse what cannot be proven or designed.

use gearforge_core::control::design;
use gearforge_core::model::load_str;
use gearforge_core::reduce::derive;
use gearforge_core::scenario::setup;

/// Motor, gear stage of ratio i with a damped elastic output shaft (k, d), load.
const GEARED: &str = r#"
name: damped
description: "gear stage of ratio i with a damped elastic output shaft"
parameters:
  J1: { value: 0.02 }
  J2: { value: 1.5 }
  b1: { value: 0.01 }
  b2: { value: 0.3 }
  i: { value: 12.5 }
  k: { nominal: 800, range: [500, 1200] }
  d: { value: 2.0 }
train:
  bodies:
    - { name: motor, inertia: J1, damping: b1 }
    - { name: load, inertia: J2, damping: b2 }
  couplings:
    - { kind: shaft, from: motor, to: load, ratio: i, stiffness: k, damping: d }
  input: motor
  output: load
disturbance: { bound: 0.1 }
controller:
  bandwidth: 2
  sample_time: 0.001
"#;

/// The line of the shaft coupling in [`GEARED`].
fn shaft_line() -> u32 {
    GEARED
        .lines()
        .position(|l| l.contains("kind: shaft"))
        .unwrap() as u32
        + 1
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * a.abs().max(b.abs()).max(1e-300)
}

/// Polynomial product, coefficients lowest degree first.
fn mul(a: &[f64], b: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; a.len() + b.len() - 1];
    for (i, x) in a.iter().enumerate() {
        for (j, y) in b.iter().enumerate() {
            out[i + j] += x * y;
        }
    }
    out
}

fn add(a: &[f64], b: &[f64]) -> Vec<f64> {
    (0..a.len().max(b.len()))
        .map(|i| a.get(i).unwrap_or(&0.0) + b.get(i).unwrap_or(&0.0))
        .collect()
}

#[test]
fn a_damped_shaft_gives_the_closed_form_transfer_function() {
    // J1 phi1'' + b1 phi1' + (c(s) / i)(phi1 / i - phi2) = u and
    // J2 phi2'' + b2 phi2' - c(s)(phi1 / i - phi2) = 0, c(s) = k + d s, give
    // [i^2 P1 (c + P2) + c P2] y = i c u with P_j = J_j s^2 + b_j s: the zero is -k/d. Without
    // the damper (d = 0) the same closed form holds, with no zero.
    let undamped = GEARED.replace(", damping: d }", " }");
    for (text, dd) in [(GEARED.to_owned(), 2.0), (undamped, 0.0)] {
        let m = load_str(&text, "damped.yaml").unwrap();
        let d = derive(&m).unwrap();
        let nf = &d.normal_form;
        assert_eq!(nf.order, 4);
        assert_eq!(nf.relative_degree(), if dd > 0.0 { 3 } else { 4 });
        for k in [500.0, 800.0, 1200.0] {
            let v = |s: &str| match s {
                "k" => Some(k),
                _ => m.parameters.get(s).map(|p| p.nominal()),
            };
            let p = |s: &str| v(s).unwrap();
            let (j1, j2, b1, b2, i) = (p("J1"), p("J2"), p("b1"), p("b2"), p("i"));
            let (p1, p2, c) = ([0.0, b1, j1], [0.0, b2, j2], [k, dd]);
            let den = add(&mul(&[i * i], &mul(&p1, &add(&c, &p2))), &mul(&c, &p2));
            let lead = den[4];
            let (f, g) = nf.eval_at(&v);
            for (kk, fk) in f.iter().enumerate() {
                assert!(
                    close(*fk, -den[kk] / lead, 1e-12),
                    "d {dd}, k {k}: theta_f {f:?} vs {den:?}"
                );
            }
            assert!(close(g, i * k / lead, 1e-12), "d {dd}, k {k}: theta_g {g}");
        }
    }
    let m = load_str(GEARED, "damped.yaml").unwrap();
    let d = derive(&m).unwrap();
    let nf = &d.normal_form;
    let z = &nf.zeros[0];
    assert!(close(z.nominal, -800.0 / 2.0, 1e-12), "{}", z.nominal);
    // The box: k in [500, 1200] and d = 2, so z in [-600, -250], with the upper end negative.
    assert!(close(z.interval.lo(), -600.0, 1e-9) && close(z.interval.hi(), -250.0, 1e-9));
    assert_eq!(z.key, "train.couplings[0]");
    assert_eq!(z.loc.line, shaft_line());
    // The JSON and text reports carry them.
    let json = gearforge_core::reduce::to_json(&d);
    assert!(json.contains("\"relative_degree\": 3"), "{json}");
    assert!(gearforge_core::reduce::to_text(&d).contains("relative degree 3 < 4"));
}

#[test]
fn a_train_with_zeros_is_refused_by_the_design_unless_they_are_neglected() {
    let m = load_str(GEARED, "damped.yaml").unwrap();
    let d = derive(&m).unwrap();
    let e = design(&m, &d.normal_form, None).unwrap_err();
    let hit = e.iter().find(|x| x.key == "train.couplings[0]").unwrap();
    assert_eq!(hit.loc.line, shaft_line(), "{hit}");
    for needle in [
        "[-6.0000e2, -2.5000e2]",
        "relative degree is 3 < 4",
        "zeros: neglect",
    ] {
        assert!(hit.message.contains(needle), "{needle}: {hit}");
    }
    // With `neglect`: the nearest zero, 250 rad/s, is 125 bandwidths away.
    let text = GEARED.replace("  bandwidth: 2\n", "  bandwidth: 2\n  zeros: neglect\n");
    let m = load_str(&text, "damped.yaml").unwrap();
    let designed = design(&m, &d.normal_form, None).unwrap();
    let choice = designed
        .rationale
        .iter()
        .find(|c| c.quantity.starts_with("zeros"))
        .unwrap();
    // The phase the reduced form gives up at the bandwidth: atan(2 / 250).
    let phase = format!(
        "{:.2} deg at the bandwidth",
        (2.0f64 / 250.0).atan().to_degrees()
    );
    assert!(choice.rule.contains(&phase), "{}", choice.rule);
    // Too close to neglect: a bandwidth of 30 rad/s puts the zero at 8.3 bandwidths.
    let close_zero = text.replace("  bandwidth: 2\n", "  bandwidth: 30\n");
    let m = load_str(&close_zero, "damped.yaml").unwrap();
    let e = design(&m, &d.normal_form, None).unwrap_err();
    let hit = e.iter().find(|x| x.key == "controller.zeros").unwrap();
    assert!(hit.message.contains("8.3 x the bandwidth"), "{hit}");
    assert_eq!(
        hit.loc.line,
        text.lines().position(|l| l.contains("zeros:")).unwrap() as u32 + 1
    );
}

#[test]
fn damping_that_may_vanish_is_refused_at_its_coupling() {
    let text = GEARED.replace("d: { value: 2.0 }", "d: { nominal: 1.0, range: [0, 2] }");
    let m = load_str(&text, "damped.yaml").unwrap();
    let e = derive(&m).unwrap_err();
    let hit = e.iter().find(|x| x.key == "train.couplings[0]").unwrap();
    assert!(hit.message.contains("not provably non-zero"), "{hit}");
    assert_eq!(hit.loc.line, shaft_line(), "{hit}");
    // The ratio, like a rigid mesh's, must not be zero anywhere in the box.
    let text = GEARED.replace("i: { value: 12.5 }", "i: { nominal: 1, range: [-1, 2] }");
    let e = load_str(&text, "damped.yaml").unwrap_err();
    let hit = e
        .iter()
        .find(|x| x.key == "train.couplings[0].ratio")
        .unwrap();
    assert!(hit.message.contains("must not be zero"), "{hit}");
    assert_eq!(hit.loc.line, shaft_line(), "{hit}");
}

#[test]
fn the_normal_form_plant_is_refused_for_a_train_with_zeros() {
    let text = format!(
        "{}  zeros: neglect\nscenarios:\n  s:\n    duration: 1\n    reference: {{ kind: sine, amplitude: 1, frequency: 1 }}\n    plant: normal_form\n",
        GEARED.trim_end_matches('\n').to_owned() + "\n"
    );
    let m = load_str(&text, "damped.yaml").unwrap();
    let d = derive(&m).unwrap();
    let e = gearforge_core::scenario::setup(&m, &d, "s").unwrap_err();
    let hit = e.iter().find(|x| x.key == "scenarios.s.plant").unwrap();
    assert!(hit.message.contains("plant: physical"), "{hit}");
}

/// The physical train's measured state for the reduced design is (N(0) / N(s)) y and its
/// derivatives: driven from rest by u = sin(3 t), it starts at 0 and its first entry differs
/// from y by about the neglected lead y' / |z| (the filter 1 / (1 + s / |z|) acting on y).
#[test]
fn the_reduced_state_lags_y_by_the_neglected_zero() {
    use gearforge_core::scenario::train_params;
    use gearforge_core::sim::{PhysicalTrain, Plant, Rk4};
    let m = load_str(GEARED, "damped.yaml").unwrap();
    let d = derive(&m).unwrap();
    let nominal = |s: &str| m.parameters.get(s).map(|p| p.nominal());
    let train =
        PhysicalTrain::new(train_params(d.train.as_ref().unwrap(), &nominal).unwrap()).unwrap();
    let z_abs = -d.normal_form.zeros[0].nominal;
    let mut z = vec![0.0; train.dim()];
    let mut x = vec![0.0; 4];
    let mut rk = Rk4::new(train.dim());
    let h = 1e-4;
    let mut worst = 0.0f64;
    let mut scale = 0.0f64;
    for k in 0..40_000 {
        let t = k as f64 * h;
        train.normal_state(t, &z, &mut x);
        // y and y' from the state (the load's angle and velocity).
        let (y0, y1) = (train.output(&z), z[train.dim() / 2 + 1]);
        // x0 = y - y'/|z| + O(1/|z|^2) for a slow input.
        if t > 2.0 {
            worst = worst.max((x[0] - (y0 - y1 / z_abs)).abs());
            scale = scale.max((y1 / z_abs).abs());
        }
        rk.step(&train, t, &mut z, (3.0 * t).sin(), 0.0, h).unwrap();
    }
    // The first-order term is captured: what is left is at most a fifth of it.
    assert!(
        scale > 0.0 && worst < 0.2 * scale,
        "worst {worst:e}, lead {scale:e}"
    );
}

/// The paper's train tracked on the motor: the output is the input body, so y / u has the load's
/// anti-resonance as zeros (J2 s^2 + b2 s + k r2^2 up to a factor), proven stable; a sensor on
/// that body is refused (the K-filters model y / u without zeros).
#[test]
fn a_collocated_output_has_the_anti_resonance_as_zeros() {
    let src = include_str!("../../models/two_wheel_motor.yaml");
    let m = load_str(src, "two_wheel_motor.yaml").unwrap();
    let d = derive(&m).unwrap();
    let nf = &d.normal_form;
    assert_eq!(nf.relative_degree(), 2);
    let z = nf.internal.as_ref().unwrap();
    assert_eq!(z.bodies, vec!["wheel2".to_owned()]);
    let p = |s: &str| m.parameters.get(s).map(|p| p.nominal()).unwrap();
    let k = p("c") * p("delta").cos().powi(2);
    let a: Vec<f64> = z.coefficients.iter().map(|c| c.1).collect();
    let scale = a[2] / p("J2");
    assert!(
        close(a[1], scale * p("b2"), 1e-12) && close(a[0], scale * k * p("r2").powi(2), 1e-12),
        "{a:?}"
    );
    // The shipped design compensates the zeros at 60 rad/s. With `zeros: neglect` 30 rad/s
    // is designed, and 40 is refused as too close (the compensation then offered).
    design(&m, nf, None).unwrap();
    let neglect = src.replace("zeros: compensate", "zeros: neglect");
    for (bandwidth, ok) in [(30, true), (40, false)] {
        let text = neglect.replace("  bandwidth: 60 ", &format!("  bandwidth: {bandwidth} "));
        let mb = load_str(&text, "two_wheel_motor.yaml").unwrap();
        match design(&mb, nf, None) {
            Ok(_) => assert!(ok, "{bandwidth}"),
            Err(e) => {
                assert!(!ok, "{bandwidth}: {e}");
                let hit = e.iter().find(|x| x.key == "controller.zeros").unwrap();
                assert!(
                    hit.message.contains("8.1 x the bandwidth")
                        && hit.message.contains("zeros: compensate"),
                    "{hit}"
                );
            }
        }
    }
    // A sensor on the tracked motor: with the zeros neglected the filters would model the
    // reading without its anti-resonances, and it is refused at `sensors`, naming the
    // compensation; compensated, the reading is fed through the nominal 1 / q(s), and over
    // this box (stiffness within 40 %) the loop with the filters is unstable at the soft
    // corner, where the anti-resonance is 24 % below the filter's
    // (models/two_wheel_motor_encoder.yaml designs within 20 %).
    let sensed = src.replace(
        "disturbance:",
        "sensors:\n  - { body: wheel1, kind: encoder, counts_per_rev: 131072 }\ndisturbance:",
    );
    let neglected = sensed
        .replace("zeros: compensate", "zeros: neglect")
        .replace("  bandwidth: 60 ", "  bandwidth: 30 ");
    for (text, want) in [
        (neglected, "anti-resonances"),
        (sensed, "unstable at the corner c = 600000"),
    ] {
        let ms = load_str(&text, "two_wheel_motor.yaml").unwrap();
        let e = design(&ms, nf, None).unwrap_err();
        let hit = e.iter().find(|x| x.key == "sensors").unwrap();
        assert!(hit.message.contains(want), "{hit}");
        if want == "anti-resonances" {
            assert!(hit.message.contains("zeros: compensate"), "{hit}");
        } else {
            // The hint names the narrowed box over which both loops pass, and it designs.
            let hint = "narrow the parameter ranges: at 50 % of their width about nominal \
                        (c in [8.0000e5, 1.2000e6], delta in [3.2500e-1, 3.7500e-1]) both \
                        loops pass";
            assert!(hit.message.contains(hint), "{hit}");
            let narrowed = text
                .replace("range: [6.0e5, 1.4e6]", "range: [8.0e5, 1.2e6]")
                .replace("range: [0.3, 0.4]", "range: [0.325, 0.375]");
            let mn = load_str(&narrowed, "two_wheel_motor.yaml").unwrap();
            design(&mn, nf, None).unwrap();
        }
    }
}

/// An `equations` plant with a damper across the spring derives its zero, and its physical
/// scenario is refused: that plant measures y's own derivatives, not the reduced state.
#[test]
fn an_equations_plant_with_zeros_is_refused_as_a_physical_scenario() {
    let text = r#"
name: eq_damped
description: "two inertias, a damped spring between them"
parameters:
  J1: { value: 0.02 }
  J2: { value: 1.5 }
  d: { value: 2.0 }
  k: { nominal: 800, range: [500, 1200] }
equations:
  coordinates: [p1, p2]
  input: u
  output: p2
  equations:
    - "J1*p1'' + d*(p1' - p2') + k*(p1 - p2) = u"
    - "J2*p2'' - d*(p1' - p2') - k*(p1 - p2) = 0"
disturbance: { bound: 0.1 }
controller:
  bandwidth: 2
  sample_time: 0.001
  zeros: neglect
scenarios:
  s:
    duration: 1
    reference: { kind: sine, amplitude: 1, frequency: 1 }
    plant: physical
"#;
    let m = load_str(text, "eq.yaml").unwrap();
    let d = derive(&m).unwrap();
    assert_eq!(d.normal_form.relative_degree(), 3);
    assert!(close(d.normal_form.zeros[0].nominal, -400.0, 1e-12));
    let e = gearforge_core::scenario::setup(&m, &d, "s").unwrap_err();
    let hit = e.iter().find(|x| x.key == "scenarios.s.plant").unwrap();
    assert!(
        hit.message.contains("describe the plant as a `train`"),
        "{hit}"
    );
}

/// Max |e| over the whole run and max |w'| (by differences of the recorded w) of a scenario.
fn whole_run(src: &str, name: &str, truth: &[(&str, f64)]) -> (f64, f64) {
    let m = load_str(src, "model.yaml").unwrap();
    let d = derive(&m).unwrap();
    let base = setup(&m, &d, name).unwrap();
    let truth: std::collections::BTreeMap<String, f64> =
        truth.iter().map(|(k, v)| ((*k).to_owned(), *v)).collect();
    let mut s = base.with_truth(&truth).unwrap();
    let t = s.run_reference(1).unwrap();
    assert!(t.diverged_at.is_none(), "{name}");
    let speed =
        t.t.windows(2)
            .zip(t.w.windows(2))
            .map(|(t, w)| ((w[1] - w[0]) / (t[1] - t[0])).abs())
            .fold(0.0f64, f64::max);
    (t.metrics.max_abs_e, speed)
}

/// The robot joint's zero at -K/D: neglected, the link lags the reduced output by about
/// |w'| D / K while it moves; compensated (the reference through 1 / (1 + s D / K) at the
/// nominal K), the link itself tracks, and off nominal only the zero's own spread is left,
/// about |w'| D |1 / K - 1 / K_nominal|.
#[test]
fn compensating_the_zero_makes_the_link_itself_track() {
    let src = include_str!("../../models/robot_joint.yaml");
    assert!(src.contains("zeros: compensate"));
    let neglect = src.replace("zeros: compensate", "zeros: neglect");
    let (d, k_nominal) = (6.0, 1.0e4);
    let (e_neglect, speed) = whole_run(&neglect, "move", &[]);
    let lag = speed * d / k_nominal;
    // Measured 1.5e-3 rad for |w'| D / K = 1.1e-3.
    assert!(
        (0.5 * lag..=2.0 * lag).contains(&e_neglect),
        "neglected: {e_neglect:e} against |w'| D/K = {lag:e}"
    );
    let (e_comp, _) = whole_run(src, "move", &[]);
    // Measured 1.6e-5 rad: the adaptation's own transient.
    assert!(e_comp < 0.05 * lag, "compensated: {e_comp:e}");
    for k in [8.0e3, 1.2e4] {
        let (e_k, _) = whole_run(src, "move", &[("K", k)]);
        let spread = speed * d * (1.0 / k - 1.0 / k_nominal).abs();
        let (e_n, _) = whole_run(&neglect, "move", &[("K", k)]);
        assert!(
            e_k <= 2.0 * spread + 5e-5 && e_k < 0.5 * e_n,
            "K = {k}: compensated {e_k:e}, spread {spread:e}, neglected {e_n:e}"
        );
    }
}

/// The paper's train tracked on the motor, its two zeros (the load's anti-resonance)
/// compensated at 60 rad/s, where neglecting them is refused: the sine is tracked to the
/// tenth of a micro-radian, where the neglecting design at 30 rad/s keeps the mesh
/// deflection w'' / |z|^2.
#[test]
fn compensating_a_pair_of_zeros_removes_the_mesh_deflection() {
    let src = include_str!("../../models/two_wheel_motor.yaml");
    let m = load_str(src, "two_wheel_motor.yaml").unwrap();
    let d = derive(&m).unwrap();
    let late = |text: &str| {
        let m = load_str(text, "two_wheel_motor.yaml").unwrap();
        let mut s = setup(&m, &d, "sine").unwrap();
        s.run_reference(1).unwrap().metrics.max_abs_e_after_settle
    };
    // |z|^2 = c cos^2(delta) r2^2 / J2 at nominal; w'' = 4 rad/s^2 on this sine.
    let p = |s: &str| m.parameters.get(s).map(|p| p.nominal()).unwrap();
    let z2 = p("c") * p("delta").cos().powi(2) * p("r2").powi(2) / p("J2");
    let deflection = 4.0 / z2;
    let neglected = late(
        &src.replace("zeros: compensate", "zeros: neglect")
            .replace("  bandwidth: 60 ", "  bandwidth: 30 "),
    );
    // Measured 2.2e-5 rad for w'' / |z|^2 = 2.2e-5.
    assert!(
        (0.7 * deflection..=1.5 * deflection).contains(&neglected),
        "neglected {neglected:e}, deflection {deflection:e}"
    );
    // Measured 1.1e-7 rad.
    let compensated = late(src);
    assert!(
        compensated < 0.02 * deflection,
        "compensated {compensated:e}"
    );
}
