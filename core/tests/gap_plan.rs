//! The gap plan (`controller.backlash: plan`, docs/method.md 3.7): two_wheel with its mesh
//! backlash, encoders on motor and load, tracked within 20 load counts over the box, where the
//! adaptive law through the same gap ends at one gap.

use gearforge_core::control::{ReferenceController, design};
use gearforge_core::model::load_str;
use gearforge_core::reduce::derive;
use gearforge_core::scenario::{Setup, setup};
use gearforge_core::sim::{Controller, Trace};
use std::collections::BTreeMap;

const MODEL: &str = include_str!("../../models/two_wheel_encoders.yaml");

/// One count of the 2^17-count load encoder (rad).
const COUNT: f64 = std::f64::consts::TAU / 131_072.0;

/// The nominal point and the four corners of the box (c, delta).
const POINTS: [(f64, f64); 5] = [
    (1.0e6, 0.35),
    (6.0e5, 0.3),
    (6.0e5, 0.4),
    (1.4e6, 0.3),
    (1.4e6, 0.4),
];

/// max |e| after `settle` s.
fn late(t: &Trace, settle: f64) -> f64 {
    t.t.iter()
        .zip(&t.e)
        .filter(|(t, _)| **t >= settle)
        .map(|(_, e)| e.abs())
        .fold(0.0, f64::max)
}

/// max |e| after settling of the set-up `s` run with the unknowns at `truth` (it must not
/// diverge).
fn late_at(s: &Setup, truth: &[(&str, f64)]) -> f64 {
    let truth: BTreeMap<String, f64> = truth.iter().map(|(p, v)| ((*p).to_owned(), *v)).collect();
    let mut at = s.with_truth(&truth).expect("the truth applies");
    let t = at.run_reference(1).expect("it runs");
    assert!(t.diverged_at.is_none(), "diverged at {truth:?}");
    late(&t, at.cfg.settle_time)
}

/// max |e| after settling of `scenario` of the model `yaml` at each point of the box.
fn over_the_box(yaml: &str, scenario: &str) -> Vec<f64> {
    let m = load_str(yaml, "plan.yaml").expect("the model loads");
    let d = derive(&m).expect("it derives");
    let s = setup(&m, &d, scenario).expect("it sets up");
    POINTS
        .iter()
        .map(|&(c, delta)| late_at(&s, &[("c", c), ("delta", delta)]))
        .collect()
}

/// The design's warnings at `sensors` whose message contains `containing`, located in `file`.
fn sensor_warnings(yaml: &str, file: &str, containing: &str) -> Vec<String> {
    let m = load_str(yaml, file).expect("the model loads");
    let d = derive(&m).expect("it derives");
    let des = design(&m, &d.normal_form, None).expect("the plan designs");
    des.warnings
        .into_iter()
        .filter(|w| w.key == "sensors" && w.message.contains(containing))
        .map(|w| w.to_string())
        .collect()
}

/// The located refusal of `yaml`'s design, or "" when it designs.
fn refusal(yaml: &str) -> String {
    let m = load_str(yaml, "plan.yaml").expect("the model loads");
    let d = derive(&m).expect("it derives");
    design(&m, &d.normal_form, None).map_or_else(|e| e.to_string(), |_| String::new())
}

#[test]
fn the_plan_tracks_through_the_backlash_within_twenty_counts_over_the_box() {
    // Measured: step 6.7 / 7.5 / 2.6 / 3.8 / 2.8 counts, sine 3.1 / 2.1 / 1.5 / 5.5 / 3.3
    // (nominal, then the corners).
    for scenario in ["rough_step", "rough_sine"] {
        for (late, point) in over_the_box(MODEL, scenario).iter().zip(POINTS) {
            assert!(
                *late <= 20.0 * COUNT,
                "{scenario} at {point:?}: {:.1} counts",
                late / COUNT
            );
        }
    }
}

