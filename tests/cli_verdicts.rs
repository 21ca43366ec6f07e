//! Verdicts a user can trust: a design that does not track makes `simulate`, `verify`, `run`
//! and `sweep` exit 1 with `tracking lost` and the scenario's name; one that tracks exits 0;
//! a scenario meant to fail (`expect: { diverges: true }`) passes only when it does.

use std::path::{Path, PathBuf};
use std::process::Output;

/// The fixture plant with `controller_extra` appended to its controller and `scenario` as its
/// only scenario, written as `<name>.yaml` in `dir`.
fn model(dir: &Path, name: &str, controller_extra: &str, scenario: &str) -> PathBuf {
    let text = include_str!("fixtures/second_order.yaml")
        .replace("name: second_order", &format!("name: {name}"))
        .replace(
            "  sample_time: 0.001\n",
            &format!("  sample_time: 0.001\n{controller_extra}"),
        );
    let path = dir.join(format!("{name}.yaml"));
    std::fs::write(&path, format!("{text}scenarios:\n{scenario}")).expect("write model");
    path
}

const SINE: &str =
    "  sine:\n    duration: 5\n    reference: { kind: sine, amplitude: 1, frequency: 1 }\n";

fn gearforge(args: &[&str], model: &Path) -> Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_gearforge"))
        .args(&args[..1])
        .arg(model)
        .args(&args[1..])
        .output()
        .expect("run gearforge")
}

fn assert_lost(o: &Output, what: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{what}: {err}");
    assert!(
        err.contains("tracking lost") && err.contains("scenario sine"),
        "{what}: {err}"
    );
}

/// An actuator far weaker than the torque the sine needs (the scenario's own limit, a fault
/// that `check` leaves to the simulation): the error stays bounded (about 5 rad) but the output
/// never follows; and an adaptation gain far too large without projection: the estimates swing
/// and the error stays near 2 rad.
#[test]
fn a_design_that_does_not_track_fails_every_command() {
    let dir = tempfile::tempdir().expect("temp dir");
    let weak = model(
        dir.path(),
        "weak",
        "",
        &format!("{SINE}    actuator_limit: 0.05\n"),
    );
    let text = std::fs::read_to_string(&weak).expect("read");
    let swinging = dir.path().join("swinging.yaml");
    std::fs::write(
        &swinging,
        text.replace("name: weak", "name: swinging")
            .replace("    actuator_limit: 0.05\n", "")
            .replace(
                "adaptation: { gain: 1 }",
                "adaptation: { gain: 1.0e4, projection: none }",
            ),
    )
    .expect("write");
    for m in [&weak, &swinging] {
        let check = gearforge(&["check"], m);
        assert!(check.status.success(), "{m:?} passes check");
        let sim = gearforge(&["simulate"], m);
        assert_lost(&sim, "simulate");
        assert!(String::from_utf8_lossy(&sim.stdout).contains("verdict: tracking lost"));
        assert_lost(&gearforge(&["verify"], m), "verify");
        assert_lost(
            &gearforge(&["sweep", "--scenario", "sine", "--runs", "3"], m),
            "sweep",
        );
        let out = dir.path().join(format!(
            "out_{}",
            m.file_stem().unwrap_or_default().to_string_lossy()
        ));
        let run = gearforge(&["run", "--out", &out.display().to_string()], m);
        let err = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(1), "run: {err}");
        assert!(
            err.contains("scenario sine: the design: tracking lost"),
            "{err}"
        );
        // The report and the plots are written for the user to look at.
        let summary = std::fs::read_to_string(out.join("summary.txt")).expect("summary written");
        assert!(summary.contains("verification: FAILED"), "{summary}");
        assert!(out.join("scenarios/sine.svg").is_file());
        let json = std::fs::read_to_string(out.join("summary.json")).expect("json");
        assert!(json.contains("\"verification\": \"failed\""), "{json}");
    }
}

#[test]
fn a_design_that_tracks_passes() {
    let dir = tempfile::tempdir().expect("temp dir");
    let fine = model(dir.path(), "fine", "", SINE);
    let sim = gearforge(&["simulate"], &fine);
    assert!(
        sim.status.success(),
        "{}",
        String::from_utf8_lossy(&sim.stderr)
    );
    assert!(String::from_utf8_lossy(&sim.stdout).contains("verdict: tracks"));
    let verify = gearforge(&["verify"], &fine);
    assert!(verify.status.success());
    assert!(String::from_utf8_lossy(&verify.stdout).contains("design: tracks"));
}

