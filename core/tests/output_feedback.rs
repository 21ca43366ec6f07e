//! Output feedback: the law run from one load encoder through the K-filters (docs/method.md,
//! section 3.6), on the physical train, against the encoder's own resolution.

use gearforge_core::control::{ReferenceController, design, kfilter};
use gearforge_core::model::{EstimatorKind, load_str};
use gearforge_core::reduce::derive;
use gearforge_core::scenario::{CycleSignal, Judgement, setup};
use gearforge_core::sim::Controller;

const COUNTS: f64 = 131_072.0;

/// two_wheel.yaml with one 2^17-count encoder on the load, and `scenarios` in place of its own.
fn two_wheel_from_encoder(extra_controller: &str, scenarios: &str) -> String {
    let src = include_str!("../../models/two_wheel.yaml");
    let head = &src[..src.find("scenarios:").expect("scenarios")];
    let head = head.replace(
        "disturbance:",
        &format!("sensors:\n  - {{ body: wheel2, kind: encoder, counts_per_rev: {COUNTS} }}\n\ndisturbance:"),
    );
    let head = head.replace(
        "  actuator_limit: 5.0                       # N m, motor peak torque\n",
        &format!("  actuator_limit: 5.0\n{extra_controller}"),
    );
    format!("{head}scenarios:\n{scenarios}")
}

/// What the design says of `yaml`: its located errors, or "" when it designs.
fn design_errors(yaml: &str, file: &str) -> String {
    load_str(yaml, file)
        .and_then(|m| {
            let d = derive(&m)?;
            design(&m, &d.normal_form, None).map(|_| ())
        })
        .map_or_else(|e| e.to_string(), |()| String::new())
}

/// The design's K-filters.
fn kfilter_of(des: &gearforge_core::control::Design) -> &kfilter::KFilter {
    match &des.estimator {
        Some(gearforge_core::control::EstimatorDesign::KFilter(k)) => k,
        other => panic!("K-filters expected, not {other:?}"),
    }
}

/// The largest |v| of a column of the trace `t` from the time `settle` on.
fn late_max(t: &gearforge_core::sim::Trace, col: &[f64], settle: f64) -> f64 {
    t.t.iter()
        .zip(col)
        .filter(|(t, _)| **t >= settle)
        .map(|(_, v)| v.abs())
        .fold(0.0, f64::max)
}

#[path = "common/key_error.rs"]
mod key_error;

#[path = "common/two_wheel_box.rs"]
mod two_wheel_box;

#[test]
fn two_wheel_tracks_within_twenty_counts_from_one_load_encoder_over_the_box() {
    // A 1 rad sine on the elastic train, and a smooth 1 rad step against 5 mN m of Coulomb
    // friction on the motor, with the truth at the nominal point and at every corner; the
    // controller sees only the quantised load angle and designs at nominal.
    let scenarios = two_wheel_box::scenarios();
    let count = std::f64::consts::TAU / COUNTS;
    for (name, late, max_u, _) in two_wheel_box::runs(&two_wheel_from_encoder("", &scenarios)) {
        // Measured: sines 2.2e-5 .. 3.0e-5 rad (0.45 .. 0.62 counts), steps 1.2e-5 .. 3.5e-5.
        assert!(
            late <= 20.0 * count,
            "{name}: |e| after settling {late:e} rad = {:.1} counts",
            late / count
        );
        assert!(max_u <= 5.0);
    }
}

