//! Declared backlash (`train.couplings[i].backlash`, docs/method.md 3.6): the dead zone's
//! describing function, the train's normal form at a share of a coupling's stiffness, the loop
//! with the filters checked there, and two_wheel read at its load tracked across its gap.

#[path = "common/two_wheel_box.rs"]
mod two_wheel_box;

use gearforge_core::control::{
    self, EstimatorDesign, backlash, coefficients_at, estimated_loop_radius, parameter_points,
};
use gearforge_core::model::{Model, load_str};
use gearforge_core::reduce::{NormalForm, derive};
use std::collections::BTreeMap;
use two_wheel_box::POINTS;

const TWO_WHEEL_ENCODER: &str = include_str!("../../models/two_wheel_encoder.yaml");

fn load(src: &str) -> (Model, NormalForm) {
    let m = load_str(src, "model.yaml").expect("the model loads");
    let nf = derive(&m).expect("the model derives").normal_form;
    (m, nf)
}

/// `src` without its coupling's `backlash` key (two_wheel_encoder declares 1e-4 m).
fn undeclared(src: &str) -> String {
    let out = src.replace(", backlash: 1.0e-4 }", " }");
    assert_ne!(out, src, "the model declares its backlash");
    out
}

#[test]
fn the_dead_zone_passes_its_closed_form_share_of_the_stiffness() {
    // At A = 2 w: 1 - (2 / pi) (asin(1/2) + (1/2) sqrt(3/4)) = 1 - (2 / pi) (pi / 6 + sqrt(3) / 4).
    let at_two =
        1.0 - (2.0 / std::f64::consts::PI) * (std::f64::consts::PI / 6.0 + 3f64.sqrt() / 4.0);
    assert!((backlash::dead_zone_share(2.0) - at_two).abs() < 1e-15);
    assert_eq!(backlash::dead_zone_share(1.0), 0.0);
    assert_eq!(backlash::dead_zone_share(0.5), 0.0);
    // Far beyond the gap: 1 - (4 / pi) w / A to first order.
    let a = 1.0e4;
    let far = 1.0 - 4.0 / (std::f64::consts::PI * a);
    assert!((backlash::dead_zone_share(a) - far).abs() < 1e-9);
    for share in [0.05, 0.1, 0.5, 0.9] {
        let a = backlash::amplitude_at_share(share);
        assert!(
            (backlash::dead_zone_share(a) - share).abs() < 1e-12,
            "{share}"
        );
    }
}

#[test]
fn the_trains_own_matrices_give_the_derived_normal_form_at_every_point() {
    // The numeric normal form of the linear part (C A^n in the rows C A^k) against the
    // symbolic one, at the nominal point and every corner.
    for src in [
        include_str!("../../models/two_wheel.yaml"),
        include_str!("../../models/three_body.yaml"),
        include_str!("../../models/conveyor4.yaml"),
    ] {
        let (m, nf) = load(src);
        let train = nf.train.as_ref().expect("a train");
        for point in parameter_points(&m) {
            let value = |s: &str| {
                point
                    .get(s)
                    .copied()
                    .or_else(|| m.parameters.get(s).map(|p| p.nominal()))
            };
            let params = gearforge_core::scenario::train_params(train, &value).expect("params");
            let plant = gearforge_core::sim::PhysicalTrain::new(params).expect("plant");
            let (f, g) = plant
                .normal_coefficients()
                .expect("the numeric normal form");
            let (fs, gs) = coefficients_at(&nf, &point).expect("the symbolic normal form");
            // Each f_k against the companion form's scale omega^(n-k), omega the modes' scale.
            let n = fs.len();
            let omega = fs
                .iter()
                .enumerate()
                .map(|(k, v)| v.abs().powf(1.0 / (n - k) as f64))
                .fold(0.0, f64::max);
            for (k, (a, b)) in f.iter().zip(&fs).enumerate() {
                assert!(
                    (a - b).abs() <= 1e-9 * omega.powi((n - k) as i32),
                    "{}: f[{k}] {a:e} against {b:e}",
                    m.name.value
                );
            }
            assert!(
                (g - gs).abs() <= 1e-9 * gs.abs(),
                "{}: g {g:e} against {gs:e}",
                m.name.value
            );
        }
    }
}

