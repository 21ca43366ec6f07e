//! Design from physical specifications (docs/method.md, section 5): every number the design
//! chooses against its closed form, the convergence time against a simulation, and each design
//! check refused (or warned) at its line and column.
#![allow(clippy::unwrap_used)]

use gearforge_core::Project;
use gearforge_core::control::{Design, coefficients_from_poles, kinematic_gain};
use gearforge_core::model::{Plant, load_str};

fn project(yaml: &str) -> Project {
    Project::from_bytes(yaml.as_bytes(), "m.yaml").unwrap_or_else(|e| panic!("{e}"))
}

fn design(yaml: &str) -> Design {
    project(yaml)
        .design()
        .unwrap_or_else(|e| panic!("{e}"))
        .clone()
}

/// The design's error messages (`file:line:column: key: message`), one per line.
fn refused(yaml: &str) -> String {
    match project(yaml).design() {
        Ok(_) => panic!("designed, but should be refused:\n{yaml}"),
        Err(e) => e.errors.to_string(),
    }
}

/// Runs `scenario` of `yaml` with the reference controller and asserts its acceptance.
fn assert_scenario_passes(yaml: &str, scenario: &str) {
    let m = load_str(yaml, "m.yaml").unwrap();
    let d = gearforge_core::reduce::derive(&m).unwrap();
    let mut s = gearforge_core::scenario::setup(&m, &d, scenario).unwrap();
    let t = s.run_reference(100).unwrap();
    let verdict = s.judge(&t);
    assert!(verdict.passed(), "{scenario}: {verdict}");
}