#[test]
fn the_estimate_converges_to_the_true_state_on_the_normal_form_plant() {
    // An ideal angle sensor on the normal-form plant at nominal: after the transient the
    // K-filter's estimate of (y, y', y'', y''') is the true state to within what the
    // first-order hold of y leaves, and the loop tracks as with the measured state.
    let scenarios = "  nominal:\n    duration: 3\n    reference: { kind: sine, amplitude: 1, frequency: 2 }\n    plant: normal_form\n";
    let src = two_wheel_from_encoder("", scenarios).replace(
        &format!("kind: encoder, counts_per_rev: {COUNTS}"),
        "kind: angle",
    );
    let m = load_str(&src, "angle.yaml").unwrap();
    let d = derive(&m).unwrap();
    let spec = design(&m, &d.normal_form, None).unwrap();
    let Some(gearforge_core::control::EstimatorDesign::KFilter(kf)) = &spec.estimator else {
        panic!("the default estimator is the K-filter");
    };
    // Every filter pole is stable and within the sample time's reach.
    for (re, im) in &kf.poles {
        assert!(*re < 0.0, "{re} {im}");
        assert!(
            re.hypot(*im) * spec.sample_time <= kfilter::MAX_FILTER_POLE_SAMPLE_PRODUCT,
            "{re} {im}"
        );
    }
    let mut s = setup(&m, &d, "nominal").unwrap();
    let t = s.run_reference(1).unwrap();
    let late = t.metrics.max_abs_e_after_settle;
    // Measured 6.7e-7 rad; the measured-state law gives 3.6e-7 on this scenario.
    assert!(late < 2e-6, "{late:e}");
    // The estimate itself, against the normal form's state, on a free trajectory.
    let mut c = ReferenceController::new(spec.clone());
    let f: Vec<f64> = d.normal_form.theta_f.iter().map(|c| c.nominal).collect();
    let g = d.normal_form.theta_g.nominal;
    let ts = spec.sample_time;
    let mut x = [0.0f64; 4];
    let mut worst = [0.0f64; 4];
    let steps = 20_000;
    for k in 0..steps {
        let tk = k as f64 * ts;
        let w = [
            (2.0 * tk).sin(),
            2.0 * (2.0 * tk).cos(),
            -4.0 * (2.0 * tk).sin(),
            -8.0 * (2.0 * tk).cos(),
            16.0 * (2.0 * tk).sin(),
        ];
        let u = c.step(&w, &x[..1]);
        if k > steps / 2 {
            let xh = c.state_estimate().unwrap();
            for i in 0..4 {
                let scale = 2f64.powi(i as i32);
                worst[i] = worst[i].max((xh[i] - x[i]).abs() / scale);
            }
        }
        // The normal form over the sample, u held (RK4, 20 substeps).
        let rhs = |x: [f64; 4]| {
            let top: f64 = f.iter().zip(&x).map(|(a, b)| a * b).sum::<f64>() + g * u;
            [x[1], x[2], x[3], top]
        };
        let h = ts / 20.0;
        for _ in 0..20 {
            let k1 = rhs(x);
            let k2 = rhs(std::array::from_fn(|i| x[i] + h / 2.0 * k1[i]));
            let k3 = rhs(std::array::from_fn(|i| x[i] + h / 2.0 * k2[i]));
            let k4 = rhs(std::array::from_fn(|i| x[i] + h * k3[i]));
            for i in 0..4 {
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
    }
    // Relative to the motion's own scale 2^i (a 1 rad sine at 2 rad/s). Measured 3.0e-9,
    // 1.3e-8, 1.0e-5, 4.2e-3: the first-order hold of y between samples, amplified by the
    // filter's poles for each derivative.
    let bounds = [2e-8, 1e-7, 5e-5, 2e-2];
    assert!(worst.iter().zip(bounds).all(|(e, b)| *e < b), "{worst:?}");
}

#[test]
fn the_observer_option_is_designed_and_compared() {
    // The nominal observer at 3 x the bandwidth tracks the elastic sine from the same encoder,
    // but its error equation holds only at nominal: the K-filter is the default.
    let scenarios = "  sine:\n    duration: 5\n    reference: { kind: sine, amplitude: 1, frequency: 2 }\n    plant: physical\n";
    let run = |extra: &str| {
        let m = load_str(&two_wheel_from_encoder(extra, scenarios), "enc.yaml").unwrap();
        let d = derive(&m).unwrap();
        let mut s = setup(&m, &d, "sine").unwrap();
        let kind = s.design.estimator.as_ref().map(|e| e.kind());
        let t = s.run_reference(1).unwrap();
        (kind, t.metrics.max_abs_e_after_settle)
    };
    let (k, kfilter_err) = run("");
    assert_eq!(k, Some(EstimatorKind::KFilter));
    let (o, observer_err) = run("  estimator: { kind: observer }\n");
    assert_eq!(o, Some(EstimatorKind::Observer));
    assert!(kfilter_err.is_finite() && observer_err.is_finite());
    // Measured: K-filter 2.2e-5 rad; the observer at its default 120 rad/s, far below the
    // elastic mode (433 .. 686 rad/s), loses the loop (5.2 rad).
    assert!(
        kfilter_err < observer_err / 10.0,
        "{kfilter_err:e} vs {observer_err:e}"
    );
}

#[test]
fn sensor_keys_are_checked_with_locations() {
    let table = [
        (
            "sensors:\n  - { body: wheel1, kind: encoder, counts_per_rev: 131072 }\n",
            "sensors[0].body",
            "must measure the output `wheel2`",
        ),
        (
            "sensors:\n  - { body: wheel2, kind: encoder }\n",
            "sensors[0].counts_per_rev",
            "needs `counts_per_rev`",
        ),
        (
            "sensors:\n  - { body: wheel2, kind: encoder, counts_per_rev: 1000.5 }\n",
            "sensors[0].counts_per_rev",
            "whole number",
        ),
        (
            "sensors:\n  - { body: wheel2, kind: angle, counts_per_rev: 1000 }\n",
            "sensors[0].counts_per_rev",
            "no counts",
        ),
        (
            "sensors:\n  - { body: wheel2, kind: tachometer }\n",
            "sensors[0].kind",
            "encoder",
        ),
        (
            "sensors:\n  - { body: wheel2, kind: encoder, counts_per_rev: 1000, travel: 0 }\n",
            "sensors[0].travel",
            "must be > 0",
        ),
        (
            "sensors:\n  - { body: wheel2, kind: encoder, counts_per_rev: 1000, resolution: 1.0e-3 }\n",
            "sensors[0].resolution",
            "not both",
        ),
        (
            "sensors:\n  - { body: wheel2, kind: encoder, resolution: 0 }\n",
            "sensors[0].resolution",
            "must be > 0",
        ),
        (
            "sensors:\n  - { body: wheel2, kind: angle, resolution: 1.0e-3 }\n",
            "sensors[0].resolution",
            "no counts",
        ),
        (
            "sensors:\n  - { body: wheel2, kind: angle, travel: 1 }\n",
            "sensors[0].travel",
            "`travel` is an encoder's",
        ),
    ];
    let src = include_str!("../../models/two_wheel.yaml");
    for (sensors, key, needle) in table {
        let text = src.replace("disturbance:", &format!("{sensors}\ndisturbance:"));
        let hit = key_error::refused_at(&text, key, needle);
        assert!(hit.to_string().starts_with("s.yaml:3"), "{hit}");
    }
}

#[test]
fn the_trace_records_the_estimators_error_against_the_true_state() {
    let src = include_str!("../../models/two_wheel_encoder.yaml");
    let m = load_str(src, "two_wheel_encoder.yaml").unwrap();
    let d = derive(&m).unwrap();
    let mut s = setup(&m, &d, "sine").unwrap();
    let t = s.run_reference(1).unwrap();
    assert_eq!(t.state_error.len(), 4);
    let late = |col: &[f64]| late_max(&t, col, s.cfg.settle_time);
    // The angle's estimate stays within one encoder count of the true angle (measured 2.4e-5
    // rad, half a count); the derivatives' errors grow with the filter's poles.
    let count = std::f64::consts::TAU / COUNTS;
    assert!(
        late(&t.state_error[0]) < count,
        "{}",
        late(&t.state_error[0])
    );
    for col in &t.state_error {
        assert!(col.iter().all(|v| v.is_finite()));
    }
    let mut csv = Vec::new();
    t.write_csv(&mut csv).unwrap();
    let header = String::from_utf8(csv).unwrap();
    assert!(
        header.starts_with("t,w,y,e,s,u,hat_kappa,xerr_0,xerr_1,xerr_2,xerr_3\n"),
        "{}",
        &header[..80]
    );
    // Without sensors there is no estimator error to record.
    let full = load_str(include_str!("../../models/two_wheel.yaml"), "tw.yaml").unwrap();
    let fd = derive(&full).unwrap();
    let t = setup(&full, &fd, "sine").unwrap().run_reference(1).unwrap();
    assert!(t.state_error.is_empty());
}

/// A telescope mount on an elastic shaft, read by a 20-bit encoder (a train written for these
/// tests, not shipped).
const MOUNT: &str = r#"
name: azimuth
description: "servo motor, elastic shaft, telescope mount; 20-bit encoder on the mount"
parameters:
  Jm: { value: 3.0e-4 }
  Jl: { value: 5.0e-2 }
  bm: { value: 1.0e-4 }
  bl: { value: 1.0e-2 }
  k:  { nominal: 1000, range: [800, 1500] }
train:
  bodies:
    - { name: motor, inertia: Jm, damping: bm }
    - { name: mount, inertia: Jl, damping: bl }
  couplings:
    - { kind: shaft, from: motor, to: mount, stiffness: k }
  input: motor
  output: mount
sensors:
  - { body: mount, kind: encoder, counts_per_rev: 1048576 }
disturbance: { torque: 2.0e-3, at: motor }
controller:
  bandwidth: 30
  sample_time: 1.0e-4
  actuator_limit: 1.5
scenarios:
  slew:
    duration: 4
    reference: { kind: move, distance: 0.5, max_velocity: 1.0, max_acceleration: 4 }
    plant: physical
  track:
    duration: 6
    reference: { kind: sine, amplitude: 0.2, frequency: 1.5 }
    plant: physical
    coulomb: [{ body: motor, torque: 0.002 }]
"#;

#[test]
fn a_shaft_coupled_mount_tracks_from_a_twenty_bit_encoder() {
    let m = load_str(MOUNT, "mount.yaml").unwrap();
    let d = derive(&m).unwrap();
    let count = std::f64::consts::TAU / 1_048_576.0;
    for (name, counts) in [("slew", 3.0), ("track", 100.0)] {
        let mut s = setup(&m, &d, name).unwrap();
        let t = s.run_reference(1).unwrap();
        let late = t.metrics.max_abs_e_after_settle;
        // Measured: slew 5.8e-6 rad (1.0 count); the sine against Coulomb friction 2.4e-4
        // (the full-state law: 8.7e-4). At the full-state convergence time (20 / bandwidth)
        // the adaptation drove the estimate to its box and the loop was lost (0.38 rad).
        assert!(
            late <= counts * count,
            "{name}: {late:e} rad = {:.1} counts",
            late / count
        );
    }
    // At twice the sample time the filter cannot be slower than the shaft's mode (1831
    // rad/s): refused, with the sample time that works.
    let slow = MOUNT.replace("sample_time: 1.0e-4", "sample_time: 2.0e-4");
    let m = load_str(&slow, "mount.yaml").unwrap();
    let d = derive(&m).unwrap();
    let e = design(&m, &d.normal_form, None).unwrap_err().to_string();
    assert!(
        e.contains("mount.yaml:19:") && e.contains("sample at 1.09e-4 s or faster"),
        "{e}"
    );
}

#[test]
fn a_sensor_read_one_sample_late_costs_one_sample_of_lag() {
    // The sine's error with a one-sample-late reading is the reference's motion over one
    // sample: max |w'| Ts = 2 rad/s x 1e-4 s = 2e-4 rad (measured 2.1e-4, 4.4 counts; on time
    // 2.2e-5). The Coulomb step, at rest after the move, does not see it (measured 2.9e-5).
    let src = include_str!("../../models/two_wheel_encoder.yaml").replace(
        "    plant: physical\n",
        "    plant: physical\n    sensor_delay: 1\n",
    );
    let m = load_str(&src, "late.yaml").unwrap();
    let d = derive(&m).unwrap();
    let count = std::f64::consts::TAU / COUNTS;
    for (name, lo, hi) in [("sine", 1.5e-4, 3e-4), ("coulomb_step", 0.0, 2.0 * count)] {
        let mut s = setup(&m, &d, name).unwrap();
        assert_eq!(s.sensor_delay, 1);
        let late = s.run_reference(1).unwrap().metrics.max_abs_e_after_settle;
        assert!((lo..=hi).contains(&late), "{name}: {late:e}");
    }
    // A delay is a whole number of samples, and only for a model with sensors.
    let bad = src.replacen("sensor_delay: 1", "sensor_delay: 1.5", 1);
    let e = load_str(&bad, "late.yaml").unwrap_err().to_string();
    assert!(
        e.contains("sensor_delay") && e.contains("whole number"),
        "{e}"
    );
    let plain = include_str!("../../models/two_wheel.yaml").replacen(
        "    plant: physical\n",
        "    plant: physical\n    sensor_delay: 1\n",
        1,
    );
    let e = load_str(&plain, "plain.yaml").unwrap_err().to_string();
    assert!(e.contains("needs `sensors:`"), "{e}");
}

#[test]
fn three_body_tracks_within_twenty_counts_from_one_load_encoder_with_backlash_over_the_box() {
    // models/three_body_encoder.yaml: the order-6 train read by one 2^17-count load encoder,
    // with the mesh's backlash and Coulomb friction, the shaft stiffness at nominal and at
    // both ends of its range; the design is at nominal. The full-state law of three_body.yaml
    // (20 rad/s) leaves about 0.1 rad on these scenarios.
    let count = std::f64::consts::TAU / COUNTS;
    let runs = three_body_box::runs(include_str!("../../models/three_body_encoder.yaml"));
    for (name, k_s, late, max_u, _) in runs {
        // Measured: rough_sine 3.1e-4 .. 6.7e-4 rad (6.6 .. 14 counts), rough_step
        // 6.1e-5 .. 1.9e-4, coulomb_step 6.6e-5 .. 7.5e-5, sine 2.6e-5 .. 2.9e-5.
        assert!(
            late <= 20.0 * count,
            "{name}, k_s {k_s}: |e| after settling {late:e} rad = {:.1} counts",
            late / count
        );
        assert!(max_u <= 0.5, "{name}: {max_u}");
    }
}

#[path = "common/three_body_box.rs"]
mod three_body_box;

#[test]
fn the_conveyor_tracks_within_a_count_from_its_tail_encoder_over_the_box() {
    // models/conveyor4_encoder.yaml: the four-body conveyor read by one 2^16-count encoder on
    // its tail drum (1 count = 9.6e-5 rad) over conveyor4's whole box, the estimates held, the
    // design at nominal; its start at the nominal point and at every corner. Measured 1.2e-5
    // rad at nominal, 1.8e-5 .. 5.2e-5 at the corners (the exact-state law of conveyor4.yaml:
    // 4.8e-8 at nominal).
    let src = include_str!("../../models/conveyor4_encoder.yaml");
    let m = load_str(src, "conveyor4_encoder.yaml").unwrap();
    let d = derive(&m).unwrap();
    let count = std::f64::consts::TAU / 65_536.0;
    let base = setup(&m, &d, "start").unwrap();
    assert!(
        kfilter_of(&base.design).held.is_some() && base.design.held_filter().is_some(),
        "the design holds the estimates"
    );
    for (j_t, k_b) in [
        (1.5, 2.0e5),
        (1.0, 1.4e5),
        (2.5, 1.4e5),
        (1.0, 2.6e5),
        (2.5, 2.6e5),
    ] {
        let truth =
            std::collections::BTreeMap::from([("J_t".to_owned(), j_t), ("k_b".to_owned(), k_b)]);
        let mut s = base.with_truth(&truth).unwrap();
        let t = s.run_reference(1).unwrap();
        let late = t.metrics.max_abs_e_after_settle;
        assert!(
            t.diverged_at.is_none() && late <= count,
            "J_t {j_t}, k_b {k_b}: |e| after settling {late:e} rad = {:.2} counts",
            late / count
        );
    }
}

#[test]
fn a_motor_encoder_tracks_the_motor_through_a_damped_inverse_of_the_anti_resonance() {
    // models/two_wheel_motor_encoder.yaml: the motor angle tracked from the motor's own
    // 2^17-count encoder (collocated: two zeros, the load's anti-resonance near 430 rad/s,
    // damped to 5e-4). The filters are fed the reading through the nominal 1 / q(s), its pair
    // damped to PAIR_DAMPING; the truth at the nominal point and at every corner of the box
    // (the design at nominal). Measured: sine 1.6e-5 .. 1.8e-5 rad (0.4 counts), Coulomb step
    // 6.2e-5 .. 9.0e-5 (1.3 .. 1.9 counts); the full-state law of two_wheel_motor.yaml leaves
    // 3.2e-4 on that step.
    use gearforge_core::control::zero_filter::{PAIR_DAMPING, ReadingStage};
    let src = include_str!("../../models/two_wheel_motor_encoder.yaml");
    let m = load_str(src, "two_wheel_motor_encoder.yaml").unwrap();
    let d = derive(&m).unwrap();
    let count = std::f64::consts::TAU / COUNTS;
    for (name, bound) in [("sine", 1.0), ("coulomb_step", 4.0)] {
        let base = setup(&m, &d, name).unwrap();
        let stages = &base.design.zero_filter.as_ref().unwrap().reading;
        // One stage for the pair, its poles damped and its rate weighed: c1 = 2 (zeta_f -
        // zeta) with zeta = b2 / (2 J2 wn) = 4.9e-4.
        match stages[..] {
            [ReadingStage::Pair { c1, .. }] => {
                assert!((c1 - 2.0 * (PAIR_DAMPING - 4.9e-4)).abs() < 2e-5, "{c1}");
            }
            _ => panic!("one pair stage expected, not {stages:?}"),
        }
        for (c, delta) in [
            (1.0e6, 0.35),
            (8.0e5, 0.3),
            (8.0e5, 0.4),
            (1.2e6, 0.3),
            (1.2e6, 0.4),
        ] {
            let truth = std::collections::BTreeMap::from([
                ("c".to_owned(), c),
                ("delta".to_owned(), delta),
            ]);
            let mut s = base.with_truth(&truth).unwrap();
            let t = s.run_reference(1).unwrap();
            assert!(t.diverged_at.is_none(), "{name} c {c} delta {delta}");
            let late = t.metrics.max_abs_e_after_settle;
            assert!(
                late <= bound * count,
                "{name}, c {c}, delta {delta}: |e| after settling {late:e} rad = {:.2} counts",
                late / count
            );
            // The estimate of the reduced output within a few counts after settling.
            let xerr = late_max(&t, &t.state_error[0], s.cfg.settle_time);
            assert!(xerr <= 3.0 * count, "{name}, c {c}: {xerr:e}");
        }
    }
}

#[test]
fn the_exact_inverse_of_the_anti_resonance_loses_the_loop_off_nominal_and_the_damped_one_holds() {
    // The same design with its reading's pair replaced by the exact inverse of the nominal
    // anti-resonance, 1 / (1 + 2 zeta s / wn + s^2 / wn^2) (wn^2 = c cos^2(delta) r2^2 / J2,
    // zeta = b2 / (2 J2 wn)): at nominal it tracks the sine as well (but hums at wn, a limit
    // cycle of the verdict: the cancelled pair is left undamped), at the soft corner of the
    // box (c 20 % low, delta 0.4: the anti-resonance 12 % below the filter's) the loop grows
    // until it is lost, where the shipped stage tracks to 0.4 counts. Measured: exact 1.7e-5
    // rad at nominal and 6.9 rad at the corner, shipped 1.8e-5 and 1.6e-5.
    use gearforge_core::control::zero_filter::ReadingStage;
    let src = include_str!("../../models/two_wheel_motor_encoder.yaml");
    let m = load_str(src, "two_wheel_motor_encoder.yaml").unwrap();
    let d = derive(&m).unwrap();
    let base = setup(&m, &d, "sine").unwrap();
    let (j2, r2, b2) = (1.2e-2f64, 0.05f64, 5.0e-3f64);
    let wn = (1.0e6 * 0.35f64.cos().powi(2) * r2 * r2 / j2).sqrt();
    let zeta = b2 / (2.0 * j2 * wn);
    let mut exact = base.design.clone();
    exact.zero_filter.as_mut().unwrap().reading = vec![ReadingStage::pair_damped(
        wn,
        zeta,
        zeta,
        base.design.sample_time,
    )];
    let count = std::f64::consts::TAU / COUNTS;
    for (c, delta, exact_holds) in [(1.0e6, 0.35, true), (8.0e5, 0.4, false)] {
        let truth =
            std::collections::BTreeMap::from([("c".to_owned(), c), ("delta".to_owned(), delta)]);
        let mut s = base.with_truth(&truth).unwrap();
        let shipped = s.run_reference(1).unwrap();
        assert!(shipped.metrics.max_abs_e_after_settle <= count, "c {c}");
        let mut ctrl = ReferenceController::new(exact.clone());
        let t = s.run(&mut ctrl, 1).unwrap();
        let verdict = s.judge(&t);
        if exact_holds {
            // It tracks, but the cancelled anti-resonance is left undamped in the loop: the
            // encoder's counts ring it, and u hums at wn.
            assert!(
                t.metrics.max_abs_e_after_settle <= count,
                "c {c}: {verdict}"
            );
            let Judgement::Cycles { cycle, .. } = &verdict else {
                panic!("c {c}: {verdict}")
            };
            let f = wn / std::f64::consts::TAU;
            assert!(
                (cycle.frequency / f - 1.0).abs() < 0.02,
                "{cycle:?}, wn {f} Hz"
            );
        } else {
            assert!(!verdict.passed(), "c {c}: {verdict}");
        }
    }
}

#[test]
fn the_papers_example_converges_from_a_quantised_y_alone() {
    // models/vcm2012_output.yaml: the open-loop unstable normal form of the paper, the
    // estimates starting at 0 (theta_g at 1), the plant disturbed by the paper's uniform noise
    // of bound 0.1, the controller given y quantised to 2^24 counts and never x2 .. x4. With
    // the state given the same scenarios settle to 1.5e-6.
    let src = include_str!("../../models/vcm2012_output.yaml");
    let m = load_str(src, "vcm2012_output.yaml").unwrap();
    let d = derive(&m).unwrap();
    for name in ["paper", "paper_time_varying", "zero_start"] {
        let mut s = setup(&m, &d, name).unwrap();
        assert!(s.design.estimator.is_some());
        let t = s.run_reference(10).unwrap();
        assert!(t.diverged_at.is_none(), "{name}");
        let late = t.metrics.max_abs_e_after_settle;
        // Measured 2.4e-6, 1.6e-6, 1.6e-6 after 35 s (50 s).
        assert!(late < 1e-5, "{name}: {late:e}");
    }
    // A 2^17-count sensor is too coarse for this plant: the loop is lost (measured: every
    // scenario diverges), and the verdict says so rather than "ok".
    let coarse = src.replace("counts_per_rev: 16777216", "counts_per_rev: 131072");
    let m = load_str(&coarse, "coarse.yaml").unwrap();
    let d = derive(&m).unwrap();
    let mut s = setup(&m, &d, "paper").unwrap();
    let t = s.run_reference(10).unwrap();
    assert!(t.diverged_at.is_some());
}

/// A tool-changer carousel: a light servo with Coulomb friction behind a torsionally soft
/// elastomer coupling, the carousel's inertia and the coupling's stiffness unknown, and a
/// 20-bit encoder on the carousel. `ESTIMATOR` is replaced by the estimator line under test.
const CAROUSEL: &str = r#"
name: carousel
description: "servo, elastomer coupling, carousel"
parameters:
  J_m: { value: 2.0e-4, unit: "kg m^2" }
  J_c: { nominal: 0.02, range: [0.015, 0.03], unit: "kg m^2" }
  b_m: { value: 2.0e-4, unit: "N m s/rad" }
  b_c: { value: 5.0e-3, unit: "N m s/rad" }
  k_c: { nominal: 900.0, range: [600.0, 1200.0], unit: "N m/rad" }
train:
  bodies:
    - { name: servo, inertia: J_m, damping: b_m }
    - { name: carousel, inertia: J_c, damping: b_c }
  couplings:
    - { kind: shaft, from: servo, to: carousel, stiffness: k_c }
  input: servo
  output: carousel
sensors:
  - { body: carousel, kind: encoder, counts_per_rev: 1048576 }
disturbance: { torque: 0.01, at: servo }
controller:
  bandwidth: 30
  sample_time: 2.5e-5
  actuator_limit: 3.0
ESTIMATOR
"#;

/// `model` with its `ESTIMATOR` line replaced by `estimator`, and each scenario of `scenarios`
/// (its name and its body's lines) at the nominal point (name suffix 0) and at each corner of
/// the box of the two unknowns `names` (suffixes 1 .., their truth given).
fn at_corners(
    model: &str,
    estimator: &str,
    names: [&str; 2],
    corners: [(f64, f64); 4],
    scenarios: &[(&str, &str)],
) -> String {
    let mut out = String::from("scenarios:\n");
    let points = std::iter::once(None).chain(corners.map(Some));
    for (i, c) in points.enumerate() {
        let truth = c.map_or(String::new(), |(a, b)| {
            format!("    truth: {{ {}: {a}, {}: {b} }}\n", names[0], names[1])
        });
        for (name, body) in scenarios {
            out.push_str(&format!("  {name}{i}:\n{body}{truth}"));
        }
    }
    format!("{}{out}", model.replace("ESTIMATOR", estimator))
}

/// The carousel's scenarios: a 45-degree index against 10 mN m of Coulomb friction on the
/// servo, then standstill (`index<i>`), and a 0.3 rad sine (`sine<i>`), at the nominal point
/// (i = 0) and at the four corners of the box.
fn carousel(estimator: &str) -> String {
    at_corners(
        CAROUSEL,
        estimator,
        ["J_c", "k_c"],
        [
            (0.015, 600.0),
            (0.03, 600.0),
            (0.015, 1200.0),
            (0.03, 1200.0),
        ],
        &[
            (
                "index",
                "    duration: 3\n    step: 5.0e-6\n    reference: { kind: move, distance: 0.7854, max_velocity: 3.0, max_acceleration: 30.0, start: 0.1 }\n    plant: physical\n    coulomb: [{ body: servo, torque: 0.01 }]\n    expect: { max_error: 1.0e-4, after: 1.5 }\n",
            ),
            (
                "sine",
                "    duration: 4\n    reference: { kind: sine, amplitude: 0.3, frequency: 3 }\n    plant: physical\n    expect: { max_error: 2.0e-4 }\n",
            ),
        ],
    )
}

#[test]
fn a_faster_disturbance_pole_stops_friction_hunting_at_standstill() {
    // At 5 bandwidths (150 rad/s, slower than every Kalman pole) the index hunted at
    // standstill: measured 2e-3 rad as written, and lost at the heavy corners (0.47 rad; the
    // sine 3.2 rad), where the loop with the filters is unstable. The design sees it and takes
    // 20 bandwidths (600 rad/s): measured 5.0e-5 .. 8.7e-5 on the index, 4.6e-6 .. 1.5e-4 on
    // the sine.
    let m = load_str(&carousel(""), "carousel.yaml").unwrap();
    let d = derive(&m).unwrap();
    let des = design(&m, &d.normal_form, None).unwrap();
    let kf = kfilter_of(&des);
    assert!(kf.poles.contains(&(-600.0, 0.0)), "{:?}", kf.poles);
    assert!(
        des.explain()
            .contains("unstable at the corner J_c = 0.03, k_c = 600"),
        "{}",
        des.explain()
    );
    for name in m.scenarios.keys() {
        let mut s = setup(&m, &d, name).unwrap();
        let t = s.run_reference(100).unwrap();
        let verdict = s.judge(&t);
        assert!(verdict.passed(), "{name}: {verdict}");
    }
    // Given, the old default is refused; 700 rad/s, about the slowest Kalman pole (707), is
    // taken as given and tracks at the heaviest corner (measured 5.6e-5 and 8.8e-5).
    let e = design_errors(
        &carousel("  estimator: { disturbance_bandwidth: 150 }"),
        "carousel.yaml",
    );
    assert!(
        e.contains("unstable at the corner J_c = 0.03, k_c = 600")
            && e.contains("disturbance poles that pass: 600"),
        "{e}"
    );
    let m = load_str(
        &carousel("  estimator: { disturbance_bandwidth: 700 }"),
        "carousel.yaml",
    )
    .unwrap();
    let d = derive(&m).unwrap();
    let des = design(&m, &d.normal_form, None).unwrap();
    let kf = kfilter_of(&des);
    assert!(kf.poles.contains(&(-700.0, 0.0)), "{:?}", kf.poles);
    for name in ["index4", "sine4"] {
        let mut s = setup(&m, &d, name).unwrap();
        let t = s.run_reference(100).unwrap();
        let verdict = s.judge(&t);
        assert!(verdict.passed(), "{name}: {verdict}");
    }
}

#[test]
fn each_estimator_key_is_refused_where_the_method_has_no_use_for_it() {
    let errors = |estimator: &str| design_errors(&carousel(estimator), "carousel.yaml");
    let e = errors("  estimator: { bandwidth: 700 }");
    assert!(
        e.contains("carousel.yaml:25:27:") && e.contains("`bandwidth` is the observer's"),
        "{e}"
    );
    let e = errors("  estimator: { kind: observer, disturbance_bandwidth: 700 }");
    assert!(
        e.contains("controller.estimator.disturbance_bandwidth")
            && e.contains("the observer has no disturbance state"),
        "{e}"
    );
    let e = errors("  estimator: { disturbance_bandwidth: 0 }");
    assert!(e.contains("must be > 0"), "{e}");
    // Too fast for the sample time: the key and the largest value that fits are named.
    let e = errors("  estimator: { disturbance_bandwidth: 1.0e5 }");
    assert!(
        e.contains("give `controller.estimator.disturbance_bandwidth` below 1.2000e4 rad/s"),
        "{e}"
    );
    assert!(errors("").is_empty());
    assert!(errors("  estimator: { kind: observer, bandwidth: 90 }").is_empty());
}

/// A new user's rotary stage: a 6e-4 kg m^2 servo, a bellows coupling of 2000 .. 3000 N m/rad
/// and a 0.04 .. 0.07 kg m^2 stage on an 18-bit encoder, 49 rad/s at 50 us. At the default
/// disturbance pole (5 bandwidths, 245 rad/s) the heavy corners lost the loop in simulation
/// (a limit cycle of 6e-3 rad at the actuator limit; without the limit it diverged).
const STAGE: &str = r#"
name: rotary_stage
description: "servo, bellows coupling, rotary stage"
parameters:
  J_m: { value: 6.0e-4, unit: "kg m^2" }
  J_s: { nominal: 0.055, range: [0.04, 0.07], unit: "kg m^2" }
  b_m: { value: 5.0e-4, unit: "N m s/rad" }
  b_s: { value: 2.0e-2, unit: "N m s/rad" }
  k_b: { nominal: 2500.0, range: [2000.0, 3000.0], unit: "N m/rad" }
train:
  bodies:
    - { name: servo, inertia: J_m, damping: b_m }
    - { name: stage, inertia: J_s, damping: b_s }
  couplings:
    - { kind: shaft, from: servo, to: stage, stiffness: k_b }
  input: servo
  output: stage
sensors:
  - { body: stage, kind: encoder, counts_per_rev: 262144 }
disturbance: { torque: 0.02, at: servo }
controller:
  bandwidth: 49
  sample_time: 5.0e-5
  actuator_limit: 4.0
ESTIMATOR
"#;

/// The stage's scenarios: a 1 rad move against 20 mN m of Coulomb friction on the servo
/// (`move<i>`) and a 0.5 rad sine (`sine<i>`), at the nominal point (i = 0) and the corners.
fn stage(estimator: &str) -> String {
    at_corners(
        STAGE,
        estimator,
        ["J_s", "k_b"],
        [
            (0.04, 2000.0),
            (0.07, 2000.0),
            (0.04, 3000.0),
            (0.07, 3000.0),
        ],
        &[
            (
                "move",
                "    duration: 3\n    step: 1.0e-5\n    reference: { kind: move, distance: 1.0, max_velocity: 2.0, max_acceleration: 20.0, start: 0.1 }\n    plant: physical\n    coulomb: [{ body: servo, torque: 0.02 }]\n    expect: { max_error: 2.0e-4, after: 1.5 }\n",
            ),
            (
                "sine",
                "    duration: 4\n    reference: { kind: sine, amplitude: 0.5, frequency: 1 }\n    plant: physical\n    expect: { max_error: 2.0e-4 }\n",
            ),
        ],
    )
}

#[test]
fn the_disturbance_pole_moves_where_the_default_leaves_the_loop_unstable_in_the_box() {
    let m = load_str(&stage(""), "stage.yaml").unwrap();
    let d = derive(&m).unwrap();
    let des = design(&m, &d.normal_form, None).unwrap();
    let kf = kfilter_of(&des);
    // 7 x 49 rad/s, the first candidate after the default that is stable everywhere.
    assert!(kf.poles.contains(&(-343.0, 0.0)), "{:?}", kf.poles);
    let why = des.explain();
    assert!(
        why.contains("at the default 5 x the sampled loop with the filters is unstable at the corner J_s = 0.07, k_b = 3000"),
        "{why}"
    );
    // With it, every corner meets its bound (measured 1.0e-4 .. 1.6e-4 rad on the move after
    // 1.5 s, 1.8e-5 .. 3.9e-5 on the sine). At the light, stiff corner (J_s = 0.04, k_b = 3000,
    // `move3`) the servo hunts in its Coulomb friction at rest: e swings +-7e-5 rad at 7 Hz
    // while u's own sinusoid explains little of it, a limit cycle the verdict finds in e.
    for name in m.scenarios.keys() {
        let mut s = setup(&m, &d, name).unwrap();
        let t = s.run_reference(100).unwrap();
        let verdict = s.judge(&t);
        if name == "move3" {
            let Judgement::Cycles { cycle, error, .. } = &verdict else {
                panic!("{name}: {verdict}")
            };
            assert!(*error <= 2.0e-4, "{name}: {verdict}");
            assert_eq!(cycle.seen_in, CycleSignal::Error, "{name}: {verdict}");
            assert!((5.0..10.0).contains(&cycle.frequency), "{name}: {verdict}");
        } else {
            assert!(verdict.passed(), "{name}: {verdict}");
        }
    }
    // The default pole, given, is refused at its key, with the poles that pass.
    let e = design_errors(
        &stage("  estimator: { disturbance_bandwidth: 245 }"),
        "stage.yaml",
    );
    assert!(
        e.contains("stage.yaml:25:39: controller.estimator.disturbance_bandwidth")
            && e.contains("unstable at the corner J_s = 0.07, k_b = 3000")
            && e.contains("disturbance poles that pass: 343, 490"),
        "{e}"
    );
}

/// The growth rate (1/s) of the loop of the reference controller (adaptation off, no actuator
/// limit, inside the layer) on the normal form at `point`, fed exact readings (the exact state
/// without an estimator), started from
/// y' = `start`: from the envelope of y over [t1, t1 + t1 / 10] and [2 t1, 2.1 t1].
fn linear_loop_rate(
    nf: &gearforge_core::reduce::NormalForm,
    des: &gearforge_core::control::Design,
    point: &std::collections::BTreeMap<String, f64>,
    (start, t1): (f64, f64),
) -> f64 {
    use nalgebra::DMatrix;
    let (f, g) = gearforge_core::control::coefficients_at(nf, point).expect("coefficients");
    let n = f.len();
    let ts = des.sample_time;
    let mut c = DMatrix::<f64>::zeros(n + 1, n + 1);
    for k in 0..n - 1 {
        c[(k, k + 1)] = 1.0;
    }
    for (k, fk) in f.iter().enumerate() {
        c[(n - 1, k)] = *fk;
    }
    c[(n - 1, n)] = g;
    let e = (c * ts).exp();
    let mut d = des.clone();
    d.gain = vec![vec![0.0; d.gain.len()]; d.gain.len()];
    d.actuator_limit = None;
    let mut ctrl = ReferenceController::new(d);
    let w = vec![0.0; n + 1];
    let mut x = vec![0.0; n];
    x[1] = start;
    let steps = |t: f64| (t / ts).round() as usize;
    let (mut a1, mut a2) = (0.0f64, 0.0f64);
    for k in 0..steps(2.1 * t1) {
        // The reading, or without an estimator the exact state.
        let u = if des.estimator.is_some() {
            ctrl.step(&w, &[x[0]])
        } else {
            ctrl.step(&w, &x)
        };
        let next: Vec<f64> = (0..n)
            .map(|i| (0..n).map(|j| e[(i, j)] * x[j]).sum::<f64>() + e[(i, n)] * u)
            .collect();
        x = next;
        let t = k as f64 * ts;
        if (t1..1.1 * t1).contains(&t) {
            a1 = a1.max(x[0].abs());
        }
        if t >= 2.0 * t1 {
            a2 = a2.max(x[0].abs());
        }
    }
    assert!(
        ctrl.surface().abs() < des.width,
        "left the layer: s = {}",
        ctrl.surface()
    );
    (a2 / a1).ln() / t1
}

#[test]
fn the_estimated_loop_radius_is_the_growth_rate_of_the_reference_controllers_loop() {
    // The design's loop matrix is formed from the filters' update; the reference controller,
    // run sample by sample on the sampled normal form, must grow or decay at ln(radius) / Ts.
    use gearforge_core::control::{coefficients_at, estimated_loop_radius, mode_frequencies};
    let m = load_str(&stage(""), "stage.yaml").unwrap();
    let d = derive(&m).unwrap();
    let nf = &d.normal_form;
    let des = design(&m, nf, None).unwrap();
    let kf = kfilter_of(&des);
    let est_f: Vec<f64> = nf.theta_f.iter().map(|c| c.nominal).collect();
    let omega = mode_frequencies(&m, nf).unwrap().1.max(49.0);
    let mut point: std::collections::BTreeMap<String, f64> = m
        .parameters
        .iter()
        .map(|(k, p)| (k.clone(), p.nominal()))
        .collect();
    let radius = |point: &std::collections::BTreeMap<String, f64>| {
        let (f, g) = coefficients_at(nf, point).unwrap();
        estimated_loop_radius(
            kf,
            &des.surface,
            des.beta / des.width,
            des.sample_time,
            &f,
            g,
            &est_f,
            nf.theta_g.nominal,
            omega,
            (&[1.0], &[]),
            None,
        )
    };
    point.insert("k_b".into(), 3000.0);
    // The heavy corner (stable with the chosen pole), and the first stage beyond the box, in
    // steps of 5e-3 kg m^2, where the loop is unstable.
    let beyond = (1..40)
        .map(|i| 0.07 + 5e-3 * f64::from(i))
        .find(|j| {
            point.insert("J_s".into(), *j);
            radius(&point) > 1.0
        })
        .expect("an unstable stage beyond the box");
    for (j_s, unstable) in [(0.07, false), (beyond, true)] {
        point.insert("J_s".into(), j_s);
        let r = radius(&point);
        assert_eq!(r > 1.0, unstable, "J_s = {j_s}: radius {r}");
        let predicted = r.ln() / des.sample_time;
        let measured = linear_loop_rate(nf, &des, &point, (1e-9, 1.0));
        assert!(
            (measured - predicted).abs() < 0.05 * predicted.abs() + 0.5,
            "J_s = {j_s}: measured {measured} 1/s, predicted {predicted} 1/s (radius {r})"
        );
    }
}

#[test]
fn estimates_started_away_from_nominal_are_checked_where_they_start() {
    // The stage's kappa1 = k_b / J_s and k_b barely adapt (gains about 2e-17): started at the
    // box's ends they stay there, and the loop with the filters evaluated there is unstable.
    // In simulation that start lost the 0.5 rad sine at the nominal train (0.43 rad) and at
    // both corners tried (0.56 and 1.3 rad); kappa2 alone at either end tracks (2e-5 rad).
    let errors = |adaptation: &str| design_errors(&stage(adaptation), "stage.yaml");
    let e = errors("  adaptation: { initial: { kappa1: 1.65, kappa2: 1.375, k_b: 1.2 } }");
    assert!(
        e.contains("with the estimates at their initial values")
            && e.contains("start them nearer their nominal values (controller.adaptation.initial)"),
        "{e}"
    );
    assert_eq!(errors("  adaptation: { initial: { kappa2: 1.375 } }"), "");
    // The reference controller started there grows where the check said: the default design
    // with its estimates moved to that start, at the worst point of the box.
    use gearforge_core::control::{coefficients_at, estimated_loop_radius, mode_frequencies};
    let m = load_str(&stage(""), "stage.yaml").unwrap();
    let d = derive(&m).unwrap();
    let nf = &d.normal_form;
    let mut des = design(&m, nf, None).unwrap();
    // (the projection box widened to take the start: the design narrows it)
    for (e, v) in des.estimates.iter_mut().zip([1.65, 1.375, 1.2]) {
        e.initial = v;
        e.lo = e.lo.min(v);
        e.hi = e.hi.max(v);
    }
    let (est_f, est_g) = des.start_coefficients();
    let kf = kfilter_of(&des);
    let omega = mode_frequencies(&m, nf).unwrap().1.max(49.0);
    let (point, r) = gearforge_core::control::parameter_points(&m)
        .into_iter()
        .map(|p| {
            let (f, g) = coefficients_at(nf, &p).expect("coefficients");
            let slope = des.beta / des.width;
            let r = estimated_loop_radius(
                kf,
                &des.surface,
                slope,
                des.sample_time,
                &f,
                g,
                &est_f,
                est_g,
                omega,
                (&[1.0], &[]),
                None,
            );
            (p, r)
        })
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap();
    assert!(r > 1.0, "{r}");
    let predicted = r.ln() / des.sample_time;
    // Fast (hundreds per second): a short run from a tiny start (measured 413.5 1/s against
    // 409.8 predicted, radius 1.0207).
    let measured = linear_loop_rate(nf, &des, &point, (1e-30, 5.0 / predicted));
    assert!(
        (measured - predicted).abs() < 0.05 * predicted.abs() + 0.5,
        "measured {measured} 1/s, predicted {predicted} 1/s (radius {r} at {point:?})"
    );
}

#[test]
fn the_state_loop_is_checked_at_the_estimates_it_starts_from_too() {
    // The stage on the exact state (no sensors), its estimates started at the low ends of
    // their boxes: the in-layer loop is unstable at the light, soft corner there (it is stable
    // from nominal), and the reference controller started there grows at the predicted rate
    // (measured 5.74 1/s against 5.76, radius 1.000288).
    use gearforge_core::control::{coefficients_at, mode_frequencies, sampled_loop_radius};
    let state_only = |adaptation: &str| {
        let model = STAGE.replace(
            "sensors:\n  - { body: stage, kind: encoder, counts_per_rev: 262144 }\n",
            "",
        );
        let sine = "    duration: 1\n    reference: { kind: sine, amplitude: 0.5, frequency: 1 }\n";
        at_corners(
            &model,
            adaptation,
            ["J_s", "k_b"],
            [(0.04, 2000.0); 4],
            &[("sine", sine)],
        )
    };
    let start = [0.6286, 0.7858, 0.8];
    let e = design_errors(
        &state_only("  adaptation: { initial: { kappa1: 0.6286, kappa2: 0.7858, k_b: 0.8 } }"),
        "stage.yaml",
    );
    assert!(
        e.contains("the sampled loop is unstable at the corner J_s = 0.04, k_b = 2000")
            && e.contains("with the estimates at their initial values"),
        "{e}"
    );
    let m = load_str(&state_only(""), "stage.yaml").unwrap();
    let d = derive(&m).unwrap();
    let nf = &d.normal_form;
    let mut des = design(&m, nf, None).unwrap();
    assert!(des.estimator.is_none());
    for (e, v) in des.estimates.iter_mut().zip(start) {
        e.initial = v;
    }
    let (est_f, est_g) = des.start_coefficients();
    let mut point: std::collections::BTreeMap<String, f64> = m
        .parameters
        .iter()
        .map(|(k, p)| (k.clone(), p.nominal()))
        .collect();
    point.insert("J_s".into(), 0.04);
    point.insert("k_b".into(), 2000.0);
    let (f, g) = coefficients_at(nf, &point).expect("coefficients");
    let omega = mode_frequencies(&m, nf).unwrap().1.max(49.0);
    let slope = des.beta / des.width;
    let r = sampled_loop_radius(
        &des.surface,
        slope,
        des.sample_time,
        &f,
        g,
        &est_f,
        est_g,
        omega,
    );
    assert!(r > 1.0, "{r}");
    let predicted = r.ln() / des.sample_time;
    let measured = linear_loop_rate(nf, &des, &point, (1e-9, 5.0 / predicted));
    assert!(
        (measured - predicted).abs() < 0.05 * predicted.abs() + 0.5,
        "measured {measured} 1/s, predicted {predicted} 1/s (radius {r})"
    );
}

#[test]
fn the_observer_loop_radius_is_the_growth_rate_of_the_reference_controllers_loop() {
    // The nominal observer's loop matrix, against the reference controller run on the sampled
    // normal form, at every point of the stage's box (measured: -40.41 1/s at nominal against
    // -40.41 predicted; 962 .. 1388 1/s at the corners against 1005 .. 1358). In simulation the
    // observer loses the stage's sine at J_s = 0.07 (0.74 rad).
    use gearforge_core::control::{coefficients_at, mode_frequencies, observer_loop_radius};
    let m = load_str(&stage("  estimator: { kind: observer }"), "stage.yaml").unwrap();
    let d = derive(&m).unwrap();
    let nf = &d.normal_form;
    let des = design(&m, nf, None).unwrap();
    let Some(gearforge_core::control::EstimatorDesign::Observer(o)) = &des.estimator else {
        panic!("the observer expected");
    };
    let est_f: Vec<f64> = nf.theta_f.iter().map(|c| c.nominal).collect();
    let omega = mode_frequencies(&m, nf).unwrap().1.max(49.0);
    let zero = vec![0.0; est_f.len()];
    for p in gearforge_core::control::parameter_points(&m) {
        let (f, g) = coefficients_at(nf, &p).expect("coefficients");
        let r = observer_loop_radius(
            o,
            (&des.surface, des.beta / des.width),
            des.sample_time,
            &f,
            g,
            (&est_f, nf.theta_g.nominal),
            (&zero, 0.0),
            omega,
        );
        let predicted = r.ln() / des.sample_time;
        // Decaying: a second's run; growing (about 1000 1/s at the corners): e^5 of it.
        let t1 = if predicted < 0.0 {
            1.0
        } else {
            5.0 / predicted
        };
        let measured = linear_loop_rate(nf, &des, &p, (1e-12, t1));
        assert!(
            (measured - predicted).abs() < 0.05 * predicted.abs() + 0.5,
            "{p:?}: measured {measured} 1/s, predicted {predicted} 1/s (radius {r})"
        );
    }
    // Unstable at the corners, so the design warns (the observer is the comparison method).
    let warned: Vec<String> = des.warnings.iter().map(ToString::to_string).collect();
    assert!(
        warned
            .iter()
            .any(|w| w
                .contains("the sampled loop with the nominal observer is unstable at the corner")),
        "{warned:?}"
    );
}

#[test]
fn the_estimates_projection_box_is_narrowed_to_where_the_loop_with_the_filters_holds() {
    // From one encoder the estimates do not identify the train, and they drift. two_wheel's
    // loop with the K-filters is stable with kappa at nominal, but unstable at the corner
    // c = 6e5, delta = 0.4 with kappa at the upper end of its box: the design narrows the
    // projection box to a quarter of the way to each end (kappa in [0.894, 1.112]). (Without
    // its declared backlash: the filters that keep the loop stable in the gap, which trust the
    // encoder less, leave no room to move, and the box is held.)
    let src = include_str!("../../models/two_wheel_encoder.yaml")
        .replace(", backlash: 1.0e-4 }", " }")
        + "  edge:\n    duration: 3\n    reference: { kind: sine, amplitude: 1, frequency: 2 }\n    \
           plant: physical\n    truth: { c: 6.0e5, delta: 0.4 }\n";
    let m = load_str(&src, "tw.yaml").unwrap();
    let d = derive(&m).unwrap();
    let des = design(&m, &d.normal_form, None).unwrap();
    let lumped = &d.normal_form.lumped[0];
    let (full_lo, full_hi) = (
        lumped.interval.lo() / lumped.nominal,
        lumped.interval.hi() / lumped.nominal,
    );
    let e = &des.estimates[0];
    let quarter = |end: f64| 1.0 + 0.25 * (end - 1.0);
    assert!(
        (e.lo - quarter(full_lo)).abs() < 1e-12 && (e.hi - quarter(full_hi)).abs() < 1e-12,
        "{e:?}, full box [{full_lo}, {full_hi}]"
    );
    let choice = des
        .rationale
        .iter()
        .find(|c| c.quantity == "estimate box (narrowed)")
        .expect("the rationale says why");
    assert!(
        choice
            .rule
            .contains("at the corner c = 600000, delta = 0.4"),
        "{choice:?}"
    );
    // What the narrowing prevents, in simulation: the same controller with kappa started at the
    // end of the full box (and the full box restored) loses the sine at that corner, and at the
    // end of the narrowed box it tracks.
    // (passed, max |e| after the settling time)
    let run_from = |kappa: f64| {
        let mut s = setup(&m, &d, "edge").unwrap();
        s.design.estimates[0].hi = full_hi;
        s.design.estimates[0].initial = kappa;
        let t = s.run_reference(1).unwrap();
        let late =
            t.t.iter()
                .zip(&t.e)
                .filter(|(t, _)| **t >= s.cfg.settle_time)
                .fold(0.0f64, |a, (_, v)| a.max(v.abs()));
        (s.judge(&t).passed(), late)
    };
    let (passed, late) = run_from(full_hi * (1.0 - 1e-9));
    assert!(!passed && late > 0.1, "{late}");
    let (passed, late) = run_from(e.hi);
    assert!(
        passed && late < 20.0 * std::f64::consts::TAU / COUNTS,
        "{late}"
    );
}

/// A SCARA shoulder (a train written for these tests): a servo, a 50:1 harmonic drive, a
/// flexspline of 3000-5000 N m/rad with 2 N m s/rad of internal damping, a 0.1-0.3 kg m^2 link,
/// and a 20-bit encoder on the link. The damper puts a zero in y / u at -K/D (-1500 ..
/// -2500 rad/s), and the design compensates it.
const SCARA: &str = r#"
name: scara
description: "SCARA shoulder: servo, harmonic drive 50:1, flexspline with damping, link"
parameters:
  J_m: { value: 4.0e-5 }
  J_f: { value: 5.0e-4 }
  J_l: { nominal: 0.2, range: [0.1, 0.3] }
  n:   { value: 50 }
  K:   { nominal: 4.0e3, range: [3.0e3, 5.0e3] }
  D:   { value: 2.0 }
  b_l: { value: 0.02 }
train:
  bodies:
    - { name: motor, inertia: J_m }
    - { name: flange, inertia: J_f }
    - { name: link, inertia: J_l, damping: b_l }
  couplings:
    - { kind: rigid_mesh, from: motor, to: flange, ratio: n }
    - { kind: shaft, from: flange, to: link, stiffness: K, damping: D }
  input: motor
  output: link
sensors:
  - { body: link, kind: encoder, counts_per_rev: 1048576 }
disturbance: { torques: [{ torque: 0.3, at: link }, { torque: 0.002, at: motor }] }
controller:
  bandwidth: 14
  sample_time: 2.5e-4
  actuator_limit: 0.64
  zeros: compensate
scenarios:
  sine:
    duration: 4
    reference: { kind: sine, amplitude: 0.5, frequency: 1 }
    plant: physical
"#;

/// The reference controller, with the readings it is given recorded.
struct Recording {
    inner: ReferenceController,
    readings: Vec<f64>,
}

impl Controller for Recording {
    fn order(&self) -> usize {
        self.inner.order()
    }
    fn estimate_names(&self) -> Vec<String> {
        self.inner.estimate_names()
    }
    fn reset(&mut self) {
        self.inner.reset();
        self.readings.clear();
    }
    fn step(&mut self, w: &[f64], x: &[f64]) -> f64 {
        self.readings.extend_from_slice(x);
        self.inner.step(w, x)
    }
    fn surface(&self) -> f64 {
        self.inner.surface()
    }
    fn estimates(&self) -> &[f64] {
        self.inner.estimates()
    }
    fn state_estimate(&self) -> Option<&[f64]> {
        self.inner.state_estimate()
    }
}

#[test]
fn a_damped_train_is_read_at_its_output_and_the_filters_are_fed_the_reduced_output() {
    // With a damper's zero the law's state is the reduced output y / q(s) and its derivatives,
    // which no sensor reads: the encoder reads the link angle y. The simulated encoder must
    // give exactly that, quantised, and the design feeds the filters y through the nominal
    // 1 / q(s), so that they see the output they model.
    let m = load_str(SCARA, "scara.yaml").unwrap();
    let d = derive(&m).unwrap();
    let mut s = setup(&m, &d, "sine").unwrap();
    let stages = s.design.zero_filter.as_ref().map_or(0, |z| z.reading.len());
    assert_eq!(
        stages, 1,
        "one damper, one stage of 1 / q(s) on the reading"
    );
    let mut rec = Recording {
        inner: ReferenceController::new(s.design.clone()),
        readings: Vec::new(),
    };
    let t = s.run(&mut rec, 1).unwrap();
    let count = std::f64::consts::TAU / 1_048_576.0;
    assert_eq!(rec.readings.len(), t.y.len());
    for (k, (r, y)) in rec.readings.iter().zip(&t.y).enumerate() {
        assert_eq!(*r, (y / count).round() * count, "sample {k}");
    }
    // The estimate of the reduced output stays within a count of the plant's, and the link
    // tracks the sine within a count (measured 3.6e-6 and 1.6e-6 rad). The filters fed the raw
    // reading instead estimate y, a lag of |w'| D / K (1.6e-3 rad here) off the reduced
    // output, and left 2.5e-4 rad of tracking error.
    let late = |col: &[f64]| late_max(&t, col, s.cfg.settle_time);
    assert!(
        late(&t.state_error[0]) < count,
        "{}",
        late(&t.state_error[0])
    );
    assert!(late(&t.e) < count, "{}", late(&t.e));
}

/// conveyor4.yaml read by a 2^16-count encoder on the tail drum at 50 us, its scenarios
/// replaced by a ramp with the truth at the light, stiff corner; `ranges` in place of the box.
fn conveyor_from_tail(j_t: &str, k_b: &str) -> String {
    let src = include_str!("../../models/conveyor4.yaml");
    let head = &src[..src.find("scenarios:").expect("scenarios")];
    let head = head
        .replace(
            "disturbance:",
            "sensors:\n  - { body: tail, kind: encoder, counts_per_rev: 65536 }\n\ndisturbance:",
        )
        .replace("sample_time: 1.0e-4", "sample_time: 5.0e-5")
        .replace("range: [1.0, 2.5]", &format!("range: {j_t}"))
        .replace("range: [1.4e5, 2.6e5]", &format!("range: {k_b}"));
    format!(
        "{head}scenarios:\n  corner:\n    duration: 4\n    reference: {{ kind: expression, expr: \
         \"2*(t - 1 + exp(-t))\" }}\n    plant: physical\n    truth: {{ J_t: 1.0, k_b: 2.6e5 }}\n"
    )
}

#[test]
fn a_loop_with_a_lightly_damped_filter_pair_is_resolved_with_the_one_filter_of_the_estimate() {
    // The conveyor read at its tail drum at 50 us: the filters mirror its belt mode at 1102
    // rad/s with a damping of 1e-4. With both filters in the loop each of their poles is an
    // eigenvalue twice, and the pair near the unit circle was not resolved (two scalings gave
    // 0.999996 and 1.00035 at one disturbance pole and noise factor, and the design was
    // refused). Formed with the one filter of the estimate, the loop is resolved: the design
    // passes (5 bandwidths, 256 x the sensor's noise, the estimates held), and its worst corner
    // tracks in simulation.
    use gearforge_core::control::{coefficients_at, estimated_loop_radius};
    let wide = conveyor_from_tail("[1.0, 2.5]", "[1.4e5, 2.6e5]");
    assert_eq!(design_errors(&wide, "c.yaml"), "");
    let m = load_str(&wide, "c.yaml").unwrap();
    let d = derive(&m).unwrap();
    let mut s = setup(&m, &d, "corner").unwrap();
    let kf = kfilter_of(&s.design).clone();
    assert_eq!(kf.noise_scale, 256.0);
    let t = s.run_reference(100).unwrap();
    let late = t.e[3 * t.e.len() / 4..]
        .iter()
        .fold(0.0f64, |a, v| a.max(v.abs()));
    // Measured 2.9e-5 rad after settling (and 8.5e-7 after 20 s); one count is 9.6e-5.
    assert!(t.diverged_at.is_none() && late < 1e-4, "late {late}");
    // The filters of 10 bandwidths and 64 x the sensor's noise, which one scaling of the
    // two-filter loop passed at 0.999996, grow at that corner in simulation; the loop with the
    // one filter says so in both scalings.
    let nf = &d.normal_form;
    let disturbance = m.disturbance.as_ref().unwrap();
    let (delta, _) = gearforge_core::control::disturbance_bound(&m, nf, disturbance);
    let f: Vec<f64> = nf.theta_f.iter().map(|c| c.nominal).collect();
    let marginal = kfilter::design(
        &f,
        nf.theta_g.nominal,
        delta,
        (kf.resolution, 64.0),
        kf.bandwidth,
        Some(10.0 * kf.bandwidth),
        s.design.sample_time,
    )
    .unwrap();
    let corner =
        std::collections::BTreeMap::from([("J_t".to_owned(), 1.0), ("k_b".to_owned(), 2.6e5)]);
    let full: std::collections::BTreeMap<String, f64> = m
        .parameters
        .iter()
        .map(|(k, p)| (k.clone(), corner.get(k).copied().unwrap_or(p.nominal())))
        .collect();
    let (fc, gc) = coefficients_at(nf, &full).unwrap();
    let omega = kf.scale;
    let radius = |omega: f64| {
        estimated_loop_radius(
            &marginal,
            &s.design.surface,
            s.design.beta / s.design.width,
            s.design.sample_time,
            &fc,
            gc,
            &f,
            nf.theta_g.nominal,
            omega,
            (&[1.0], &[]),
            None,
        )
    };
    let (a, b) = (radius(omega), radius(1.37 * omega));
    assert!(a > 1.0 && b > 1.0 && (a - b).abs() < 1e-6, "{a} {b}");
    s.design.estimator = Some(gearforge_core::control::EstimatorDesign::KFilter(marginal));
    let t = s.run_reference(100).unwrap();
    let early = t.e[..t.e.len() / 4]
        .iter()
        .fold(0.0f64, |a, v| a.max(v.abs()));
    let late = t.e[3 * t.e.len() / 4..]
        .iter()
        .fold(0.0f64, |a, v| a.max(v.abs()));
    assert!(late > 10.0 * early, "early {early}, late {late}");
}
