//! Moving the readings' frame (`rebase`): firmware that counts turns hands the controller its
//! angles less an origin it moves now and then, so that f32 resolves them however far the drive
//! has turned. The law of a train that turns freely is the same in any frame: the reference
//! controller replayed in a moved frame gives the same u to rounding, the generated C (host and
//! replay driver) is the reference bit for bit with the shifts, a grounded train is refused,
//! and the f32 loop 1e5 rad from zero tracks as close as at zero with the shifts and loses two
//! orders of magnitude without them.

mod common;

use common::{Loaded, load, models, reframed, root};
use gearforge::codegen::Precision;
use gearforge::core::control::ReferenceController;
use gearforge::core::model::load_str;
use gearforge::core::scenario;
use gearforge::sil::CLibrary;
use gearforge::verify::{self, Recording};

/// The first scenario of `l`, recorded with the reference over at most `samples` samples.
fn recorded(l: &Loaded, samples: usize) -> Recording {
    let name = l
        .model
        .scenarios
        .keys()
        .next()
        .cloned()
        .expect("a scenario");
    let mut setup = l.setup(&name);
    verify::truncate(&mut setup, samples);
    verify::record(&mut setup).expect("run").0
}

/// The shipped models whose frame may move (sensors on a train that turns freely).
fn movable() -> Vec<Loaded> {
    let all: Vec<Loaded> = models()
        .into_iter()
        .filter(|l| l.design.rebase_refusal().is_none())
        .collect();
    let names: Vec<&str> = all.iter().map(Loaded::name).collect();
    // The K-filters (held and modal), the reading's filter of a zero, and two encoders.
    for must in [
        "two_wheel_encoder",
        "vcm2012_output",
        "robot_joint_encoder",
        "three_body_encoders",
    ] {
        assert!(
            names.contains(&must),
            "{must} can move its frame: {names:?}"
        );
    }
    all
}

#[test]
fn the_law_is_the_same_in_a_moved_frame() {
    for l in movable() {
        let rec = recorded(&l, 6000);
        let moved = reframed(&rec, 700, 0.731);
        assert_eq!(
            moved.rebases.len(),
            rec.rebases.len() + (rec.len() - 1) / 700,
            "{}",
            l.name()
        );
        let mut reference = ReferenceController::new(l.design.clone());
        let got = verify::replay(&mut reference, &moved, &|c| c.faults());
        let d = verify::compare(&got, &rec.out);
        // The same u, s and estimates to rounding (the readings less the origin round
        // differently, by units of 1e-16 rad, which the law's gains and the loop's history
        // carry to at most 7e-11 of max |u| on the shipped trains).
        assert!(
            d.u < 1e-9 && d.s < 1e-9 && d.estimates < 1e-9 && d.fault_mismatches == 0,
            "{}: {d:?}",
            l.name()
        );
        // The frame shift matters: without telling the controller, the moved readings are a
        // jump of the output.
        let mut untold = moved.clone();
        untold.rebases.clear();
        let mut reference = ReferenceController::new(l.design.clone());
        let lost = verify::compare(
            &verify::replay(&mut reference, &untold, &|c| c.faults()),
            &rec.out,
        );
        assert!(lost.u > 1e-3, "{}: {lost:?}", l.name());
    }
}

#[test]
fn the_generated_c_moves_its_frame_bit_for_bit() {
    for l in movable() {
        let rec = recorded(&l, 3000);
        let moved = reframed(&rec, 400, -2.25);
        let mut reference = ReferenceController::new(l.design.clone());
        let want = verify::replay(&mut reference, &moved, &|c| c.faults());
        let lib = CLibrary::build(&l.design, Precision::F64, &[]).expect("build");
        let mut c = lib.controller();
        let got = verify::replay(&mut c, &moved, &|c: &gearforge::sil::CController| {
            c.faults()
        });
        let d = verify::compare(&got, &want);
        assert_eq!(d.bit_mismatches, 0, "{} (loaded): {d:?}", l.name());
        // The replay driver reads the shifts from its input file.
        let got =
            gearforge::sil::run_driver(&l.design, Precision::F64, &moved, &[]).expect("driver");
        let d = verify::compare(&got, &want);
        assert_eq!(d.bit_mismatches, 0, "{} (driver): {d:?}", l.name());
    }
}