#[test]
fn the_adaptive_law_through_the_same_gap_ends_at_about_one_gap() {
    // The same train and scenario from the load's encoder alone with the adaptive law: the load
    // rattles across the gap at rest (40 to 45 counts, the gap is 42).
    let through = MODEL
        .replace("  backlash: plan ", "  backlash: through ")
        .replace(
            "  - { body: wheel1, kind: encoder, counts_per_rev: 131072 }\n",
            "",
        );
    assert_ne!(through, MODEL);
    let worst = over_the_box(&through, "rough_step")
        .into_iter()
        .fold(0.0, f64::max);
    assert!(worst > 30.0 * COUNT, "{:.1} counts", worst / COUNT);
}

#[test]
fn the_rest_catch_holds_with_less_or_more_friction_than_declared() {
    // The plan feeds 5 mN m of Coulomb torque forward and cancels the rest with its filter's
    // drifting torque: with none, and with half as much again, the step still ends within 20
    // counts at every point.
    for torque in ["0.0", "0.0075"] {
        let yaml = MODEL.replace(
            "    coulomb: [{ body: wheel1, torque: 0.005 }]\n    expect: { max_error: 9.6e-4 }\n  # A 1 rad sine",
            &format!("    coulomb: [{{ body: wheel1, torque: {torque} }}]\n    expect: {{ max_error: 9.6e-4 }}\n  # A 1 rad sine"),
        );
        assert_ne!(yaml, MODEL);
        for (late, point) in over_the_box(&yaml, "rough_step").iter().zip(POINTS) {
            assert!(
                *late <= 20.0 * COUNT,
                "{torque} N m at {point:?}: {:.1} counts",
                late / COUNT
            );
        }
    }
}

#[test]
fn the_motor_follows_the_flank_plan() {
    // In the middle of the step's acceleration the load's torque presses the forward flank:
    // the motor (its encoder, in the load's angle) leads the load by the half gap and the
    // mesh's deflection, within a few counts.
    let m = load_str(MODEL, "plan.yaml").unwrap();
    let d = derive(&m).unwrap();
    let mut s = setup(&m, &d, "rough_step").unwrap();
    let plan = s.design.gap_plan.clone().expect("the design plans the gap");
    s.cfg.duration = 0.2;
    let mut ctrl = ReferenceController::new(s.design.clone());
    let t = s.run(&mut ctrl, 1).expect("it runs");
    // At 0.2 s the reference accelerates (w'' > 0): sigma = 1.
    let last = t.t.len() - 1;
    let y = t.y[last];
    let w = t.w[last];
    assert!(ctrl.surface().abs() < 1e-3, "{}", ctrl.surface());
    // The load follows w to within the deflection's uncertainty and a few counts.
    assert!((w - y).abs() < 5.0 * COUNT, "{} counts", (w - y) / COUNT);
    assert!(plan.half_gap > 40.0 * COUNT && plan.half_gap < 44.0 * COUNT);
}

#[test]
fn the_plan_is_refused_where_it_does_not_apply() {
    let cases = [
        // One encoder: the plan reads the motor's.
        (
            MODEL.replace(
                "  - { body: wheel1, kind: encoder, counts_per_rev: 131072 }\n",
                "",
            ),
            "reads two encoders",
        ),
        // A load whose reflected inertia (J2 / N^2 = 0.16) is 64 times the motor's: the motor's
        // filter, which models the motor alone, leaves the loop in contact unstable (a servo into
        // a 0.9 kg m^2 table through 15:1 held a cycle at the torque limit in simulation).
        (
            MODEL.replace(
                "J2:    { value: 1.2e-2, unit: \"kg m^2\" }",
                "J2:    { value: 1.0, unit: \"kg m^2\" }",
            ),
            "unstable with the link in contact",
        ),
        // No declared gap.
        (
            MODEL.replace(", backlash: 1.0e-4 }", " }"),
            "has no `backlash`",
        ),
        // The load's inertia uncertain: the plan feeds it forward.
        (
            MODEL.replace(
                "J2:    { value: 1.2e-2, unit: \"kg m^2\" }",
                "J2:    { nominal: 1.2e-2, range: [1.0e-2, 1.4e-2], unit: \"kg m^2\" }",
            ),
            "the load's inertia",
        ),
    ];
    for (yaml, why) in cases {
        assert_ne!(yaml, MODEL, "{why}");
        let e = refusal(&yaml);
        assert!(
            e.contains("controller.backlash") && e.contains(why),
            "{why}: {e}"
        );
    }
    assert_eq!(refusal(MODEL), "");
}