fn relative(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// Three significant digits, as the design rounds what it chooses.
fn round3(x: f64) -> f64 {
    let e = x.abs().log10().floor() as i32 - 2;
    (x / 10f64.powi(e)).round() * 10f64.powi(e)
}

fn two_wheel(disturbance: &str, controller: &str) -> String {
    let text = include_str!("../../models/two_wheel.yaml");
    let start = text.find("disturbance:").unwrap();
    let end = text.find("\nscenarios:").unwrap();
    format!(
        "{}{disturbance}\ncontroller:\n{controller}{}",
        &text[..start],
        &text[end..]
    )
}

const TW_CONTROLLER: &str = "  bandwidth: 40\n  sample_time: 1.0e-4\n  actuator_limit: 5.0\n";

/// theta_g = c cos^2(delta) r1 r2 / (J1 J2) is largest at c = 1.4e6, delta = 0.3.
fn two_wheel_theta_g_max() -> f64 {
    1.4e6 * 0.3f64.cos().powi(2) * 0.02 * 0.05 / (2.5e-3 * 1.2e-2)
}

#[test]
fn the_bandwidth_places_every_pole() {
    let d = design(&two_wheel("disturbance: { torque: 5.0e-3 }", TW_CONTROLLER));
    // (p + 40)^3 = p^3 + 120 p^2 + 4800 p + 64000.
    assert_eq!(d.surface, vec![64000.0, 4800.0, 120.0]);
    assert_eq!(d.surface, coefficients_from_poles(&[-40.0; 3]));
}

#[test]
fn a_torque_at_the_input_enters_through_the_largest_theta_g() {
    let d = design(&two_wheel(
        "disturbance: { torque: 5.0e-3, at: wheel1 }",
        TW_CONTROLLER,
    ));
    let delta = two_wheel_theta_g_max() * 5.0e-3;
    // beta = 3 delta_d and phi = 2 beta Ts, each rounded to three digits.
    assert!(relative(d.beta, round3(3.0 * delta)) < 1e-12, "{}", d.beta);
    assert!(
        relative(d.width, round3(2.0 * d.beta * 1.0e-4)) < 1e-12,
        "{}",
        d.width
    );
    let explained = d.explain();
    assert!(explained.contains("delta_d"), "{explained}");
    assert!(explained.contains(&format!("{:.4e}", delta)), "{explained}");
}

#[test]
fn a_torque_on_the_output_is_referred_by_the_gear_ratio() {
    // By virtual work a torque on wheel 2 does the work of (r1 / r2) tau at wheel 1.
    let at_input = design(&two_wheel("disturbance: { torque: 0.01 }", TW_CONTROLLER));
    let at_output = design(&two_wheel(
        "disturbance: { torque: 0.01, at: wheel2 }",
        TW_CONTROLLER,
    ));
    let expected = round3(3.0 * two_wheel_theta_g_max() * 0.01 * 0.02 / 0.05);
    assert!(
        relative(at_output.beta, expected) < 1e-12,
        "{}",
        at_output.beta
    );
    assert!(at_output.beta < at_input.beta);
    // Two torques add, each referred by its own gain.
    let both = design(&two_wheel(
        "disturbance:\n  torques: [{ torque: 0.01 }, { torque: 0.01, at: wheel2 }]",
        TW_CONTROLLER,
    ));
    let sum = round3(3.0 * two_wheel_theta_g_max() * 0.01 * (1.0 + 0.4));
    assert!(relative(both.beta, sum) < 1e-12, "{}", both.beta);
}

#[test]
fn kinematic_gains_follow_meshes_shafts_and_rigid_meshes() {
    let m = load_str(include_str!("../../models/conveyor4.yaml"), "c.yaml").unwrap();
    let Plant::Train(t) = &m.plant else {
        panic!("a train")
    };
    let gain = |b: &str| kinematic_gain(t, &m.parameters, b).unwrap();
    // motor -shaft- gear_in -rigid mesh 15- drive -mesh (equal radii)- tail.
    for (body, g) in [
        ("motor", 1.0),
        ("gear_in", 1.0),
        ("drive", 1.0 / 15.0),
        ("tail", 1.0 / 15.0),
    ] {
        let iv = gain(body);
        assert!(
            relative(iv.lo(), g) < 1e-12 && relative(iv.hi(), g) < 1e-12,
            "{body}: [{}, {}]",
            iv.lo(),
            iv.hi()
        );
    }
    let m = load_str(include_str!("../../models/three_body.yaml"), "t.yaml").unwrap();
    let Plant::Train(t) = &m.plant else {
        panic!("a train")
    };
    // motor -mesh r_m = 0.015, r_w = 0.06- wheel -shaft- load.
    let iv = kinematic_gain(t, &m.parameters, "load").unwrap();
    assert!(relative(iv.hi(), 0.25) < 1e-12, "{}", iv.hi());
}

/// y'' = a y' + u with a unknown: the lumped estimate rho = a / 1 has the regressor x2, whose
/// amplitude on the design motion sin(omega t) is omega.
fn second_order(controller: &str, scenarios: &str) -> String {
    format!(
        "name: so\ndescription: d\nparameters:\n  a: {{ nominal: 1.0, range: [0.5, 2.0] }}\n\
         normal_form: {{ order: 2, theta_f: [\"0\", a], theta_g: \"1\" }}\n\
         disturbance: {{ torque: 1.0 }}\ncontroller:\n{controller}{scenarios}"
    )
}

#[test]
fn the_adaptation_gain_is_the_convergence_time_on_the_design_motion() {
    let d = design(&second_order("  bandwidth: 2\n  sample_time: 1.0e-3\n", ""));
    let (beta, phi, omega) = (3.0, 6.0e-3, 2.0);
    assert_eq!((d.beta, d.width), (beta, phi));
    // T_a = 20 / bandwidth = 10 s; Gamma = beta / (phi T_a omega^2).
    let expected = round3(beta / (phi * 10.0 * omega * omega));
    assert!(relative(d.gain[0][0], expected) < 1e-12, "{:?}", d.gain);
    let given = design(&second_order(
        "  bandwidth: 2\n  sample_time: 1.0e-3\n  adaptation: { convergence_time: 2.5 }\n",
        "",
    ));
    assert!(relative(given.gain[0][0], 4.0 * expected) < 1e-2);
}

#[test]
fn the_estimate_converges_with_the_stated_time_constant() {
    // On the design motion (w = sin(2 t)) with the true a = 1.5, inside the layer
    // s = -(phi / beta) x2 rhotilde, so rhotilde' = -(Gamma phi / beta) x2^2 rhotilde: on
    // average x2^2 = omega^2 / 2, a decay with time constant 2 T_a = 20 s.
    let yaml = second_order(
        "  bandwidth: 2\n  sample_time: 1.0e-3\n",
        "scenarios:\n  design_motion:\n    duration: 40\n    reference: { kind: sine, amplitude: 1, frequency: 2 }\n    initial_state: [0, 2]\n    truth: { a: 1.5 }\n",
    );
    let p = project(&yaml);
    let mut setup = p.scenario("design_motion").unwrap();
    let trace = setup.run_reference(1).unwrap();
    let at = |t: f64| {
        let k = trace.t.iter().position(|x| *x >= t).unwrap();
        (trace.estimates[0][k] - 1.5).abs()
    };
    let (e0, e20, e40) = (at(0.0), at(20.0), at(39.99));
    assert!((e0 - 0.5).abs() < 1e-9, "{e0}");
    let (r20, r40) = (e20 / e0, e40 / e0);
    let (x20, x40) = ((-1.0f64).exp(), (-2.0f64).exp());
    assert!(
        r20 > 0.8 * x20 && r20 < 1.25 * x20,
        "after 20 s {r20}, expected {x20}"
    );
    assert!(
        r40 > 0.8 * x40 && r40 < 1.25 * x40,
        "after 40 s {r40}, expected {x40}"
    );
}

/// `needle` names the line it is on (first occurrence), and the column is where `at` starts
/// on that line: `m.yaml:<line>:<column>: <key>: <message start>`.
fn located(yaml: &str, needle: &str, at: &str) -> String {
    let (i, line) = yaml
        .lines()
        .enumerate()
        .find(|(_, l)| l.contains(needle))
        .unwrap_or_else(|| panic!("no `{needle}`"));
    let col = line
        .find(at)
        .unwrap_or_else(|| panic!("no `{at}` in `{line}`"))
        + 1;
    format!("m.yaml:{}:{col}:", i + 1)
}

#[test]
fn a_boundary_layer_that_chatters_is_refused_at_its_width() {
    let yaml = two_wheel(
        "disturbance: { torque: 5.0e-3 }",
        "  bandwidth: 40\n  switching: { function: saturation, width: 0.05 }\n  sample_time: 1.0e-4\n",
    );
    let e = refused(&yaml);
    let at = located(&yaml, "width: 0.05", "0.05");
    assert!(
        e.contains(&format!("{at} controller.switching.width: the boundary layer 5.0000e-2 is thinner than beta Ts / 2")),
        "{e}"
    );
}

#[test]
fn a_switching_gain_below_the_disturbance_is_refused_at_the_gain() {
    let yaml = two_wheel(
        "disturbance: { torque: 5.0e-3 }",
        "  bandwidth: 40\n  switching: { gain: 1.0e5, function: saturation }\n  sample_time: 1.0e-4\n",
    );
    let e = refused(&yaml);
    let at = located(&yaml, "gain: 1.0e5", "1.0e5");
    assert!(
        e.contains(&format!(
            "{at} controller.switching.gain: beta = 100000 must exceed the disturbance bound"
        )),
        "{e}"
    );
}

#[test]
fn an_elastic_mode_above_nyquist_is_refused_at_the_sample_time() {
    // The mesh mode is 433..686 rad/s; at Ts = 20 ms the Nyquist frequency is 157 rad/s.
    let yaml = two_wheel(
        "disturbance: { torque: 5.0e-3 }",
        "  bandwidth: 10\n  sample_time: 2.0e-2\n",
    );
    let e = refused(&yaml);
    let at = located(&yaml, "sample_time: 2.0e-2", "2.0e-2");
    assert!(
        e.contains(&format!(
            "{at} controller.sample_time: the train's fastest elastic mode, 6.860265e2 rad/s"
        )) && e.contains("above the Nyquist frequency pi/Ts = 1.570796e2 rad/s"),
        "{e}"
    );
}

#[test]
fn an_elastic_mode_inside_the_bandwidth_is_a_located_warning() {
    let yaml = two_wheel(
        "disturbance: { torque: 5.0e-3 }",
        "  bandwidth: 500\n  sample_time: 5.0e-5\n",
    );
    let d = design(&yaml);
    let at = located(&yaml, "bandwidth: 500", "500");
    let w: Vec<String> = d.warnings.iter().map(ToString::to_string).collect();
    assert!(
        w.iter().any(|w| w.starts_with(&format!(
            "{at} controller.bandwidth: the train's slowest elastic mode, 4.329966e2 rad/s"
        ))),
        "{w:?}"
    );
    // check prints it.
    let report = project(&yaml).check().unwrap().to_string();
    assert!(report.contains("warning: m.yaml:"), "{report}");
}

#[test]
fn a_sampled_loop_unstable_in_the_box_is_refused_with_what_would_pass() {
    // conveyor4 at Ts = 0.2 ms: with the estimates at nominal the in-layer loop is unstable at
    // a corner of the box; the simulation of that corner loses tracking (measured: |e| 16 rad
    // after 3 s on `start`).
    let yaml = include_str!("../../models/conveyor4.yaml")
        .replace("sample_time: 1.0e-4 ", "sample_time: 2.0e-4 ");
    let e = refused(&yaml);
    let at = located(&yaml, "sample_time: 2.0e-4", "2.0e-4");
    assert!(
        e.contains(&format!(
            "{at} controller.sample_time: the sampled loop is unstable at the corner J_t = 1, k_b = 260000 of the parameter box"
        )) && e.contains("bandwidths that pass:")
            && e.contains("a sample time of 1.000e-4 s passes"),
        "{e}"
    );
}

#[test]
fn every_shipped_model_designs_without_warnings() {
    for name in [
        "conveyor4",
        "gearbox2",
        "robot_joint",
        "three_body",
        "two_wheel",
        "two_wheel_equations",
        "vcm2012",
    ] {
        let path = format!("{}/../models/{name}.yaml", env!("CARGO_MANIFEST_DIR"));
        let p = Project::from_path(&path).unwrap_or_else(|e| panic!("{e}"));
        let d = p.design().unwrap_or_else(|e| panic!("{e}"));
        assert!(d.warnings.is_empty(), "{name}: {:?}", d.warnings);
    }
}

#[test]
fn extreme_specifications_are_refused_with_a_reason_not_a_panic() {
    for (from, to, key) in [
        (
            "bandwidth: 40 ",
            "bandwidth: 1.0e-300 ",
            "controller.bandwidth",
        ),
        (
            "  actuator_limit: 5.0",
            "  adaptation: { convergence_time: 1.0e-300 }\n  actuator_limit: 5.0",
            "controller.adaptation.convergence_time",
        ),
        (
            "  actuator_limit: 5.0",
            "  adaptation: { convergence_time: 1.0e300 }\n  actuator_limit: 5.0",
            "controller.adaptation.gain",
        ),
        (
            "  actuator_limit: 5.0",
            "  switching: { margin: 1.0e300 }\n  actuator_limit: 5.0",
            "controller.adaptation.gain",
        ),
    ] {
        let yaml = include_str!("../../models/two_wheel.yaml").replace(from, to);
        assert_ne!(yaml, include_str!("../../models/two_wheel.yaml"), "{from}");
        let e = refused(&yaml);
        assert!(e.contains(&format!(": {key}: ")), "{to}: {e}");
        assert!(
            !e.contains("000000000000"),
            "{to}: unreadable number in {e}"
        );
    }
    // A bandwidth beyond any sampled controller is refused at load, at its value.
    let yaml = include_str!("../../models/two_wheel.yaml")
        .replace("bandwidth: 40 ", "bandwidth: 1.0e300 ");
    let Err(e) = Project::from_bytes(yaml.as_bytes(), "m.yaml") else {
        panic!("loaded");
    };
    assert_eq!(
        e.details(),
        [
            "m.yaml:39:14: controller.bandwidth: the bandwidth 1e300 rad/s is out of range: at most 1e9 rad/s"
        ]
    );
}

#[test]
fn poles_too_slow_for_the_sample_time_are_refused_at_the_surface() {
    let yaml = two_wheel(
        "disturbance: { torque: 5.0e-3 }",
        "  surface: { poles: [-1.0e-4, -40, -40] }\n  sample_time: 1.0e-4\n",
    );
    let e = refused(&yaml);
    let at = located(&yaml, "poles: [-1.0e-4", "{ poles");
    assert!(
        e.contains(&format!(
            "{at} controller.surface.poles: the slowest surface pole, 1.000000e-4 rad/s, is too slow"
        )),
        "{e}"
    );
}

/// A new user's winch axis: servo - gear mesh - drum shaft - drum, one 16-bit drum encoder,
/// the drum's inertia and its shaft's stiffness within +-17 %; `BANDWIDTH` in rad/s.
const WINCH: &str = r#"
name: winch
description: "servo - gear mesh - shaft - drum"
parameters:
  J_m: { value: 4.0e-4, unit: "kg m^2" }
  J_g: { value: 2.0e-3, unit: "kg m^2" }
  J_d: { nominal: 0.3, range: [0.25, 0.35], unit: "kg m^2" }
  r_m: { value: 0.01, unit: "m" }
  r_g: { value: 0.05, unit: "m" }
  k_m: { value: 5.0e5, unit: "N/m" }
  b_m: { value: 2.0e-4, unit: "N m s/rad" }
  b_g: { value: 1.0e-3, unit: "N m s/rad" }
  b_d: { value: 5.0e-2, unit: "N m s/rad" }
  k_s: { nominal: 4000.0, range: [3500.0, 4500.0], unit: "N m/rad" }
train:
  bodies:
    - { name: servo, inertia: J_m, damping: b_m }
    - { name: gear, inertia: J_g, damping: b_g }
    - { name: drum, inertia: J_d, damping: b_d }
  couplings:
    - { kind: mesh, from: servo, to: gear, radii: [r_m, r_g], stiffness: k_m }
    - { kind: shaft, from: gear, to: drum, stiffness: k_s }
  input: servo
  output: drum
sensors:
  - { body: drum, kind: encoder, counts_per_rev: 65536 }
disturbance:
  torques: [{ torque: 0.05, at: servo }]
controller:
  bandwidth: BANDWIDTH
  sample_time: 1.0e-4
  actuator_limit: 3.0
scenarios:
  sway_corner:
    duration: 6
    reference: { kind: sine, amplitude: 0.5, frequency: 0.5 }
    plant: physical
    truth: { J_d: 0.25, k_s: 4500 }
    expect: { max_error: 1.0e-3 }
"#;

#[test]
fn the_bandwidth_hint_looks_faster_too_and_what_it_names_tracks() {
    // At 15 rad/s the in-layer loop is unstable at the light, stiff corner whatever the
    // sample time down to Ts / 256, and no slower bandwidth passes: the nominal estimates'
    // mismatch there needs a faster loop. The hint used to try up to 4 x (60 rad/s) and then
    // said "lower the bandwidth"; it now names the faster ones, and the first of them designs
    // and tracks at that corner (measured at 120 rad/s over the nominal point and the four corners:
    // 7.3e-5 .. 1.4e-4 rad on this sine, 2.1e-4 .. 6.2e-4 on a 3 rad move against friction).
    let e = refused(&WINCH.replace("BANDWIDTH", "15"));
    assert!(
        e.contains("unstable at the corner J_d = 0.25, k_s = 4500")
            && e.contains("bandwidths that pass: 120, "),
        "{e}"
    );
    assert!(!e.contains("lower the bandwidth"), "{e}");
    assert_scenario_passes(&WINCH.replace("BANDWIDTH", "120"), "sway_corner");
}

#[test]
fn a_bandwidth_too_fast_for_the_filters_names_the_bandwidths_at_which_both_loops_pass() {
    // At 560 rad/s the winch's loop on the exact state passes, but with the K-filters it is
    // unstable for every candidate disturbance pole: the error names the bandwidths at which
    // both checks pass, and each of them designs. (At 480 rad/s it designs: the sensor's noise
    // raised 256 x, every corner tracking a 0.5 rad sine within 5.5e-5 rad. It was refused
    // while the loop was formed with both filters, whose repeated poles it did not resolve.)
    let e = refused(&WINCH.replace("BANDWIDTH", "560"));
    let hint = "bandwidths at which both loops pass: ";
    assert!(
        e.contains("sensors: with the K-filters' disturbance pole at 2800 rad/s the sampled loop is unstable")
            && e.contains(
                "no disturbance pole of 5, 7, 10, 14, 20, 28 x the bandwidth passes, with the \
                 sensor's noise as it is or raised 4, 16, 64, 256, 1024 x; "
            )
            && e.contains(hint),
        "{e}"
    );
    let listed = &e[e.find(hint).unwrap() + hint.len()..];
    let listed = &listed[..listed.find(" rad/s").unwrap()];
    let bandwidths: Vec<&str> = listed.split(", ").collect();
    assert!(bandwidths.contains(&"140"), "{listed}");
    // 70 rad/s passes with the filters but not on the exact state (as 60 in the first test):
    // left out.
    assert!(!bandwidths.contains(&"70"), "{listed}");
    for b in bandwidths {
        design(&WINCH.replace("BANDWIDTH", b));
    }
}

/// A camera pan axis: a servo, a 10:1 gearhead, an elastic output shaft and a payload that
/// varies with the camera, read by a 20-bit payload encoder (a train written for these tests).
const PAN: &str = r#"
name: pan_axis
description: "servo, 10:1 gearhead, elastic output shaft, payload; 20-bit payload encoder"
parameters:
  Jm: { value: 8.0e-5, unit: "kg m^2" }
  Jg: { value: 2.0e-5, unit: "kg m^2" }
  Jp: { nominal: 0.03, range: [0.02, 0.04], unit: "kg m^2" }
  bm: { value: 2.0e-5, unit: "N m s/rad" }
  bp: { value: 5.0e-3, unit: "N m s/rad" }
  k:  { nominal: 200, range: [150, 250], unit: "N m/rad" }
train:
  bodies:
    - { name: motor, inertia: Jm, damping: bm }
    - { name: gear, inertia: Jg }
    - { name: payload, inertia: Jp, damping: bp }
  couplings:
    - { kind: rigid_mesh, from: motor, to: gear, ratio: 10 }
    - { kind: shaft, from: gear, to: payload, stiffness: k }
  input: motor
  output: payload
sensors:
  - { body: payload, kind: encoder, counts_per_rev: 1048576 }
disturbance: { torque: 8.0e-3, at: motor }
controller:
  bandwidth: 25
  sample_time: SAMPLE_TIME
  actuator_limit: 0.6
scenarios:
  pan_corner:
    duration: 4
    step: 2.0e-5
    reference: { kind: move, distance: 1.5, max_velocity: 2.0, max_acceleration: 8.0, start: 0.2 }
    plant: physical
    coulomb: [{ body: motor, torque: 0.008 }]
    truth: { Jp: 0.02, k: 250 }
    expect: { max_error: 1.0e-3 }
"#;

#[test]
fn a_loop_with_the_filters_unstable_at_every_pole_trusts_the_reading_less_or_names_the_sample_time()
{
    // At 25 rad/s and 0.2 ms the loop with the K-filters is unstable at the light, stiff corner
    // for every candidate disturbance pole with the sensor's own noise. With the noise raised
    // 4 x (the Kalman poles slower) it is stable everywhere, but there its 74.9 Hz mode is
    // damped 0.002 and carries 70 % of u's jitter from the counts: a hum (a sine at that corner
    // hummed at 74.8 Hz, +-1.9e-2 N m). With 16 x it is stable and quiet everywhere, and the
    // move tracks at that corner (measured 8.1e-4 rad after settling).
    let run = |yaml: &str| assert_scenario_passes(yaml, "pan_corner");
    let yaml = PAN.replace("SAMPLE_TIME", "2.0e-4");
    let des = design(&yaml);
    match &des.estimator {
        Some(gearforge_core::control::EstimatorDesign::KFilter(k)) => {
            assert_eq!(k.noise_scale, 16.0, "{:?}", k.poles);
        }
        other => panic!("K-filters expected, not {other:?}"),
    }
    let why = des
        .rationale
        .iter()
        .find(|c| c.quantity == "estimator")
        .map(|c| c.rule.clone())
        .unwrap_or_default();
    assert!(
        why.contains("against 16 x the sensor's step^2 / 12")
            && why.contains("unstable at the corner Jp = 0.02, k = 250")
            && why.contains("u hummed with the filters first chosen"),
        "{why}"
    );
    run(&yaml);
    // At 60 rad/s no noise factor helps: the error names the bandwidths at which both loops pass
    // and the sample time that does at 60 rad/s, and there the move tracks at that corner
    // (measured 1.8e-4 rad after settling; 1.8e-4 .. 2.1e-4 over the box).
    let fast = PAN.replace("bandwidth: 25", "bandwidth: 60");
    let e = refused(&fast.replace("SAMPLE_TIME", "2.0e-4"));
    assert!(
        e.contains("raised 4, 16, 64, 256, 1024 x; ")
            && e.contains("bandwidths at which both loops pass: ")
            && e.contains("at this bandwidth a sample time of 1.000e-4 s passes"),
        "{e}"
    );
    let yaml = fast.replace("SAMPLE_TIME", "1.0e-4");
    design(&yaml);
    run(&yaml);
}

/// A BLDC axis (10:1 gearbox, elastic output shaft, load) at 1 ms, the shaft's stiffness in
/// `k_s`, the load's inertia in [5e-3, 1.2e-2].
fn bldc_axis(k_s: &str, j_l: &str) -> String {
    format!(
        r#"
name: bldc_axis
description: "BLDC, 10:1 spur gearbox, elastic shaft, load"
parameters:
  J_m: {{ value: 1.2e-5 }}
  J_g: {{ value: 4.0e-5 }}
  J_l: {{ nominal: 8.0e-3, range: {j_l} }}
  i_g: {{ value: 10 }}
  k_s: {{ nominal: 60.0, range: {k_s} }}
  b_m: {{ value: 1.0e-5 }}
  b_l: {{ value: 2.0e-3 }}
train:
  bodies:
    - {{ name: motor, inertia: J_m, damping: b_m }}
    - {{ name: gear, inertia: J_g }}
    - {{ name: load, inertia: J_l, damping: b_l }}
  couplings:
    - {{ kind: rigid_mesh, from: motor, to: gear, ratio: i_g }}
    - {{ kind: shaft, from: gear, to: load, stiffness: k_s }}
  input: motor
  output: load
disturbance: {{ torques: [{{ torque: 0.003, at: motor }}, {{ torque: 0.02, at: load }}] }}
controller:
  bandwidth: 14
  sample_time: 5.0e-4
  actuator_limit: 0.25
"#
    )
}

/// A robot wrist through a 50:1 gear stage with backlash, read at the link.
const WRIST: &str = include_str!("../../tests/fixtures/wrist.yaml");

#[test]
fn a_refusal_nothing_helps_says_what_was_tried_and_that_the_nominal_train_fails_too() {
    let e = refused(WRIST);
    assert!(
        e.contains("coupling 1's stiffness at 10 % (its backlash)")
            && e.contains("nothing the design tries passes: no bandwidth of 3.75, 7.5")
            && e.contains("and no box narrowed to 50, 25, 10 % of its width about nominal, nor the nominal train alone")
            && !e.contains("narrow the parameter ranges"),
        "{e}"
    );
    // The nominal train alone, its parameters known: refused at this bandwidth too, and
    // designed at 21 rad/s, which the box's light corner refuses (its sampled loop).
    let known = WRIST
        .replace(
            "J_l: { nominal: 0.02, range: [0.012, 0.035], unit",
            "J_l: { value: 0.02, unit",
        )
        .replace(
            "K_g: { nominal: 900.0, range: [700.0, 1100.0], unit",
            "K_g: { value: 900.0, unit",
        );
    assert!(refused(&known).contains("coupling 1's stiffness at 10 %"));
    design(&known.replace("bandwidth: 30", "bandwidth: 21"));
    assert!(
        refused(&WRIST.replace("bandwidth: 30", "bandwidth: 21")).contains(
            "controller.sample_time: the sampled loop is unstable at the corner J_l = 0.012"
        )
    );
}

#[test]
fn a_refusal_no_bandwidth_or_sample_time_helps_names_the_box_that_passes() {
    // The shaft's stiffness over two decades: the sampled loop is unstable at the soft, light
    // corner at every bandwidth and every shorter sample time tried, and the hint names the
    // box, narrowed about nominal, over which it passes; that box designs. Over four decades
    // no narrowing tried passes, and the hint stays general.
    let e = refused(&bldc_axis("[5.0, 500.0]", "[5.0e-3, 1.2e-2]"));
    let hint = "narrow the parameter ranges: at 25 % of their width about nominal (J_l in \
                [7.2500e-3, 9.0000e-3], k_s in [4.6250e1, 1.7000e2]) it passes";
    assert!(
        e.contains("controller.sample_time") && e.contains(hint),
        "{e}"
    );
    design(&bldc_axis("[46.25, 170.0]", "[7.25e-3, 9.0e-3]"));
    // Over four decades a tenth of the box still fails, but the nominal train alone passes:
    // the hint says to narrow further; at a sample time the nominal train itself fails at,
    // it lists what was tried instead.
    let e = refused(&bldc_axis("[1.0, 2000.0]", "[5.0e-3, 1.2e-2]"));
    assert!(
        e.contains(
            "narrow the parameter ranges below 10 % of their width about nominal (the nominal \
             train alone passes)"
        ),
        "{e}"
    );
}

/// A ball-screw stage read by a 1 um linear scale on its table.
const BALL_SCREW: &str = include_str!("../../tests/fixtures/ball_screw.yaml");

/// The sample time a refusal's whole-design remedy names (`... at a sample time of X s`).
fn remedied_sample_time(errors: &str) -> f64 {
    let tail = errors
        .split("the design passes every check at a sample time of ")
        .nth(1)
        .unwrap_or_else(|| panic!("no remedy named:\n{errors}"));
    tail.split(' ').next().unwrap().parse().unwrap()
}

#[test]
fn a_refusal_names_the_change_with_which_the_whole_design_passes() {
    // At 8 kHz the sampled loop is unstable at the stiff, light corner and passes at T_s / 2
    // by its own hint, but the K-filters' poles must be as fast as the axial mode: there the
    // estimator refuses it. The design run again as a whole names the longest sample time of
    // T_s / 2^k and the common loop rates that passes, 5e-5 s (20 kHz), which designs; 16
    // and 12.5 kHz do not.
    let ts = 1.25e-4;
    let e = refused(BALL_SCREW);
    assert!(
        e.contains("a sample time of 6.250e-5 s passes")
            && e.contains("no estimator can be designed from `table`"),
        "{e}"
    );
    let t = remedied_sample_time(&e);
    assert_eq!(t, 5.0e-5, "{e}");
    assert!(e.contains("(20 kHz)"), "{e}");
    let at = |t: f64| BALL_SCREW.replace("sample_time: 1.25e-4", &format!("sample_time: {t:e}"));
    for slower in [ts / 2.0, 8.0e-5] {
        let e = refused(&at(slower));
        assert!(
            e.contains("no estimator can be designed from `table`"),
            "{e}"
        );
    }
    let d = design(&at(t));
    assert_eq!(d.sample_time, t);
    assert_scenario_passes(&at(t), "traverse");
}

#[test]
fn a_refusal_no_single_change_passes_says_its_hints_hold_for_their_own_check() {
    // The servo's bellows coupling elastic: its mode at 7.6e3 rad/s needs T_s below 2.7e-5 s
    // for the filters and a bandwidth of 880 rad/s or more for the sampled loop there, so no
    // single change passes the whole design, and the refusal says so.
    let elastic = BALL_SCREW
        .replace(
            "    - { name: screw, inertia: J_m, damping: b_m }\n",
            "    - { name: servo, inertia: J_v, damping: b_m }\n    - { name: screw, inertia: J_s }\n",
        )
        .replace(
            "  couplings:\n",
            "  couplings:\n    - { kind: shaft, from: servo, to: screw, stiffness: K_c }\n",
        )
        .replace(
            "parameters:\n",
            "parameters:\n  J_v: { value: 1.2e-4 }\n  J_s: { value: 6.0e-5 }\n  K_c: { value: 2.0e3 }\n",
        )
        .replace("  input: screw", "  input: servo");
    let e = refused(&elastic);
    assert!(
        e.contains("(the train's modes reach 7.6448e3 rad/s)")
            && e.contains(
                "controller: run again as a whole with a sample time down to T_s / 256 \
                 (4.883e-7 s) or a bandwidth of"
            )
            && e.contains("the design still fails a check")
            && !e.contains("the design passes every check"),
        "{e}"
    );
    for k in 1..=8 {
        let t = 1.25e-4 / f64::from(1u32 << k);
        refused(&elastic.replace("sample_time: 1.25e-4", &format!("sample_time: {t:e}")));
    }
}