/// The largest spectral radius of `src`'s loop with its K-filters at the declared backlash's
/// points of `gap_src` (the same train with the backlash declared).
fn radius_at_gap(src: &str, gap_src: &str) -> f64 {
    let (m, nf) = load(src);
    let d = control::design(&m, &nf, None).expect("it designs");
    let Some(EstimatorDesign::KFilter(kf)) = &d.estimator else {
        panic!("K-filters expected");
    };
    let (gm, gnf) = load(gap_src);
    let gap = backlash::gap_points(&gm, &gnf, &parameter_points(&gm))
        .expect("the gap's points evaluate")
        .expect("backlash declared");
    assert_eq!(gap.couplings, vec![(0, 1.0e-4)]);
    assert_eq!(
        gap.coefficients.len(),
        5 * backlash::GAP_STIFFNESS_SHARES.len()
    );
    let (ef, eg) = d.start_coefficients();
    gap.coefficients
        .iter()
        .map(|(f, g)| {
            estimated_loop_radius(
                kf,
                &d.surface,
                d.beta / d.width,
                d.sample_time,
                f,
                *g,
                &ef,
                eg,
                700.0,
                (&[1.0], &[]),
                None,
            )
        })
        .fold(0.0, f64::max)
}

#[test]
fn declared_backlash_keeps_the_loop_with_the_filters_stable_where_the_gap_softens_the_mesh() {
    // The filters designed for the box alone lose the loop where the gap leaves a tenth of
    // the mesh's stiffness; those designed with the backlash declared keep it.
    let plain = undeclared(TWO_WHEEL_ENCODER);
    let without = radius_at_gap(&plain, TWO_WHEEL_ENCODER);
    let with = radius_at_gap(TWO_WHEEL_ENCODER, TWO_WHEEL_ENCODER);
    assert!(without > 1.0, "undeclared: {without}");
    assert!(with < 1.0, "declared: {with}");
    // The design says so.
    let (m, nf) = load(TWO_WHEEL_ENCODER);
    let d = control::design(&m, &nf, None).expect("it designs");
    let line = d
        .rationale
        .iter()
        .find(|c| c.quantity == "backlash")
        .expect("a backlash line");
    assert!(
        line.value.contains("coupling 0") && line.value.contains("10 %"),
        "{}",
        line.value
    );
    // `gearforge check` says it too.
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/two_wheel_encoder.yaml");
    let report = gearforge_core::Project::from_path(path)
        .expect("loads")
        .check()
        .expect("checks")
        .to_string();
    assert!(
        report.contains(&format!("  backlash: {}\n", line.value)),
        "{report}"
    );
}

/// `src` with a smooth 1 rad step and a 1 rad sine at every point of the box, each with the
/// README's 1e-4 m mesh backlash and 5 mN m of Coulomb friction on the motor.
fn rough_box(src: &str) -> String {
    let head = &src[..src.find("\nscenarios:").expect("scenarios")];
    let mut out = format!("{head}\nscenarios:\n");
    for (i, (c, delta)) in POINTS.iter().enumerate() {
        let truth = format!("truth: {{ c: {c}, delta: {delta} }}");
        let rough = "backlash: [{ coupling: 0, width: 1.0e-4 }]\n    coulomb: [{ body: wheel1, torque: 0.005 }]";
        out += &format!(
            "  step{i}:\n    duration: 3\n    step: 1.0e-5\n    reference: {{ kind: smooth_step, amplitude: 1, start: 0.1, rise_time: 0.5 }}\n    plant: physical\n    {truth}\n    {rough}\n  \
             sine{i}:\n    duration: 5\n    step: 1.0e-5\n    reference: {{ kind: sine, amplitude: 1, frequency: 2 }}\n    plant: physical\n    {truth}\n    {rough}\n"
        );
    }
    out
}