/// two_wheel_encoder.yaml with `extra` scenarios added.
fn two_wheel_encoder_with(extra: &str) -> gearforge::core::model::Model {
    let text = std::fs::read_to_string(root().join("models/two_wheel_encoder.yaml"))
        .expect("the model ships");
    load_str(&format!("{text}{extra}"), "two_wheel_encoder.yaml").expect("valid")
}

/// The sine of two_wheel_encoder.yaml 1e5 rad from zero (the motor 2.5 times as far), with
/// `rebase` added to the scenario.
fn far(rebase: &str) -> String {
    format!(
        "  far:\n    duration: 2\n    reference: {{ kind: expression, expr: \"100000 + \
         sin(2*t)\" }}\n    initial_state: [250000, 100000, 0, 0]\n    plant: physical\n{rebase}"
    )
}

/// What `verify` says of the generated f32 C replaying `rec` (empty: it passes).
fn f32_replay_failures(design: &gearforge::core::control::Design, rec: &Recording) -> Vec<String> {
    let lib = CLibrary::build(design, Precision::F32, &[]).expect("build");
    let got = verify::replay(
        &mut lib.controller(),
        rec,
        &|c: &gearforge::sil::CController| c.faults(),
    );
    verify::check_f32(
        design,
        rec,
        &got,
        &verify::compare(&got, &rec.out),
        false,
        verify::sensor_scale(design, rec).as_ref(),
    )
}

#[test]
fn f32_far_from_zero_tracks_with_the_moving_frame_only() {
    let model = two_wheel_encoder_with(&far(""));
    let moving = two_wheel_encoder_with(&far("    rebase_every: 6.283185307179586\n"));
    let run = |model: &gearforge::core::model::Model, precision| {
        let d = gearforge::core::reduce::derive(model).expect("derive");
        let design = gearforge::core::control::design(model, &d.normal_form, None).expect("design");
        let mut setup = scenario::setup(model, &d, "far").expect("setup");
        setup.design = design.clone();
        let trace = match precision {
            Some(p) => {
                let lib = CLibrary::build(&design, p, &[]).expect("build");
                setup.run(&mut lib.controller(), 1000).expect("run")
            }
            None => setup
                .run(&mut ReferenceController::new(design), 1000)
                .expect("run"),
        };
        trace.metrics.max_abs_e_after_settle
    };
    let f64_ref = run(&model, None);
    let f32_fixed = run(&model, Some(Precision::F32));
    let f32_moving = run(&moving, Some(Precision::F32));
    // The reference at 1e5 rad tracks as at zero (a few counts of 4.8e-5 rad would be 1e-4).
    assert!(f64_ref < 1e-5, "f64: {f64_ref:e}");
    // f32 steps are 7.8e-3 rad at 1e5 rad: the fixed frame loses the loop's precision...
    assert!(
        f32_fixed > 100.0 * f64_ref,
        "f32, fixed frame: {f32_fixed:e}"
    );
    // ...and the moving frame keeps the angles within a turn, where f32 resolves the encoder.
    assert!(
        f32_moving < 2.0 * f64_ref,
        "f32, moving frame: {f32_moving:e} vs {f64_ref:e}"
    );
    // verify fails the fixed frame's f32 replay and names the remedy.
    let d = gearforge::core::reduce::derive(&model).expect("derive");
    let mut setup = scenario::setup(&model, &d, "far").expect("setup");
    let (rec, _) = verify::record(&mut setup).expect("run");
    let fails = f32_replay_failures(&setup.design, &rec);
    assert!(
        fails.iter().any(|f| f.contains("reach 1.000e5 rad")
            && f.contains("`two_wheel_encoder_rebase`; `rebase_every`")),
        "{fails:?}"
    );
    // The frame moves: the run's readings are a turn from their origin at most.
    let d = gearforge::core::reduce::derive(&moving).expect("derive");
    let mut setup = scenario::setup(&moving, &d, "far").expect("setup");
    let (rec, trace) = verify::record(&mut setup).expect("run");
    assert!(!rec.rebases.is_empty());
    assert!(rec.x.iter().all(|y| y.abs() <= 2.0 * std::f64::consts::PI));
    let fails = f32_replay_failures(&setup.design, &rec);
    assert!(fails.is_empty(), "{fails:?}");
    // The trace and the estimator's error stay absolute.
    assert!(trace.y.iter().all(|y| (y - 1e5).abs() < 2.0));
    let est = &trace.state_error[0];
    let worst = est[est.len() / 2..]
        .iter()
        .fold(0.0_f64, |a, v| a.max(v.abs()));
    assert!(worst < 1e-4, "estimator error of y: {worst:e}");
}