#[test]
fn expectations_are_the_scenarios_own() {
    let dir = tempfile::tempdir().expect("temp dir");
    // The same tracking run, expected to diverge: it fails.
    let wrong = model(
        dir.path(),
        "wrong",
        "",
        &format!("{SINE}    expect: {{ diverges: true }}\n"),
    );
    let o = gearforge(&["simulate"], &wrong);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("expected to lose tracking"));
    // The weak actuator with a bound that admits its error: it passes.
    let loose = model(
        dir.path(),
        "loose",
        "",
        &format!("{SINE}    actuator_limit: 0.05\n    expect: {{ max_error: 10, after: 1 }}\n"),
    );
    let o = gearforge(&["simulate"], &loose);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("max|e| after 1.000 s"));
    // A design that loses tracking, expected to: it passes.
    let text = std::fs::read_to_string(&wrong).expect("read").replace(
        "adaptation: { gain: 1 }",
        "adaptation: { gain: 1.0e4, projection: none }",
    );
    std::fs::write(&wrong, text).expect("write");
    let o = gearforge(&["simulate"], &wrong);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("loses tracking, as expected"));
}

/// Surface poles too fast for the sample time are refused by `check`, located: at Ts = 10 ms a
/// pole at -300 rad/s (|p| Ts = 3) cannot be followed by the sampled law, which diverges.
#[test]
fn poles_too_fast_for_the_sample_time_are_refused() {
    let dir = tempfile::tempdir().expect("temp dir");
    let m = model(dir.path(), "fast", "", SINE);
    let text = std::fs::read_to_string(&m)
        .expect("read")
        .replace("poles: [-3]", "poles: [-300]")
        .replace("sample_time: 0.001", "sample_time: 0.01");
    std::fs::write(&m, text).expect("write");
    let o = gearforge(&["check"], &m);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("fast.yaml:9:12: controller.surface.poles: the fastest surface pole, 3.000000e2 rad/s, is too fast for the sample time 0.01 s (|p| Ts = 3.000e0 > 0.5)"),
        "{err}"
    );
}

/// A run that starts on its reference keeps s near zero: relative to max|s| the f32 surface
/// deviates by about 2e-4 (an f32 controller tracking as well as the f64 one), which a bound
/// relative to max|s| would call a failure. Against its rounding-error bound it passes, and a
/// surface off by more than the bound fails.
#[test]
fn an_f32_controller_that_tracks_passes_on_the_rounding_bound() {
    use gearforge::verify;
    let text = include_str!("fixtures/second_order.yaml").to_owned()
        + "scenarios:\n  on_reference:\n    duration: 2\n    reference: { kind: sine, amplitude: 1, frequency: 1 }\n    initial_state: [0, 1]\n    truth: { a: 1, g: 1 }\n";
    let project =
        gearforge::Project::from_bytes(text.as_bytes(), "on_reference.yaml").expect("model");
    let v = verify::verify(&project, None).expect("verification runs");
    let s = &v.scenarios[0];
    assert!(v.passed(), "{v}");
    assert!(
        s.replay_f32.as_ref().expect("f32 replayed").s > 1e-4,
        "relative to max|s|: {}",
        s.replay_f32.as_ref().expect("f32 replayed").s
    );
    let ratio = s
        .f32_s_rounding
        .expect("a full-state design has the per-sample bound");
    assert!(ratio < 1.0, "{ratio}");

    // The same replay with s moved by twice the whole bound at one sample fails.
    let mut setup = project.scenario("on_reference").expect("setup");
    let (rec, _) = verify::record(&mut setup).expect("run");
    let lib =
        gearforge::sil::CLibrary::build(&setup.design, gearforge::codegen::Precision::F32, &[])
            .expect("build");
    let mut c = lib.controller();
    let mut out = verify::replay(&mut c, &rec, &|c: &gearforge::sil::CController| c.faults());
    assert!(verify::s_rounding_ratio(&setup.design, &rec, &out).is_some_and(|r| r < 1.0));
    let k = rec.len() / 2;
    let scale: f64 = rec
        .w(k)
        .iter()
        .zip(rec.x(k))
        .map(|(w, x)| w.abs() + x.abs())
        .sum::<f64>()
        * (1.0 + setup.design.surface[0].abs());
    out.s[k] = rec.out.s[k] + 2.0 * 6.0 * verify::F32_UNIT_ROUNDOFF * scale;
    let d = verify::compare(&out, &rec.out);
    let fails = verify::check_f32(&setup.design, &rec, &out, &d, false, None);
    assert!(
        fails.iter().any(|f| f.contains("rounding-error bound")),
        "{fails:?}"
    );
}