/// max |e| after settling of every scenario of `src` (`None` where it diverged).
fn max_errors(src: &str) -> BTreeMap<String, Option<f64>> {
    let m = load_str(src, "rough.yaml").expect("the model loads");
    let d = derive(&m).expect("the model derives");
    m.scenarios
        .keys()
        .map(|name| {
            let mut s = gearforge_core::scenario::setup(&m, &d, name).expect("it sets up");
            let t = s.run_reference(1).expect("it runs");
            let e = t.metrics.max_abs_e_after_settle;
            (
                name.clone(),
                (t.diverged_at.is_none() && e.is_finite()).then_some(e),
            )
        })
        .collect()
}

#[test]
fn two_wheel_read_at_its_load_tracks_across_its_declared_gap_at_every_corner() {
    // The gap at the load is 1e-4 m / r2 = 2e-3 rad either side. Declared, every run ends
    // within 1.3 (step) and 1.8 (sine) of it; undeclared, the filters' loop is lost at a
    // corner (the soft mesh) and holds a cycle of about 4.6 half gaps at nominal.
    let half_gap = 1.0e-4 / 0.05;
    let declared = max_errors(&rough_box(TWO_WHEEL_ENCODER));
    for (name, e) in &declared {
        let e = e.unwrap_or_else(|| panic!("{name} diverged"));
        let bound = if name.starts_with("step") { 1.3 } else { 1.8 } * half_gap;
        assert!(e <= bound, "{name}: {e:e} > {bound:e}");
    }
    let plain = max_errors(&rough_box(&undeclared(TWO_WHEEL_ENCODER)));
    let worst = plain
        .values()
        .map(|e| e.unwrap_or(f64::INFINITY))
        .fold(0.0, f64::max);
    assert!(worst > 0.1, "undeclared, the worst run ends {worst:e} off");
    let nominal = plain["step0"].expect("nominal step");
    assert!(
        nominal > 3.0 * half_gap,
        "undeclared nominal step {nominal:e}"
    );
}

#[test]
fn backlash_keys_are_checked_with_their_locations() {
    let bad = TWO_WHEEL_ENCODER.replace("backlash: 1.0e-4 }", "backlash: -1.0e-4 }");
    let e = load_str(&bad, "bad.yaml").expect_err("a negative gap is refused");
    let text = e.to_string();
    assert!(text.contains("train.couplings[0].backlash"), "{text}");
    let line = 1 + TWO_WHEEL_ENCODER[..TWO_WHEEL_ENCODER.find("backlash: 1.0e-4").expect("key")]
        .matches('\n')
        .count();
    assert!(text.contains(&format!("bad.yaml:{line}:")), "{text}");
    let rigid = include_str!("../../models/gearbox2.yaml");
    assert!(
        rigid.contains("kind: rigid_mesh"),
        "gearbox2 has a rigid stage"
    );
    let at = rigid.find("kind: rigid_mesh").expect("rigid mesh");
    let end = at + rigid[at..].find('}').expect("entry end");
    let with_gap = format!("{}, backlash: 1.0e-4{}", &rigid[..end], &rigid[end..]);
    let e = load_str(&with_gap, "rigid.yaml").expect_err("a rigid mesh has no gap to model");
    let text = e.to_string();
    assert!(
        text.contains(".backlash") && text.contains("rigid_mesh"),
        "{text}"
    );
    // Written back, the key survives.
    let m = load_str(TWO_WHEEL_ENCODER, "two_wheel_encoder.yaml").expect("loads");
    let again = load_str(&gearforge_core::model::to_yaml(&m), "again.yaml").expect("reloads");
    assert_eq!(m.plant, again.plant);
}

#[test]
fn a_motor_encoder_fed_through_its_zeros_is_warned_that_the_gap_is_not_checked() {
    let src = include_str!("../../models/two_wheel_motor_encoder.yaml");
    let with_gap = src.replace(
        "stiffness: \"c*cos(delta)^2\" }",
        "stiffness: \"c*cos(delta)^2\", backlash: 1.0e-5 }",
    );
    assert_ne!(with_gap, src);
    let (m, nf) = load(&with_gap);
    let w = key_warning(&control::design(&m, &nf, None).expect("it designs"));
    assert!(w.contains("zeros") && w.contains("limit cycle"), "{w}");
}