#[test]
fn a_frame_that_cannot_move_is_refused_at_its_key() {
    // Without sensors the firmware hands over the state: nothing to move.
    let vcm = std::fs::read_to_string(root().join("models/vcm2012.yaml")).expect("ships");
    let first = vcm.find("\n    duration:").expect("a scenario");
    let text = format!("{}\n    rebase_every: 6.28{}", &vcm[..first], &vcm[first..]);
    let e = load_str(&text, "vcm2012.yaml").expect_err("refused");
    let shown = e.to_string();
    assert!(
        shown.contains("rebase_every") && shown.contains("needs `sensors:`"),
        "{shown}"
    );
    // Not a positive angle.
    let model =
        std::fs::read_to_string(root().join("models/two_wheel_encoder.yaml")).expect("ships");
    let e = load_str(
        &format!("{model}{}", far("    rebase_every: -1\n")),
        "two_wheel_encoder.yaml",
    )
    .expect_err("refused");
    assert!(e.to_string().contains("moves by a positive step"), "{e}");
    // A spring to ground: the law depends on the absolute angle, and the generated code has no
    // rebase.
    let out = std::fs::read_to_string(root().join("models/vcm2012_output.yaml")).expect("ships");
    let grounded = out.replacen("theta_f: [\"0\", tf2", "theta_f: [\"-1\", tf2", 1);
    assert_ne!(grounded, out);
    let first = grounded.find("\n    duration:").expect("a scenario");
    let text = format!(
        "{}\n    rebase_every: 6.28{}",
        &grounded[..first],
        &grounded[first..]
    );
    let model = load_str(&text, "vcm2012_output.yaml").expect("valid");
    let d = gearforge::core::reduce::derive(&model).expect("derive");
    let design = gearforge::core::control::design(&model, &d.normal_form, None).expect("design");
    assert!(
        design
            .rebase_refusal()
            .is_some_and(|why| why.contains("y term")),
        "{:?}",
        design.rebase_refusal()
    );
    let name = model.scenarios.keys().next().cloned().expect("a scenario");
    let e = scenario::setup(&model, &d, &name).expect_err("refused");
    assert!(
        e.to_string().contains("rebase_every") || format!("{:?}", e).contains("rebase_every"),
        "{e}"
    );
    let files = gearforge::codegen::generate(
        &design,
        &gearforge::codegen::backend::C,
        Precision::F64,
        &gearforge::codegen::Provenance::new("0", "vcm2012_output.yaml", b""),
    )
    .expect("generated");
    assert!(files.iter().all(|f| !f.contents.contains("_rebase")));
    let mut c = ReferenceController::new(design);
    assert!(c.rebase(&[1.0]).is_err());
    // `check` refuses the key there, located, and says which frames may move: the grounded
    // train's is fixed, the free train's may move.
    let e = gearforge::core::Project::from_bytes(text.as_bytes(), "grounded.yaml")
        .expect("load")
        .check()
        .expect_err("refused");
    let shown = format!("{e:?}");
    assert!(
        shown.contains("key: \"scenarios.paper.rebase_every\"") && shown.contains("line: "),
        "{shown}"
    );
    let grounded_check = gearforge::core::Project::from_bytes(grounded.as_bytes(), "grounded.yaml")
        .expect("load")
        .check()
        .expect("check");
    let measured = |r: &gearforge::CheckReport| {
        r.controller
            .as_ref()
            .and_then(|c| c.measured.clone())
            .unwrap_or_default()
    };
    assert!(
        measured(&grounded_check).contains("the readings' frame is fixed"),
        "{}",
        measured(&grounded_check)
    );
    let free_check =
        gearforge::core::Project::from_path(root().join("models/two_wheel_encoder.yaml"))
            .expect("load")
            .check()
            .expect("check");
    assert!(measured(&free_check).contains("frame may move (`two_wheel_encoder_rebase`"));
    // A free train refuses a shift of the wrong length.
    let l = load(&root().join("models/two_wheel_encoder.yaml"));
    let mut c = ReferenceController::new(l.design.clone());
    assert!(c.rebase(&[1.0, 2.0]).is_err());
    assert!(c.rebase(&[f64::NAN]).is_err());
    assert!(c.rebase(&[1.0]).is_ok());
}