#[test]
fn the_plan_stands_where_the_adaptive_law_beside_it_is_refused() {
    // tests/fixtures/pan_axis.yaml: the adaptive law's K-filters lose the loop at the soft mesh
    // with the gap, which would refuse the model; the plan does not run them, so the design
    // stands with that refusal as a warning, and the pan ends within 20 load counts at nominal
    // and at both ends of the stiffness range (measured 11.5 / 12.3 / 13.5).
    let yaml = include_str!("../../tests/fixtures/pan_axis.yaml");
    let m = load_str(yaml, "pan_axis.yaml").expect("the model loads");
    let d = derive(&m).expect("it derives");
    let des = design(&m, &d.normal_form, None).expect("the plan designs");
    assert!(des.gap_plan.is_some());
    assert!(
        des.warnings
            .iter()
            .any(|w| w.key == "sensors" && w.message.contains("designs but does not run")),
        "{:?}",
        des.warnings
    );
    // The same train with the adaptive law is refused at the same key.
    let through = yaml.replace("  backlash: plan", "  backlash: through").replace(
        "  - { body: servo, kind: encoder, counts_per_rev: 131072 }   # 2^17, the servo encoder\n",
        "",
    );
    assert_ne!(through, yaml);
    assert!(
        refusal(&through).contains("sensors"),
        "{}",
        refusal(&through)
    );
    let count = std::f64::consts::TAU / 262_144.0;
    let s = setup(&m, &d, "pan").expect("it sets up");
    for k in [3.5e5, 2.0e5, 5.0e5] {
        let e = late_at(&s, &[("k", k)]);
        assert!(e <= 20.0 * count, "k = {k}: {:.1} counts", e / count);
    }
}

#[test]
fn a_motor_encoder_coarser_than_the_loads_count_is_warned_of() {
    // The pan axis's servo encoder at 2^17 steps half a pan count through 4:1; at 2^14 it steps
    // 4 of them, coarser than the rest catch's distances (its pan then ends 75 counts off at
    // nominal, 16 and 89 at the ends of the stiffness range: docs/method.md 3.7).
    let yaml = include_str!("../../tests/fixtures/pan_axis.yaml");
    let warned = |yaml: &str| sensor_warnings(yaml, "pan_axis.yaml", "the motor's encoder");
    assert_eq!(warned(yaml), Vec::<String>::new());
    let coarse = yaml.replace(
        "counts_per_rev: 131072 }   # 2^17, the servo encoder",
        "counts_per_rev: 16384 }",
    );
    assert_ne!(coarse, yaml);
    let w = warned(&coarse);
    assert_eq!(w.len(), 1, "{w:?}");
    // Located at the servo's sensor, with the count it needs: 2^18 / 4.
    assert!(w[0].starts_with("pan_axis.yaml:32:"), "{}", w[0]);
    assert!(w[0].contains("4 of the load encoder's counts"), "{}", w[0]);
    assert!(w[0].contains("65536 counts per revolution"), "{}", w[0]);
}

#[test]
fn the_plan_holds_a_load_heavier_than_its_motor_within_twenty_counts() {
    // tests/fixtures/azimuth_drive.yaml: 6:1 into a load reflected at 2.4 times the motor's rotor
    // (two_wheel's is 0.77). Measured: slew 10.6 / 7.4 / 9.4 counts, track 0.5 / 8.5 / 0.8.
    let yaml = include_str!("../../tests/fixtures/azimuth_drive.yaml");
    let m = load_str(yaml, "azimuth_drive.yaml").expect("the model loads");
    let d = derive(&m).expect("it derives");
    let count = std::f64::consts::TAU / 131_072.0;
    for scenario in ["slew", "track"] {
        let s = setup(&m, &d, scenario).expect("it sets up");
        assert!(s.design.gap_plan.is_some());
        for k in [6.0e5, 4.0e5, 8.0e5] {
            let e = late_at(&s, &[("k", k)]);
            assert!(
                e <= 20.0 * count,
                "{scenario} at k = {k}: {:.1} counts",
                e / count
            );
        }
    }
}