/// two_wheel_encoder with a second 2^17-count encoder on the motor and the estimates held.
fn with_motor_encoder() -> String {
    TWO_WHEEL_ENCODER
        .replace(
            "  - { body: wheel2, kind: encoder, counts_per_rev: 131072 }\n",
            "  - { body: wheel2, kind: encoder, counts_per_rev: 131072 }\n  - { body: wheel1, kind: encoder, counts_per_rev: 131072 }\n",
        )
        .replace(
            "  actuator_limit: 5.0                       # N m, motor peak torque\n",
            "  actuator_limit: 5.0                       # N m, motor peak torque\n  adaptation: { hold: true }\n",
        )
}

#[test]
fn a_motor_encoder_beside_the_load_encoder_is_checked_at_the_gap_too() {
    // two_wheel_encoder with a second 2^17-count encoder on the motor and the estimates held:
    // the Kalman filter of both readings, searched over the gap's points with the motor
    // reading's true map there. Undeclared, this train's backlash step ended 0.107 rad off;
    // declared, every run of the box ends within 1.3 (step) and 2.2 (sine) half gaps.
    let src = with_motor_encoder();
    assert!(src.contains("body: wheel1, kind: encoder") && src.contains("hold: true"));
    let (m, nf) = load(&src);
    let gap = backlash::gap_points(&m, &nf, &parameter_points(&m))
        .expect("the gap's points evaluate")
        .expect("backlash declared");
    assert_eq!(gap.second_maps.len(), gap.coefficients.len());
    let d = control::design(&m, &nf, None).expect("it designs");
    assert_eq!(d.inputs(), 2);
    assert!(d.rationale.iter().any(|c| c.quantity == "backlash"));
    // The one warning at the gap is the rattle's forecast (the law does not know the gap).
    let w = key_warning(&d);
    assert!(
        w.contains("forecasts") && w.contains("second encoder"),
        "{w}"
    );
    let half_gap = 1.0e-4 / 0.05;
    for (name, e) in max_errors(&rough_box(&src)) {
        let e = e.unwrap_or_else(|| panic!("{name} diverged"));
        let bound = if name.starts_with("step") { 1.3 } else { 2.2 } * half_gap;
        assert!(e <= bound, "{name}: {e:e} > {bound:e}");
    }
}

#[test]
fn a_turret_through_its_ring_gear_tracks_with_its_backlash_declared_and_is_lost_without() {
    // A servo and pinion into an 8:1 ring gear with 5 arcmin of backlash (8.7e-5 m either side
    // of the line of action, 7.3e-4 rad at the turret), a 20-bit turret encoder, the payload
    // and the mesh stiffness unknown. Declared, every scenario ends within 2e-4 rad (33 counts,
    // 0.28 of the half gap; measured 1.0-1.4e-4, a 62 Hz cycle of about 16 counts); undeclared,
    // the filters' loop saturates the motor and every scenario is lost (1.5 rad on the slews).
    let src = include_str!("../../tests/fixtures/turret_ring_gear.yaml");
    let declared = max_errors(src);
    assert_eq!(declared.len(), 4);
    for (name, e) in &declared {
        let e = e.unwrap_or_else(|| panic!("{name} diverged"));
        assert!(e <= 2.0e-4, "{name}: {e:e}");
    }
    let plain = max_errors(&src.replace(", backlash: 8.7e-5 }", " }"));
    for (name, e) in &plain {
        assert!(e.is_none_or(|e| e > 0.1), "{name} undeclared: {e:?}");
    }
}

#[test]
fn the_observer_is_warned_that_its_loop_is_not_checked_at_the_gap() {
    let src = TWO_WHEEL_ENCODER.replace(
        "  actuator_limit: 5.0                       # N m, motor peak torque\n",
        "  actuator_limit: 5.0                       # N m, motor peak torque\n  estimator: { kind: observer }\n",
    );
    assert!(src.contains("kind: observer"));
    let (m, nf) = load(&src);
    let d = control::design(&m, &nf, None).expect("it designs");
    assert!(d.rationale.iter().all(|c| c.quantity != "backlash"));
    let w = key_warning(&d);
    assert!(w.contains("observer"), "{w}");
}

