//! A second encoder on another body (docs/method.md, section 3.6): its angle as a map of the
//! law's state, the held filter's correction by it, and the loop tracked from both encoders.

use gearforge_core::control::{parameter_points, second_reading};
use gearforge_core::model::load_str;
use gearforge_core::reduce::derive;

#[test]
fn the_motor_angle_of_two_wheel_is_its_closed_form_in_the_load_state() {
    // Wheel 2 obeys J2 y'' = -b2 y' + r2 k (r1 phi1 - r2 y) with k = c cos(delta)^2, so
    // phi1 = (k r2^2 y + b2 y' + J2 y'') / (k r1 r2), and no y''' term.
    let src = include_str!("../../models/two_wheel_encoder.yaml");
    let m = load_str(src, "two_wheel_encoder.yaml").unwrap();
    let d = derive(&m).unwrap();
    for (c, delta) in [(1.0e6, 0.35), (6.0e5, 0.4), (1.4e6, 0.3)] {
        let mut point = parameter_points(&m)[0].clone();
        point.insert("c".into(), c);
        point.insert("delta".into(), delta);
        let map = second_reading::map_at(&m, &d.normal_form, "wheel1", &point).unwrap();
        let (j2, r1, r2, b2) = (1.2e-2, 0.02, 0.05, 5.0e-3);
        let k = c * f64::cos(delta).powi(2);
        let want = [r2 / r1, b2 / (k * r1 * r2), j2 / (k * r1 * r2), 0.0];
        for (i, (got, want)) in map.iter().zip(want).enumerate() {
            let scale = want.abs().max(1e-12 * (r2 / r1));
            assert!(
                (got - want).abs() <= 1e-9 * scale,
                "entry {i} at c = {c}: {got:e} against {want:e}"
            );
        }
        // The output's own map is y itself.
        let own = second_reading::map_at(&m, &d.normal_form, "wheel2", &point).unwrap();
        assert!((own[0] - 1.0).abs() < 1e-12 && own[1..].iter().all(|v| v.abs() < 1e-12));
    }
}

const FIXTURE: &str = include_str!("../../tests/fixtures/three_body_two_encoders.yaml");

/// The held estimator of `src` (a model with two sensors).
fn held_design(
    src: &str,
) -> (
    gearforge_core::model::Model,
    gearforge_core::reduce::Derivation,
) {
    let m = load_str(src, "two.yaml").expect("the model loads");
    let d = derive(&m).expect("the model derives");
    (m, d)
}

#[test]
fn the_estimator_with_both_readings_is_exact_on_its_own_train() {
    // On the nominal linear train with exact readings, u held over each sample and a constant
    // torque on the motor (the filters' input disturbance), a correct observer's estimate
    // converges to the true state and disturbance: this checks the Kalman filter's
    // realisation in the held filter's coordinates (the reading's deviation, the u shift, the
    // second reading's offset) against the plant itself, not against the formulas.
    use gearforge_core::control::{EstimatorDesign, design, kfilter::FilterState};
    use gearforge_core::sim::Rk4;
    let (m, d) = held_design(FIXTURE);
    let des = design(&m, &d.normal_form, None).unwrap();
    let Some(EstimatorDesign::KFilter(kf)) = &des.estimator else {
        panic!("K-filters expected");
    };
    assert!(des.held_filter().is_some_and(|h| h.second.is_some()));
    let (f, g) = des.start_coefficients();
    let s = gearforge_core::scenario::setup(&m, &d, "sine").unwrap();
    let plant = &*s.plant;
    let n = des.order;
    let ts = des.sample_time;
    let torque = 2.0e-3;
    let mut x = vec![0.0; plant.dim()];
    let mut rk = Rk4::new(plant.dim());
    let mut st = FilterState::new(n + 1);
    let (mut xhat, mut truth) = (vec![0.0; n], vec![0.0; n]);
    let mut worst = vec![0.0f64; n + 1];
    let mut scale = vec![0.0f64; n];
    for k in 0..40_000 {
        let t = k as f64 * ts;
        let y = plant.output(&x);
        let y2 = plant.second_reading(&x).unwrap();
        kf.advance(&mut st, y, None);
        kf.second_reading(&mut st, y2);
        kf.estimate(&mut st, &f, g);
        let d_hat = kf.chain(&mut st, &mut xhat);
        plant.normal_state(t, &x, &mut truth);
        if t > 3.0 {
            for i in 0..n {
                worst[i] = worst[i].max((xhat[i] - truth[i]).abs());
                scale[i] = scale[i].max(truth[i].abs());
            }
            worst[n] = worst[n].max((d_hat - g * torque).abs());
        }
        let u = 0.05 * (2.0 * std::f64::consts::PI * 3.0 * t).sin();
        kf.applied(&mut st, u);
        for j in 0..10 {
            rk.step(
                plant,
                t + j as f64 * ts / 10.0,
                &mut x,
                u,
                torque,
                ts / 10.0,
            )
            .unwrap();
        }
    }
    for i in 0..n {
        assert!(
            worst[i] <= 1e-5 * scale[i],
            "y^({i}): error {:e} against {:e}",
            worst[i],
            scale[i]
        );
    }
    assert!(
        worst[n] <= 1e-4 * g * torque,
        "disturbance: error {:e} against {:e}",
        worst[n],
        g * torque
    );
}