#[test]
fn the_forecast_jitter_of_u_is_the_simulated_one() {
    // The motor encoder's rounding through the motor's loop, as `design` forecasts it (white,
    // step^2 / 12), against the simulated u of the sine's strokes on a pressed flank (away from
    // the crossings near w = 0), less a cubic fitted over each 20 ms (the plan's smooth
    // feedforward). Measured: 2.18e-2 N m forecast, 2.22e-2 simulated.
    let m = load_str(MODEL, "plan.yaml").expect("the model loads");
    let d = derive(&m).expect("it derives");
    let des = design(&m, &d.normal_form, None).expect("the plan designs");
    let plan = des.gap_plan.as_ref().expect("a plan");
    let forecast = gearforge_core::control::gap_plan::motor_jitter(plan, None)
        .expect("the loop is stable")
        .rms;
    assert!(
        des.rationale.iter().any(|c| c
            .quantity
            .starts_with("u jitter from the counts (gap plan)")),
        "the design reports it"
    );
    let s = setup(&m, &d, "rough_sine").expect("it sets up");
    let mut at = s.with_truth(&BTreeMap::new()).expect("nominal");
    let t = at.run_reference(1).expect("it runs");
    let window = 200;
    let mut residual = Vec::new();
    for (a, b) in [(0.3, 1.5), (1.9, 3.1), (3.5, 4.7)] {
        let idx: Vec<usize> = (0..t.t.len())
            .filter(|&i| t.t[i] >= a && t.t[i] < b)
            .collect();
        for chunk in idx.chunks_exact(window) {
            let t0 = t.t[chunk[0]];
            let v = nalgebra::DMatrix::from_fn(window, 4, |r, c| {
                ((t.t[chunk[r]] - t0) / 0.02).powi(c as i32)
            });
            let u = nalgebra::DVector::from_fn(window, |r, _| t.u[chunk[r]]);
            let fit = v
                .clone()
                .svd(true, true)
                .solve(&u, 1e-12)
                .expect("a least-squares cubic");
            residual.extend((u - v * fit).iter().copied());
        }
    }
    assert!(residual.len() > 30_000, "{} samples", residual.len());
    let mean = residual.iter().sum::<f64>() / residual.len() as f64;
    let rms =
        (residual.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / residual.len() as f64).sqrt();
    assert!(
        (rms / forecast - 1.0).abs() < 0.1,
        "forecast {forecast:e} N m, simulated {rms:e}"
    );
    // 2.2e-2 N m is 0.44 % of two_wheel's 5 N m: no warning. The azimuth drive's 1.35e-2 N m
    // is 1.35 % of its 1 N m, warned of at the servo's sensor with the encoder that, its
    // filter designed again, brings it under 1 %.
    let loud = |yaml: &str| sensor_warnings(yaml, "plan.yaml", "u jitters");
    assert_eq!(loud(MODEL), Vec::<String>::new());
    let w = loud(include_str!("../../tests/fixtures/azimuth_drive.yaml"));
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(w[0].starts_with("plan.yaml:32:"), "{}", w[0]);
    assert!(w[0].contains("1.35 % of the actuator's limit"), "{}", w[0]);
    assert!(w[0].contains("2^20 counts per revolution"), "{}", w[0]);
}

#[test]
fn a_turntable_written_afresh_meets_twenty_counts_at_nominal() {
    // tests/fixtures/turntable.yaml, a train not tuned for: at nominal it indexes within 4.1
    // table counts and tracks its sine within 0.1 (its stiff corner's index, 38.6 counts, is in
    // the README's "What does not work yet").
    let yaml = include_str!("../../tests/fixtures/turntable.yaml");
    let m = load_str(yaml, "turntable.yaml").expect("the model loads");
    let d = derive(&m).expect("it derives");
    for scenario in ["index", "wobble"] {
        let s = setup(&m, &d, scenario).expect("it sets up");
        let e = late_at(&s, &[]);
        assert!(e <= 20.0 * COUNT, "{scenario}: {:.1} counts", e / COUNT);
    }
}