/// The design's warning at the mesh's `backlash` key.
fn key_warning(d: &control::Design) -> String {
    d.warnings
        .iter()
        .map(|w| w.to_string())
        .find(|w| w.contains("train.couplings[0].backlash"))
        .expect("a warning at the key")
}

#[test]
fn the_narrowed_box_the_refusal_names_is_checked_at_its_own_gap_points_and_designs() {
    // A camera tilt (tests/fixtures/camera_tilt.yaml): with its 7e-6 m backlash declared, no
    // filter keeps the loop stable at the light, soft corner at a tenth of the mesh's
    // stiffness (in simulation the undeclared design holds a 23 Hz cycle there). The refusal
    // names a narrower box; that box's own gap points are what it was checked at, so the
    // model with those ranges designs, with the backlash line.
    let src = include_str!("../../tests/fixtures/camera_tilt.yaml");
    let (m, nf) = load(src);
    let why = control::design(&m, &nf, None)
        .expect_err("refused over the full box")
        .to_string();
    let hint = why
        .split("narrow the parameter ranges: at ")
        .nth(1)
        .unwrap_or_else(|| panic!("a narrowed box in: {why}"));
    // "25 % of their width about nominal (J2 in [a, b], c in [a, b]) both loops pass"
    let range = |name: &str| -> (String, String) {
        let rest = hint
            .split(&format!("{name} in ["))
            .nth(1)
            .unwrap_or_else(|| panic!("{name} in {hint}"));
        let (lo, rest) = rest.split_once(", ").expect("lo, hi");
        let hi = rest.split(']').next().expect("hi");
        (lo.to_owned(), hi.to_owned())
    };
    let (j_lo, j_hi) = range("J2");
    let (c_lo, c_hi) = range("c");
    let narrowed = src
        .replace(
            "range: [1.5e-3, 3.0e-3]",
            &format!("range: [{j_lo}, {j_hi}]"),
        )
        .replace("range: [1.5e5, 2.5e5]", &format!("range: [{c_lo}, {c_hi}]"));
    assert_ne!(narrowed, src);
    let (m, nf) = load(&narrowed);
    let d = control::design(&m, &nf, None).expect("the named box designs");
    let line = d
        .rationale
        .iter()
        .find(|c| c.quantity == "backlash")
        .unwrap_or_else(|| panic!("a backlash line: {:?}", d.warnings));
    assert!(
        line.value
            .contains("stable with its stiffness at 50, 20, 10 %"),
        "{}",
        line.value
    );
}