/// A broken sensor must not hold the drive at its last torque: by default a sample with a
/// non-finite input outputs 0; `fault_output: hold` keeps the last good u, in the reference
/// controller and the generated code alike.
#[test]
fn fault_output_zero_by_default_hold_on_request() {
    use gearforge::core::control::ReferenceController;
    use gearforge::core::sim::Controller;
    for (extra, hold) in [("", false), ("  fault_output: hold\n", true)] {
        let text = include_str!("fixtures/second_order.yaml").replace(
            "  sample_time: 0.001\n",
            &format!("  sample_time: 0.001\n{extra}"),
        );
        let project = gearforge::Project::from_bytes(text.as_bytes(), "m.yaml").expect("model");
        let design = project.design().expect("design").clone();
        let lib = gearforge::sil::CLibrary::build(&design, gearforge::codegen::Precision::F64, &[])
            .expect("build");
        let mut c = lib.controller();
        let mut r = ReferenceController::new(design);
        let good = c.step(&[1.0, 0.5, 0.0], &[0.2, 0.0]);
        assert_eq!(good, r.step(&[1.0, 0.5, 0.0], &[0.2, 0.0]));
        assert_ne!(good, 0.0);
        let want = if hold { good } else { 0.0 };
        assert_eq!(
            c.step(&[f64::NAN, 0.5, 0.0], &[0.2, 0.0]),
            want,
            "hold = {hold}"
        );
        assert_eq!(
            r.step(&[f64::NAN, 0.5, 0.0], &[0.2, 0.0]),
            want,
            "hold = {hold}"
        );
        let files = gearforge::generate(
            &project,
            &gearforge::codegen::backend::C,
            gearforge::codegen::Precision::F64,
        )
        .expect("generate");
        assert_eq!(files[1].contents.contains("return st->u_last;"), hold);
    }
}

/// `saturation_fault_after: 0.005` at Ts = 1 ms: the long-saturation flag rises on the sixth
/// consecutive clamped sample, in the reference controller and the generated C alike, and a
/// sample inside the limit clears it.
#[test]
fn a_long_saturation_raises_a_fault_flag() {
    use gearforge::core::control::{FAULT_SATURATED, FAULT_SATURATED_LONG, ReferenceController};
    use gearforge::core::sim::Controller;
    let text = include_str!("fixtures/second_order.yaml").replace(
        "  sample_time: 0.001\n",
        "  sample_time: 0.001\n  actuator_limit: 0.05\n  saturation_fault_after: 0.005\n",
    );
    let project = gearforge::Project::from_bytes(text.as_bytes(), "m.yaml").expect("model");
    let design = project.design().expect("design").clone();
    assert_eq!(design.saturation_fault_samples, Some(5));
    let lib = gearforge::sil::CLibrary::build(&design, gearforge::codegen::Precision::F64, &[])
        .expect("build");
    let mut c = lib.controller();
    let mut r = ReferenceController::new(design);
    let far = ([1.0, 0.0, 0.0], [0.0, 0.0]); // e = 1 rad: u far beyond 0.05
    for k in 1..=8 {
        let (u, ur) = (c.step(&far.0, &far.1), r.step(&far.0, &far.1));
        assert_eq!(u.to_bits(), ur.to_bits());
        assert_eq!(c.faults(), r.faults(), "sample {k}");
        assert_ne!(c.faults() & FAULT_SATURATED, 0, "sample {k}");
        assert_eq!(c.faults() & FAULT_SATURATED_LONG != 0, k > 5, "sample {k}");
    }
    let on = ([0.0, 0.0, 0.0], [0.0, 0.0]); // e = 0: u within the limit
    c.step(&on.0, &on.1);
    r.step(&on.0, &on.1);
    assert_eq!(c.faults(), 0);
    assert_eq!(r.faults(), 0);
    // The count restarts.
    c.step(&far.0, &far.1);
    assert_eq!(c.faults() & FAULT_SATURATED_LONG, 0);
    // Without an actuator limit there is nothing to saturate: refused at load, located.
    let bad = include_str!("fixtures/second_order.yaml").replace(
        "  sample_time: 0.001\n",
        "  sample_time: 0.001\n  saturation_fault_after: 0.005\n",
    );
    let e = gearforge::Project::from_bytes(bad.as_bytes(), "m.yaml").expect_err("refused");
    assert!(
        e.details()[0].starts_with("m.yaml:13:27: controller.saturation_fault_after: "),
        "{:?}",
        e.details()
    );
}

