//! The generated C f32 K-filters in closed loop: two_wheel from one 2^17-count load encoder,
//! the f32 step (what a single-precision FPU such as the Cortex-M4F's runs) on the physical
//! train at the nominal point and at every corner of the parameter box, within 20 counts after
//! settling, as the f64 reference is. And a model whose sensor an f32 reading cannot resolve
//! is refused in f32 with the reason.

use gearforge::codegen::{self, Precision};
use gearforge::core::model::load_str;
use gearforge::core::reduce::derive;
use gearforge::core::scenario::setup;
use gearforge::sil::CLibrary;

const COUNTS: f64 = 131_072.0;

#[path = "../core/tests/common/two_wheel_box.rs"]
mod two_wheel_box;

/// The shipped model `name`.
fn shipped(name: &str) -> gearforge::core::Project {
    let path = format!("{}/models/{name}.yaml", env!("CARGO_MANIFEST_DIR"));
    gearforge::core::Project::from_path(std::path::Path::new(&path)).expect("load")
}

#[test]
fn the_f32_k_filters_track_within_twenty_counts_over_the_box() {
    let src = include_str!("../models/two_wheel_encoder.yaml");
    let head = &src[..src.find("scenarios:").expect("scenarios")];
    let scenarios = format!("scenarios:\n{}", two_wheel_box::scenarios());
    let m = load_str(&format!("{head}{scenarios}"), "enc.yaml").expect("model");
    let d = derive(&m).expect("derivation");
    let count = std::f64::consts::TAU / COUNTS;
    let mut lib = None;
    for name in m.scenarios.keys() {
        let mut s = setup(&m, &d, name).expect("setup");
        assert_eq!(
            codegen::precisions(&s.design),
            &[Precision::F64, Precision::F32],
            "{name}"
        );
        let lib = lib.get_or_insert_with(|| {
            CLibrary::build(&s.design, Precision::F32, &[]).expect("build the f32 C")
        });
        let mut c = lib.controller();
        let t = s.run(&mut c, 100).expect("run");
        let reference = s.run_reference(100).expect("reference");
        assert!(t.diverged_at.is_none(), "{name}");
        let (late, late_ref) = (
            t.metrics.max_abs_e_after_settle,
            reference.metrics.max_abs_e_after_settle,
        );
        // Measured, f32 (f64 reference), the held filter of the declared backlash: sines
        // 0.19 .. 0.21 counts (the same), steps 0.85 .. 0.92 (the same).
        assert!(
            late <= 20.0 * count,
            "{name}: f32 |e| after settling {late:e} rad = {:.1} counts (f64 {:.1})",
            late / count,
            late_ref / count
        );
        assert!(t.metrics.max_abs_u <= 5.0, "{name}");
    }
}

#[test]
fn a_sensor_finer_than_an_f32_position_is_generated_in_f64_only_with_the_reason() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/models");
    let load = |model: &str| {
        gearforge::core::Project::from_path(std::path::Path::new(&format!("{root}/{model}.yaml")))
            .expect("load")
    };
    // A 2^24-count encoder's step is 0.79 f32 steps of a position within a revolution.
    let p = load("vcm2012_output");
    let d = p.design().expect("design");
    assert_eq!(codegen::precisions(d), &[Precision::F64]);
    let why = codegen::f32_refusal(d).expect("a reason");
    assert!(
        why.contains("f32 steps of a reading within the default travel, 2 pi"),
        "{why}"
    );
    // The order-6 train with a lightly damped filter pair (damping 5e-4) holds in f32 in the
    // modal realisation.
    let p = load("three_body_encoder");
    let d = p.design().expect("design");
    assert_eq!(codegen::precisions(d), &[Precision::F64, Precision::F32]);
}

/// `verify` holds an estimator's f32 replay to what half a sensor step of error (noise or an
/// offset) does to the reference: within twice that it passes, beyond it fails; a full-state
/// design has no such scale (its measurement is the exact state) and keeps the fixed bounds.
#[test]
fn the_f32_replay_of_an_estimator_is_held_to_the_sensors_noise() {
    use gearforge::verify;
    let project = shipped("two_wheel_encoder");
    let mut setup = project.scenario("sine").expect("setup");
    verify::truncate(&mut setup, 20_000);
    let (rec, _) = verify::record(&mut setup).expect("run");
    let sensor = verify::sensor_scale(&setup.design, &rec).expect("an encoder's scale");
    // Measured on the whole scenario: u 7.5e-2 of max|u|, the estimate 1.3e-3.
    assert!(sensor.u > 1e-3 && sensor.u < 1.0, "{sensor:?}");
    let lib = CLibrary::build(&setup.design, Precision::F32, &[]).expect("build");
    let mut c = lib.controller();
    let mut out = verify::replay(&mut c, &rec, &|c: &gearforge::sil::CController| c.faults());
    let d = verify::compare(&out, &rec.out);
    let fails = verify::check_f32(&setup.design, &rec, &out, &d, false, Some(&sensor));
    assert!(fails.is_empty(), "{fails:?}");
    // u moved at one sample by three times the noise's deviation fails.
    let max_u = rec.out.u.iter().fold(0.0f64, |m, u| m.max(u.abs()));
    let k = rec.len() / 2;
    out.u[k] = rec.out.u[k] + 3.0 * verify::SENSOR_NOISE_MARGIN.max(1.0) * sensor.u * max_u;
    let d = verify::compare(&out, &rec.out);
    let fails = verify::check_f32(&setup.design, &rec, &out, &d, false, Some(&sensor));
    assert!(
        fails.iter().any(|f| f.contains("half a sensor step")),
        "{fails:?}"
    );
    // The full-state law: no sensor, no scale.
    let full = shipped("two_wheel");
    let mut setup = full.scenario("sine").expect("setup");
    verify::truncate(&mut setup, 2_000);
    let (rec, _) = verify::record(&mut setup).expect("run");
    assert!(verify::sensor_scale(&setup.design, &rec).is_none());
}