#[test]
fn the_designs_forecast_of_the_rattle_is_the_cycle_the_simulation_holds() {
    // The describing function's cycle (the loop with the filters, linear, at the share of the
    // stiffness where it turns unstable) against the nonlinear run through the gap at nominal:
    // the verdict's cycle in u, and the error's swing about its mean after settling.
    let turret = include_str!("../../tests/fixtures/turret_ring_gear.yaml");
    let two_encoders = with_motor_encoder();
    for (src, name) in [
        (TWO_WHEEL_ENCODER, "rough_step"),
        (&two_encoders[..], "rough_step"),
        (turret, "slew"),
    ] {
        let (m, nf) = load(src);
        let d = control::design(&m, &nf, None).expect("it designs");
        let r = d.rattle.clone().expect("a forecast rattle");
        let w = key_warning(&d);
        assert!(w.contains("limit cycle") && w.contains("forecasts"), "{w}");
        let derived = derive(&m).expect("the model derives");
        let mut s = gearforge_core::scenario::setup(&m, &derived, name).expect("it sets up");
        let t = s.run_reference(1).expect("it runs");
        let c = gearforge_core::scenario::limit_cycle(s.cfg.settle_time, &t).expect("a cycle");
        let i0 = t.t.partition_point(|v| *v < s.cfg.settle_time);
        let (lo, hi) = t.e[i0..]
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(*v), b.max(*v))
            });
        let swing = 0.5 * (hi - lo);
        let u = r.input.expect("the loop holds u");
        assert!(
            (r.frequency / c.frequency - 1.0).abs() < 0.1,
            "{name}: {r:?} {c:?}"
        );
        assert!(
            (r.output / swing - 1.0).abs() < 0.3,
            "{name}: {r:?} swing {swing:e}"
        );
        assert!((u / c.amplitude - 1.0).abs() < 0.3, "{name}: {r:?} {c:?}");
        // The share is below those the design checks, where the loop is stable.
        assert!(r.share < 0.1 && r.deflection > 1.0, "{r:?}");
    }
    // Where the load coasts across its gap between short knocks (the indexing table: light
    // motor, heavy table), the swing of y is still the forecast's, but the motion is no longer
    // the sinusoid the describing function assumes: the coasting takes about as long again as
    // the mode's half period, and the forecast's frequency is about twice the run's.
    let table = include_str!("../../tests/fixtures/index_table.yaml");
    let (m, nf) = load(table);
    let d = control::design(&m, &nf, None).expect("it designs");
    let r = d.rattle.clone().expect("a forecast rattle");
    let derived = derive(&m).expect("the model derives");
    let mut s = gearforge_core::scenario::setup(&m, &derived, "index_rough").expect("it sets up");
    let t = s.run_reference(1).expect("it runs");
    let c = gearforge_core::scenario::limit_cycle(s.cfg.settle_time, &t).expect("a cycle");
    assert_eq!(
        c.seen_in,
        gearforge_core::scenario::CycleSignal::Error,
        "{c:?}"
    );
    assert!((r.output / c.output - 1.0).abs() < 0.3, "{r:?} {c:?}");
    let ratio = r.frequency / c.frequency;
    assert!((1.5..2.5).contains(&ratio), "{r:?} {c:?}");
}

#[test]
fn the_forecast_over_the_box_spans_the_rattles_at_its_corners() {
    // The forecast at every corner of the box against the run there: two_wheel_encoder's step
    // through its gap, and the indexing table with `switching.margin: 10` (which keeps its light
    // corners: with the default 3 a knock throws them out of the layer, README). The margin
    // leaves the loop inside the layer as it was (beta / phi = 1 / (2 Ts) either way), so the
    // forecast is the table's own. Every run's swing of y lies in the forecast's range, widened
    // by 30 %, and the largest forecast is the largest run's within 30 %.
    let table = include_str!("../../tests/fixtures/index_table.yaml").replace(
        "  actuator_limit: 1.3 ",
        "  switching: { margin: 10 }\n  actuator_limit: 1.3 ",
    );
    assert!(table.contains("margin: 10"));
    for (src, name) in [
        (TWO_WHEEL_ENCODER, "rough_step"),
        (&table[..], "index_rough"),
    ] {
        let (m, nf) = load(src);
        let d = control::design(&m, &nf, None).expect("it designs");
        let spread = d
            .rattle
            .as_ref()
            .and_then(|r| r.spread.clone())
            .expect("a forecast over the box");
        let points = parameter_points(&m);
        assert_eq!(
            (spread.forecast, spread.points),
            (points.len(), points.len())
        );
        let derived = derive(&m).expect("the model derives");
        let s = gearforge_core::scenario::setup(&m, &derived, name).expect("it sets up");
        let mut largest: f64 = 0.0;
        for p in &points {
            let mut at = s.with_truth(p).expect("the corner sets up");
            let t = at.run_reference(1).expect("it runs");
            let i0 = t.t.partition_point(|v| *v < at.cfg.settle_time);
            let (lo, hi) = t.e[i0..]
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                    (a.min(*v), b.max(*v))
                });
            let swing = 0.5 * (hi - lo);
            largest = largest.max(swing);
            assert!(
                swing > 0.7 * spread.output.0 && swing < 1.3 * spread.output.1,
                "{name} at {p:?}: swing {swing:e}, forecast {spread:?}"
            );
        }
        assert!(
            (spread.output.1 / largest - 1.0).abs() < 0.3,
            "{name}: largest {largest:e}, forecast {spread:?}"
        );
    }
}