#[test]
fn verify_names_the_moving_frame_where_the_f32_loop_is_lost_far_from_zero() {
    // tests/fixtures/filler.yaml, a rotary filler's turret 36,000 rad on: handed over as they
    // are, the f32 loop is lost (its replay bounds nothing here: half a count of error already
    // moves this controller's u by more than max |u|), and the failure names the remedy; with
    // the moving frame f32 tracks as f64 does.
    let project = gearforge::core::Project::from_path(root().join("tests/fixtures/filler.yaml"))
        .expect("load");
    let fixed = verify::verify(&project, Some("after_shift_fixed")).expect("verify");
    let f = fixed.failures();
    assert!(
        f.iter()
            .any(|f| f.contains("the C f32 closed loop: tracking lost")
                && f.contains("reach 3.601e4 rad")
                && f.contains("`filler_rebase`")),
        "{f:?}"
    );
    let moving = verify::verify(&project, Some("after_shift")).expect("verify");
    assert!(moving.passed(), "{:?}", moving.failures());
}

#[test]
fn a_gap_plan_moves_no_frame_not_even_its_reference_filters() {
    // The gap plan's filters store the motor's and the load's angles, so its frame is fixed.
    // A reference filter beside it must not offer to move the set-point's frame alone: w would
    // jump against readings that cannot follow.
    let text = std::fs::read_to_string(root().join("models/two_wheel_encoders.yaml"))
        .expect("ships")
        .replacen(
            "  backlash: plan",
            "  reference_filter: { bandwidth: 20 }\n  backlash: plan",
            1,
        );
    assert!(text.contains("reference_filter"));
    let model = load_str(&text, "two_wheel_encoders.yaml").expect("valid");
    let d = gearforge::core::reduce::derive(&model).expect("derive");
    let design = gearforge::core::control::design(&model, &d.normal_form, None).expect("design");
    assert!(design.gap_plan.is_some() && design.reference_filter.is_some());
    assert!(
        design
            .rebase_refusal()
            .is_some_and(|why| why.contains("gap plan")),
        "{:?}",
        design.rebase_refusal()
    );
    let provenance = gearforge::codegen::Provenance::new("0", "two_wheel_encoders.yaml", b"");
    for backend in [
        &gearforge::codegen::backend::C as &dyn gearforge::codegen::Backend,
        &gearforge::codegen::backend::Rust,
    ] {
        let files = gearforge::codegen::generate(&design, backend, Precision::F64, &provenance)
            .expect("generated");
        let all: String = files.iter().map(|f| f.contents.as_str()).collect();
        assert!(
            all.contains("reference"),
            "the reference filter is generated"
        );
        assert!(!all.contains("rebase"), "no frame moves");
    }
}