/// The largest |e| after the settling time of scenario `name` of `src`, run by the reference
/// controller.
fn late_error(src: &str, name: &str) -> f64 {
    let (m, d) = held_design(src);
    let mut s = gearforge_core::scenario::setup(&m, &d, name).expect("the scenario sets up");
    let t = s.run_reference(10).expect("the scenario runs");
    assert!(t.diverged_at.is_none(), "{name} diverged");
    t.metrics.max_abs_e_after_settle
}

#[test]
fn a_fine_motor_encoder_sharpens_a_coarse_load_encoder_where_its_map_is_known() {
    // Load alone (12 bits, 1.5e-3 rad a count) against load and motor (20 bits): the same
    // train, design and scenarios. Measured: sine 4.3e-4 -> 2.4e-5 rad, the light and heavy
    // rotors 4.9e-4 / 5.0e-4 -> 2.3e-5 / 2.5e-5, the Coulomb step 7.2e-4 -> 2.7e-4.
    let load_only = FIXTURE.replace(
        "  - { body: motor, kind: encoder, counts_per_rev: 1048576 }\n",
        "",
    );
    assert_ne!(load_only, FIXTURE);
    for (name, factor) in [
        ("sine", 5.0),
        ("light_rotor", 5.0),
        ("heavy_rotor", 5.0),
        ("coulomb_step", 2.0),
    ] {
        let (one, two) = (late_error(&load_only, name), late_error(FIXTURE, name));
        assert!(
            two * factor < one,
            "{name}: both encoders {two:e}, the load's alone {one:e}"
        );
    }
}

#[test]
fn declared_backlash_between_the_encoders_lowers_the_trust_in_the_second() {
    use gearforge_core::control::{EstimatorDesign, design};
    let gain_and_mismatch = |src: &str| {
        let (m, d) = held_design(src);
        let des = design(&m, &d.normal_form, None).unwrap();
        let Some(EstimatorDesign::KFilter(kf)) = &des.estimator else {
            panic!("K-filters expected");
        };
        let s = kf.second.as_ref().unwrap();
        let h = des.held_filter().unwrap().second.as_ref().unwrap();
        (h.gain.clone(), s.mismatch, s.map[0])
    };
    let play = 3.3e-4;
    let with_play = FIXTURE.replace(
        "counts_per_rev: 1048576 }",
        &format!("counts_per_rev: 1048576, backlash: {play} }}"),
    );
    let (g0, m0, ratio) = gain_and_mismatch(FIXTURE);
    let (g1, m1, _) = gain_and_mismatch(&with_play);
    // The motor reads the lost motion times the ratio (4): 1.3e-3 rad, 220 of its counts.
    assert!((ratio - 4.0).abs() < 1e-12, "{ratio}");
    assert!(m1 >= m0 + play * ratio * (1.0 - 1e-12), "{m0:e} -> {m1:e}");
    // The reading's weight in y'' .. y^(5) and the disturbance falls 17 to 970 x (measured);
    // the position's, 1.46e-3 -> 1.31e-3, hardly.
    for i in 2..g0.len() {
        assert!(
            g1[i].abs() * 10.0 < g0[i].abs(),
            "entry {i}: gain {:e} -> {:e}",
            g0[i],
            g1[i]
        );
    }
}