/// `layer_fault_after: 0.005` at Ts = 1 ms with a layer of 0.01: the off-layer flag rises on
/// the sixth consecutive sample with |s| above the layer, in the reference controller and the
/// generated C alike, and a sample inside it clears the count. The printed law's sign function
/// has no layer to leave: refused, located.
#[test]
fn a_law_that_leaves_its_layer_raises_a_fault_flag() {
    use gearforge::core::control::{FAULT_OFF_LAYER_LONG, ReferenceController};
    use gearforge::core::sim::Controller;
    let text = include_str!("fixtures/second_order.yaml")
        .replace(
            "  switching: { gain: 1.0 }\n",
            "  switching: { gain: 1.0, function: saturation, width: 0.01 }\n",
        )
        .replace(
            "  sample_time: 0.001\n",
            "  sample_time: 0.001\n  layer_fault_after: 0.005\n",
        );
    assert!(text.contains("layer_fault_after") && text.contains("width: 0.01"));
    let project = gearforge::Project::from_bytes(text.as_bytes(), "m.yaml").expect("model");
    let design = project.design().expect("design").clone();
    assert_eq!(design.layer_fault_samples, Some(5));
    let lib = gearforge::sil::CLibrary::build(&design, gearforge::codegen::Precision::F64, &[])
        .expect("build");
    let mut c = lib.controller();
    let mut r = ReferenceController::new(design);
    let far = ([1.0, 0.0, 0.0], [0.0, 0.0]); // e = 1 rad: s = 3, far outside the layer
    for k in 1..=8 {
        let (u, ur) = (c.step(&far.0, &far.1), r.step(&far.0, &far.1));
        assert_eq!(u.to_bits(), ur.to_bits());
        assert!(c.surface().abs() > 0.01, "sample {k}: s = {}", c.surface());
        assert_eq!(c.faults(), r.faults(), "sample {k}");
        assert_eq!(c.faults() & FAULT_OFF_LAYER_LONG != 0, k > 5, "sample {k}");
    }
    let on = ([0.0, 0.0, 0.0], [0.0, 0.0]); // e = 0: s = 0, inside
    c.step(&on.0, &on.1);
    r.step(&on.0, &on.1);
    assert_eq!((c.faults(), r.faults()), (0, 0));
    // The count restarts.
    c.step(&far.0, &far.1);
    r.step(&far.0, &far.1);
    assert_eq!(c.faults() & FAULT_OFF_LAYER_LONG, 0);
    assert_eq!(c.faults(), r.faults());
    // The printed law (the gain given, the sign function) has no layer.
    let bad = include_str!("fixtures/second_order.yaml").replace(
        "  sample_time: 0.001\n",
        "  sample_time: 0.001\n  layer_fault_after: 0.005\n",
    );
    let e = gearforge::Project::from_bytes(bad.as_bytes(), "m.yaml").expect_err("refused");
    assert!(
        e.details()[0].starts_with("m.yaml:13:22: controller.layer_fault_after: ")
            && e.details()[0].contains("sign"),
        "{:?}",
        e.details()
    );
}