/// A conveyor read at its drive drum (order 6, the reading through a damped lag and the belt's
/// damped pair, the estimates held): the f32 step, replayed on the reference's inputs, stays
/// within the fixed bound of 1e-2 of max |u|, and in closed loop tracks as the f64 reference
/// does. In the modal realisation the replay moved by 12 times max |u| and the f32 loop ended
/// 100 times further off than the reference (5.1e-4 rad against 4.5e-6, after settling).
#[test]
fn a_held_order_six_estimator_behind_a_reading_filter_holds_in_f32() {
    use gearforge::verify;
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/conveyor_drum_encoder.yaml"
    );
    let project = gearforge::core::Project::from_path(std::path::Path::new(path)).expect("load");
    let d = project.design().expect("design");
    match &d.estimator {
        Some(gearforge::core::control::EstimatorDesign::KFilter(kf)) => {
            assert!(kf.held.is_some(), "the design holds the estimates")
        }
        other => panic!("a K-filter expected, got {other:?}"),
    }
    let lib = CLibrary::build(d, Precision::F32, &[]).expect("build the f32 C");
    for name in ["start", "rough_index"] {
        let mut setup = project.scenario(name).expect("setup");
        let (rec, reference) = verify::record(&mut setup).expect("run");
        let mut c = lib.controller();
        let out = verify::replay(&mut c, &rec, &|c: &gearforge::sil::CController| c.faults());
        let dev = verify::compare(&out, &rec.out);
        // Measured: 4.6e-3 (start), 4.0e-4 (rough_index).
        assert!(dev.u <= verify::F32_U_TOLERANCE, "{name}: u {:e}", dev.u);
        let mut c = lib.controller();
        let t = setup.run(&mut c, 100).expect("f32 closed loop");
        let (late, late_ref) = (
            t.metrics.max_abs_e_after_settle,
            reference.metrics.max_abs_e_after_settle,
        );
        // Measured: 5.1e-6 against 4.7e-6 (start), 2.0e-5 against 2.0e-5 (rough_index).
        assert!(
            t.diverged_at.is_none() && late <= 1.5 * late_ref,
            "{name}: f32 {late:e}, f64 {late_ref:e}"
        );
    }
}

/// The conveyor read at its tail drum (order 6) with adapting estimates: the modal K-filters'
/// f32 replay is far off (measured 14 times max |u| on `start`) and `verify` says why and
/// names `controller.adaptation.hold`; held, the f32 replay is within the fixed bound and the
/// f32 loop tracks as the f64 reference.
#[test]
fn adapting_k_filters_that_f32_cannot_carry_are_named_and_holding_them_carries() {
    use gearforge::verify;
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/conveyor_tail_encoder.yaml"
    ))
    .expect("fixture");
    let held = text.replace(
        "  actuator_limit: 12.0",
        "  adaptation: { hold: true }\n  actuator_limit: 12.0",
    );
    assert_ne!(held, text);
    let mut replays = Vec::new();
    for (name, text) in [("adapting.yaml", &text), ("held.yaml", &held)] {
        let project = gearforge::core::Project::from_bytes(text.as_bytes(), name).expect("load");
        let d = project.design().expect("design");
        assert_eq!(d.held_filter().is_some(), name == "held.yaml", "{name}");
        let mut setup = project.scenario("start").expect("setup");
        let (rec, reference) = verify::record(&mut setup).expect("run");
        let lib = CLibrary::build(d, Precision::F32, &[]).expect("build the f32 C");
        let mut c = lib.controller();
        let out = verify::replay(&mut c, &rec, &|c: &gearforge::sil::CController| c.faults());
        let dev = verify::compare(&out, &rec.out);
        let sensor = verify::sensor_scale(d, &rec);
        let fails = verify::check_f32(d, &rec, &out, &dev, false, sensor.as_ref());
        let mut c = lib.controller();
        let t = setup.run(&mut c, 100).expect("f32 closed loop");
        replays.push((
            dev.u,
            fails,
            t.metrics.max_abs_e_after_settle,
            reference.metrics.max_abs_e_after_settle,
        ));
    }
    let (adapting, held) = (&replays[0], &replays[1]);
    assert!(adapting.0 > 1.0, "{:e}", adapting.0);
    assert!(
        adapting
            .1
            .iter()
            .any(|f| f.contains("controller.adaptation.hold: true")),
        "{:?}",
        adapting.1
    );
    // Measured 2.6e-3 of max |u|; the f32 loop 2.79e-5 rad after settling against 2.84e-5
    // (adapting, f32: 1.4e-2).
    assert!(
        held.0 <= verify::F32_U_TOLERANCE && held.1.is_empty(),
        "{held:?}"
    );
    assert!(held.2 <= 1.5 * held.3, "{held:?}");
}