const COUNT: f64 = std::f64::consts::TAU / 131_072.0;

#[test]
fn three_body_tracks_within_twenty_counts_from_load_and_motor_encoders_over_the_box() {
    // models/three_body_encoders.yaml: both 2^17-count encoders, the shaft's stiffness at
    // nominal and at both ends of its range, with the mesh's backlash and Coulomb friction.
    // Measured: rough_sine 3.8e-4 rad at nominal and 7.7e-4 at k_s = 350, rough_step 3.0e-4,
    // coulomb_step 1.1e-4, sine 3.4e-5 (from the load encoder alone at nominal: 3.3e-4,
    // 2.2e-4, 7.8e-5, 2.9e-5).
    let runs = three_body_box::runs(include_str!("../../models/three_body_encoders.yaml"));
    for (name, k_s, late, _, inputs) in runs {
        assert_eq!(inputs, 2, "{name}");
        assert!(
            late <= 20.0 * COUNT,
            "{name}, k_s {k_s}: |e| after settling {late:e} rad = {:.1} counts",
            late / COUNT
        );
    }
}

#[path = "common/key_error.rs"]
mod key_error;

#[path = "common/three_body_box.rs"]
mod three_body_box;

#[path = "common/two_wheel_box.rs"]
mod two_wheel_box;

#[test]
fn two_wheel_tracks_within_twenty_counts_from_motor_and_load_encoders_over_the_box() {
    // models/two_wheel_encoder.yaml with a second 2^17-count encoder on the motor (wheel 1),
    // the estimates held; the sine and the Coulomb step at the nominal point and every corner.
    let src = include_str!("../../models/two_wheel_encoder.yaml");
    let head = &src[..src.find("scenarios:").unwrap()];
    let head = head
        .replace(
            "  - { body: wheel2, kind: encoder, counts_per_rev: 131072 }\n",
            "  - { body: wheel2, kind: encoder, counts_per_rev: 131072 }\n  - { body: wheel1, kind: encoder, counts_per_rev: 131072 }\n",
        )
        .replace(
            "  reference_filter: { bandwidth: 20 }\n",
            "  adaptation: { hold: true }\n",
        );
    let src = format!("{head}scenarios:\n{}", two_wheel_box::scenarios());
    for (name, late, _, inputs) in two_wheel_box::runs(&src) {
        assert_eq!(inputs, 2, "{name}");
        assert!(
            late <= 20.0 * COUNT,
            "{name}: |e| after settling {late:e} rad = {:.1} counts",
            late / COUNT
        );
    }
}

#[test]
fn second_sensors_are_checked_with_locations() {
    let src = include_str!("../../models/three_body_encoders.yaml");
    let sensors = "sensors:\n  - { body: load, kind: encoder, counts_per_rev: 131072 }\n  - { body: motor, kind: encoder, counts_per_rev: 131072 }\n";
    assert!(src.contains(sensors));
    let line = 1 + src[..src.find(sensors).unwrap()].matches('\n').count();
    // (the sensors' lines, the key, a part of the message, the line of the error past `sensors:`)
    let table = [
        (
            "sensors:\n  - { body: load, kind: encoder, counts_per_rev: 131072 }\n  - { body: motor, kind: encoder, counts_per_rev: 131072 }\n  - { body: wheel, kind: encoder, counts_per_rev: 131072 }\n",
            "sensors",
            "give one or two sensors",
            1,
        ),
        (
            "sensors:\n  - { body: motor, kind: encoder, counts_per_rev: 131072 }\n  - { body: load, kind: encoder, counts_per_rev: 131072 }\n",
            "sensors[0].body",
            "the first sensor must measure the output `load`",
            1,
        ),
        (
            "sensors:\n  - { body: load, kind: encoder, counts_per_rev: 131072 }\n  - { body: load, kind: angle }\n",
            "sensors[1].body",
            "already measures the output",
            2,
        ),
        (
            "sensors:\n  - { body: load, kind: encoder, counts_per_rev: 131072 }\n  - { body: brake, kind: angle }\n",
            "sensors[1].body",
            "`brake` is not a body of the train; the bodies are: `motor`, `wheel`, `load`",
            2,
        ),
        (
            "sensors:\n  - { body: load, kind: encoder, counts_per_rev: 131072, backlash: 1.0e-4 }\n  - { body: motor, kind: angle }\n",
            "sensors[0].backlash",
            "the first sensor reads the output itself",
            1,
        ),
        (
            "sensors:\n  - { body: load, kind: encoder, counts_per_rev: 131072 }\n  - { body: motor, kind: angle, backlash: -1.0e-4 }\n",
            "sensors[1].backlash",
            "",
            2,
        ),
    ];
    for (lines, key, needle, at) in table {
        let hit = key_error::refused_at(&src.replace(sensors, lines), key, needle);
        assert_eq!(hit.loc.line as usize, line + at, "{hit}");
    }
    // Equations do not say what another body's angle is.
    let eq = include_str!("../../models/two_wheel_equations.yaml").replace(
        "disturbance:",
        "sensors:\n  - { body: phi2, kind: angle }\n  - { body: phi1, kind: angle }\n\ndisturbance:",
    );
    let e = load_str(&eq, "eq.yaml").unwrap_err();
    assert!(
        e.iter()
            .any(|x| x.key == "sensors[1].body" && x.message.contains("a body of a `train:`")),
        "{e}"
    );
}