/// The indexing table's light corner through its gap (`index_rough_light`): the law leaves its
/// layer for good and the table runs away; the off-layer flag rises, in the reference and the
/// generated C alike, and never does at the nominal table through the same gap, whose knocks
/// leave the layer for a few milliseconds at most.
#[test]
fn a_runaway_through_a_gap_raises_the_off_layer_fault() {
    use gearforge::core::control::FAULT_OFF_LAYER_LONG;
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/index_table.yaml");
    let project = gearforge::Project::from_path(&path).expect("model");
    let design = project.design().expect("design").clone();
    assert_eq!(design.layer_fault_samples, Some(200));
    let lib = gearforge::sil::CLibrary::build(&design, gearforge::codegen::Precision::F64, &[])
        .expect("build");
    for (name, raised) in [("index_rough_light", true), ("index_rough", false)] {
        let mut setup = project.scenario(name).expect("it sets up");
        let (rec, trace) = gearforge::verify::record(&mut setup).expect("it runs");
        // Lost by radians at the light table, a rattle of a few counts at nominal.
        let late = trace.metrics.max_abs_e_after_settle;
        assert_eq!(late > 1.0, raised, "{name}: {late:e}");
        assert!(raised || late < 5.0e-4, "{name}: {late:e}");
        let first = rec
            .out
            .faults
            .iter()
            .position(|f| f & FAULT_OFF_LAYER_LONG != 0);
        assert_eq!(first.is_some(), raised, "{name}: {first:?}");
        let mut c = lib.controller();
        let out = gearforge::verify::replay(&mut c, &rec, &|c| c.faults());
        assert_eq!(out.faults, rec.out.faults, "{name}");
    }
}

/// The same table's `index_rough` loses the loop at both light corners (the knock as the gap
/// closes throws s out of its layer): `run` names the switching margin with which no corner
/// does, and that margin, written into the model, keeps every corner's loop (limit cycles
/// remain, which the hint does not hide).
#[test]
fn run_names_the_switching_margin_that_keeps_a_lost_corner_s_loop() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/index_table.yaml");
    let project = gearforge::Project::from_path(&path).expect("model");
    let job = gearforge::job::run(&project).expect("runs");
    let rough = job
        .corners
        .iter()
        .find(|c| c.scenario == "index_rough")
        .expect("index_rough's corners");
    let lost = |runs: &[gearforge::sweep::SweepRun]| runs.iter().filter(|r| r.lost).count();
    assert_eq!(
        lost(rough.runs.as_ref().expect("ran")),
        2,
        "{}",
        job.summary
    );
    let remedy = rough.remedy.as_ref().expect("a margin that holds");
    assert_eq!(remedy.margin, 4.0);
    assert!(
        job.summary.contains(
            "hint: with `controller.switching.margin: 4` (beta = 4 x delta_d) neither the \
             scenario nor any corner loses the loop; 1 of 4 corners then meet the acceptance"
        ),
        "{}",
        job.summary
    );
    // `sweep --corners` gives the same hint.
    let sweep = gearforge(&["sweep", "--scenario", "index_rough", "--corners"], &path);
    assert!(
        String::from_utf8_lossy(&sweep.stdout).contains(
            "  hint: with `controller.switching.margin: 4` (beta = 4 x delta_d) neither the \
             scenario nor any corner loses the loop; 1 of 4 corners then meet the acceptance"
        ),
        "{}",
        String::from_utf8_lossy(&sweep.stdout)
    );
    // No hint where no corner loses the loop: the frictionless index, the expected runaway.
    assert!(
        job.corners
            .iter()
            .filter(|c| c.scenario != "index_rough")
            .all(|c| c.remedy.is_none())
    );
    // The model with that margin: the scenario and every corner keep their loop.
    let text = std::fs::read_to_string(&path).expect("read").replace(
        "  sample_time: 1.0e-4\n",
        "  sample_time: 1.0e-4\n  switching: { margin: 4 }\n",
    );
    let held = gearforge::Project::from_bytes(text.as_bytes(), "index_table.yaml").expect("model");
    let d = held.derivation().expect("derives");
    let runs = gearforge::sweep::sweep(
        held.model(),
        d,
        "index_rough",
        gearforge::sweep::Sampling::Corners,
        None,
    )
    .expect("sweeps")
    .runs;
    assert_eq!((runs.len(), lost(&runs)), (5, 0));
    assert!(runs.iter().all(|r| r.max_abs_e_after_settle < 2.0e-3));
}

/// The controller's own actuator limit below the torque the reference needs on the nominal
/// train: `check` refuses the scenario at its reference, with the torque and the time.
#[test]
fn an_actuator_too_weak_for_the_reference_is_refused() {
    let dir = tempfile::tempdir().expect("temp dir");
    let m = model(dir.path(), "weak", "  actuator_limit: 0.05\n", SINE);
    let o = gearforge(&["check"], &m);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    let text = std::fs::read_to_string(&m).expect("read");
    let line = text
        .lines()
        .position(|l| l.contains("reference: { kind: sine"))
        .expect("reference line")
        + 1;
    assert!(
        err.contains(&format!(
            "weak.yaml:{line}:16: scenarios.sine.reference: the reference needs a torque of"
        )) && err.contains("above controller.actuator_limit = 0.05"),
        "{err}"
    );
}