#[test]
fn the_design_names_what_a_second_sensor_needs() {
    use gearforge_core::control::design;
    let src = include_str!("../../models/three_body_encoders.yaml");
    let hold = "  adaptation: { hold: true }                # the estimates held: a second sensor needs it\n";
    assert!(src.contains(hold));
    for (text, key, needle) in [
        (
            src.replace(hold, ""),
            "controller.adaptation.hold",
            "set `controller.adaptation.hold: true`",
        ),
        (
            src.replace(hold, &format!("{hold}  estimator: {{ kind: observer }}\n")),
            "controller.estimator.kind",
            "the nominal observer reads one sensor",
        ),
    ] {
        let (m, d) = held_design(&text);
        let e = design(&m, &d.normal_form, None).unwrap_err();
        let hit = e
            .iter()
            .find(|x| x.key == key)
            .unwrap_or_else(|| panic!("no {key} in {e}"));
        assert!(hit.message.contains(needle), "{hit}");
        // At the second sensor's body.
        assert_eq!(hit.loc.line as usize, 39, "{hit}");
    }
    // A scenario whose plant has no second body to read.
    let nf = src.replace(
        "  sine:\n    duration: 5\n    reference: { kind: sine, amplitude: 0.5, frequency: 1 }\n    plant: physical\n",
        "  sine:\n    duration: 5\n    reference: { kind: sine, amplitude: 0.5, frequency: 1 }\n    plant: normal_form\n",
    );
    let (m, d) = held_design(&nf);
    let e = gearforge_core::scenario::setup(&m, &d, "sine").unwrap_err();
    assert!(
        e.to_string().contains("simulate it with `plant: physical`"),
        "{e}"
    );
}

#[test]
fn a_design_whose_estimates_move_reads_the_first_sensor_alone_as_its_code_does() {
    // Moved after design, the estimates are no longer where the held filter was computed: the
    // reference and the generated code both fall back to the modal K-filters from the first
    // reading, and the design's measurement length says so.
    use gearforge_core::control::{ReferenceController, design};
    use gearforge_core::sim::Controller;
    let (m, d) = held_design(include_str!("../../models/three_body_encoders.yaml"));
    let mut des = design(&m, &d.normal_form, None).unwrap();
    assert_eq!(des.inputs(), 2);
    des.estimates[0].initial *= 1.01;
    des.estimates[0].lo = des.estimates[0].initial;
    des.estimates[0].hi = des.estimates[0].initial;
    assert!(des.held_filter().is_none());
    assert_eq!(des.inputs(), 1);
    let mut c = ReferenceController::new(des);
    let w = [0.0; 7];
    // The second reading, wherever it is, changes nothing.
    let a = c.step(&w, &[1e-3, 0.0]);
    c.reset();
    let b = c.step(&w, &[1e-3, 5.0]);
    assert_eq!(a.to_bits(), b.to_bits());
}