/// `gearforge design` prints every number with the key or rule behind it, and fails with the
/// missing sections of a plant-only model.
#[test]
fn design_prints_each_number_with_its_rule() {
    let two_wheel = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/two_wheel.yaml");
    let o = gearforge(&["design"], &two_wheel);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    for needle in [
        "surface poles              3 x -4.0000e1",
        "(n-1 poles at -bandwidth (controller.bandwidth)",
        "0.005 N m on wheel1",
        "beta                       6.3900e5",
        "(3 x delta_d (controller.switching.margin, default 3)",
        "boundary layer phi         1.2800e2",
        "steady |e| under delta_d",
        "adaptation gains (chosen)  kappa 1.5200e-9",
        "sampled loop",
    ] {
        assert!(out.contains(needle), "no `{needle}` in\n{out}");
    }
    let dir = tempfile::tempdir().expect("temp dir");
    let plant = dir.path().join("plant.yaml");
    let text = include_str!("fixtures/second_order.yaml");
    let cut = text.find("disturbance:").expect("disturbance");
    std::fs::write(&plant, &text[..cut]).expect("write");
    let o = gearforge(&["design"], &plant);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("the model has no `disturbance` section")
            && err.contains("the model has no `controller` section"),
        "{err}"
    );
}

#[test]
fn a_drive_that_hums_at_rest_fails_unless_its_scenario_allows_it() {
    // The turret's slew meets its error bound, but the motor holds a 62 Hz cycle at rest
    // (docs/method.md 5, "Verdicts"): `simulate` exits 1 and says so, the JSON carries it;
    // with `allow_limit_cycle: true` it exits 0 and still reports it.
    let fixture =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/turret_ring_gear.yaml");
    let o = gearforge(
        &["simulate", "--scenario", "slew", "--format", "json"],
        &fixture,
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("scenario slew: limit cycle: u swings"),
        "{err}"
    );
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    let cycle = &report[0]["limit_cycle"];
    assert_eq!(cycle["at_rest"], true, "{report}");
    let f = cycle["frequency"].as_f64().expect("a frequency");
    assert!((55.0..70.0).contains(&f), "{report}");
    assert_eq!(report[0]["passed"], false);
    let src = std::fs::read_to_string(&fixture).expect("reads");
    let slew = src.find("  slew:\n").expect("the slew");
    let allowed = format!(
        "{}    expect: {{ allow_limit_cycle: true }}\n{}",
        &src[..slew + "  slew:\n".len()],
        &src[slew + "  slew:\n".len()..]
    );
    let dir = tempfile::tempdir().expect("a temporary directory");
    let path = dir.path().join("turret.yaml");
    std::fs::write(&path, allowed).expect("writes");
    let o = gearforge(&["simulate", "--scenario", "slew"], &path);
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{out}");
    assert!(
        out.contains("tracks (") && out.contains("with a limit cycle (allowed)"),
        "{out}"
    );
}

#[test]
fn a_failure_through_an_undeclared_gap_names_the_key_to_declare_it() {
    // two_wheel_encoder's rough step with the mesh's backlash left undeclared: the run fails
    // and `simulate` names `train.couplings[0].backlash` with the scenario's width; declared,
    // it tracks and says nothing of it.
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/two_wheel_encoder.yaml");
    let src = std::fs::read_to_string(&shipped).expect("reads");
    let plain = src.replace(", backlash: 1.0e-4 }", " }");
    assert_ne!(plain, src);
    let dir = tempfile::tempdir().expect("a temporary directory");
    let path = dir.path().join("two_wheel_encoder.yaml");
    std::fs::write(&path, plain).expect("writes");
    let o = gearforge(&["simulate", "--scenario", "rough_step"], &path);
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{out}");
    assert!(
        out.contains("hint: the run goes through a gap the model does not declare; with `train.couplings[0].backlash: 1e-4`"),
        "{out}"
    );
    let o = gearforge(&["simulate", "--scenario", "rough_step"], &shipped);
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{out}");
    assert!(!out.contains("hint:"), "{out}");
}
