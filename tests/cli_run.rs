#![allow(clippy::unwrap_used)]
//! `gearforge run`: the main job writes every artefact, and nothing on failure.

use std::path::Path;
use std::process::Command;

fn gearforge(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_gearforge"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap()
}

#[test]
fn run_writes_every_artefact() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("two_wheel");
    let o = gearforge(&[
        "run",
        "models/two_wheel.yaml",
        "--out",
        out.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    for f in [
        "check.txt",
        "derivation.txt",
        "derivation.json",
        "derivation.tex",
        "design.json",
        "design.txt",
        "c/f64/two_wheel.h",
        "c/f64/two_wheel.c",
        "c/f64/two_wheel.mk",
        "c/f32/two_wheel.c",
        "rust/f64/two_wheel.rs",
        "scenarios/rough_sine.csv",
        "scenarios/rough_sine.svg",
        "verify.txt",
        "summary.json",
        "summary.txt",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["verification"], "ok");
    assert_eq!(summary["lumped"][0]["name"], "kappa");
    // Each scenario also ran at the corners of the box its truth leaves free.
    let scenario = |name: &str| {
        summary["scenarios"]
            .as_array()
            .and_then(|a| a.iter().find(|s| s["scenario"] == name))
            .unwrap_or_else(|| panic!("{name} in the summary"))
            .clone()
    };
    let sine = scenario("sine")["corners"].clone();
    assert_eq!(sine.as_array().map(Vec::len), Some(4), "{sine}");
    assert!(sine.as_array().unwrap().iter().all(|r| r["passed"] == true));
    assert_eq!(
        scenario("stiffness_loss")["corners"]
            .as_array()
            .map(Vec::len),
        Some(2),
        "c is given as a function of t: delta's two ends"
    );
    assert!(scenario("soft_mesh")["corners"]["not_run"].is_string());
    // With the cross tools installed (.ci/run installs them), the first scenario replayed on
    // the emulated Cortex-M4F.
    assert!(out.join("target_cortex-m4f.txt").is_file());
    let target = &summary["target_cortex_m4f"];
    assert_eq!(target["bit_identical"], true, "{target}");
    assert_eq!(target["fits_sample_time"], true, "{target}");
    assert!(
        stdout.contains("target cortex-m4f (scenario ")
            && stdout.contains("bit-identical to the host"),
        "{stdout}"
    );
    let design = std::fs::read_to_string(out.join("design.txt")).unwrap();
    assert!(
        design.contains("boundary layer phi") && design.contains("controller.bandwidth"),
        "{design}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("design.json")).unwrap()).unwrap();
    assert_eq!(json["rationale"][0]["quantity"], "surface poles");
    let csv = std::fs::read_to_string(out.join("scenarios/sine.csv")).unwrap();
    assert!(csv.starts_with("t,w,y,e,s,u,hat_kappa\n"), "{}", &csv[..40]);
    // Nothing but the output folder was created next to it.
    let names: Vec<_> = std::fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 1, "{names:?}");
}

#[test]
fn a_failing_run_writes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let bad = tmp.path().join("bad.yaml");
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("models/two_wheel.yaml"),
    )
    .unwrap()
    .replace(
        "controller:\n",
        "controller:\n  switching: { gain: 1.0e5 }\n",
    );
    std::fs::write(&bad, text).unwrap();
    let out = tmp.path().join("out");
    let o = gearforge(&["run", bad.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("controller.switching.gain"), "{err}");
    assert!(!out.exists());
    let names: Vec<_> = std::fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 1, "only the model file: {names:?}");
}

#[test]
fn sweep_samples_the_ranges_in_parallel_reproducibly() {
    let p = gearforge::Project::from_path(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("models/two_wheel.yaml"),
    )
    .unwrap();
    let (m, d) = (p.model(), p.derivation().unwrap());
    let a = gearforge::sweep::sweep(
        m,
        d,
        "nominal",
        gearforge::sweep::Sampling::Uniform { runs: 6, seed: 9 },
        None,
    )
    .unwrap();
    let b = gearforge::sweep::sweep(
        m,
        d,
        "nominal",
        gearforge::sweep::Sampling::Uniform { runs: 6, seed: 9 },
        None,
    )
    .unwrap();
    assert_eq!(a.runs.len(), 6);
    assert!(
        a.runs[0].parameters.is_empty(),
        "run 0 is the scenario as written"
    );
    for (x, y) in a.runs.iter().zip(&b.runs) {
        assert_eq!(x.max_abs_e_after_settle, y.max_abs_e_after_settle);
        assert_eq!(x.parameters, y.parameters);
        for (p, v) in &x.parameters {
            let (lo, hi) = m.parameters[p].range();
            assert!(*v >= lo && *v <= hi, "{p} = {v}");
        }
        assert!(x.diverged_at.is_none());
        assert!(
            x.max_abs_e_after_settle < 1e-3,
            "run {}: {}",
            x.index,
            x.max_abs_e_after_settle
        );
    }
    assert!((a.simulated_seconds - 6.0 * 5.0).abs() < 1e-6);
}

#[test]
fn failures_have_a_cause_line_and_located_details() {
    let tmp = tempfile::tempdir().unwrap();
    let bad = tmp.path().join("bad.yaml");
    std::fs::write(
        &bad,
        std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("models/two_wheel.yaml"),
        )
        .unwrap()
        .replace("inertia: J1,", "inertia: J9,")
        .replace("radii: [r1, r2]", "radii: [r1, r2 +]"),
    )
    .unwrap();
    let o = gearforge(&["check", bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(o.stdout.is_empty(), "no data on failure");
    let err = String::from_utf8_lossy(&o.stderr);
    let lines: Vec<&str> = err.lines().collect();
    assert!(
        lines[0].starts_with("error: ") && lines[0].contains("2 errors"),
        "{err}"
    );
    assert!(
        lines
            .iter()
            .any(|l| l.contains("bad.yaml:") && l.contains("train.bodies[0].inertia")),
        "{err}"
    );
    assert!(
        lines
            .iter()
            .any(|l| l.contains("train.couplings[0].radii[1]")),
        "{err}"
    );
    // Usage errors exit 2; a missing file exits 1 with its cause.
    assert_eq!(gearforge(&["derive"]).status.code(), Some(2));
    assert_eq!(
        gearforge(&["derive", "x.yaml", "--format", "pdf"])
            .status
            .code(),
        Some(2)
    );
    let o = gearforge(&["derive", "no/such/model.yaml"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no/such/model.yaml"));
}

#[test]
fn derive_timings_break_the_time_down_by_stage_on_stderr() {
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/models/three_body.yaml");
    let plain = gearforge(&["derive", model, "--format", "json"]);
    let timed = gearforge(&["derive", model, "--format", "json", "--timings"]);
    assert!(plain.status.success() && timed.status.success());
    // The report is the same; the breakdown goes to standard error only.
    assert_eq!(plain.stdout, timed.stdout);
    assert!(plain.stderr.is_empty());
    let table = String::from_utf8_lossy(&timed.stderr);
    let rows: Vec<&str> = table.lines().collect();
    for stage in [
        "load",
        "lagrangian",
        "elimination",
        "structure",
        "simplification",
        "intervals",
        "printing",
        "total",
    ] {
        let row = rows
            .iter()
            .find(|l| l.split_whitespace().next() == Some(stage))
            .unwrap_or_else(|| panic!("no `{stage}` row in\n{table}"));
        let ms: f64 = row.split_whitespace().nth(1).unwrap().parse().unwrap();
        assert!(ms >= 0.0, "{row}");
    }
    // Every stage ran at least once on a train (spans column).
    for stage in ["load", "lagrangian", "elimination", "structure", "printing"] {
        let row = rows.iter().find(|l| l.starts_with(stage)).unwrap();
        let spans: u64 = row.split_whitespace().last().unwrap().parse().unwrap();
        assert!(spans >= 1, "{row}");
    }
}

/// Scenario `name` simulated directly with `truth` and the noise seeds of sweep run `index`:
/// max |e| after settling, and whether it meets the scenario's acceptance.
fn at_corner(
    m: &gearforge::core::model::Model,
    d: &gearforge::core::reduce::Derivation,
    name: &str,
    truth: &std::collections::BTreeMap<String, f64>,
    index: usize,
) -> (f64, bool) {
    let mut s = gearforge::core::scenario::setup(m, d, name)
        .expect("setup")
        .with_truth(truth)
        .expect("truth")
        .with_seed_offset(index as u64);
    let samples = (s.cfg.duration / s.cfg.sample_time).round() as usize;
    let t = s.run_reference(samples).expect("runs");
    (t.metrics.max_abs_e_after_settle, s.judge(&t).passed())
}

#[test]
fn a_corner_sweep_runs_every_corner_of_the_parameters_the_scenario_leaves_free() {
    use gearforge::sweep::{Sampling, sweep};
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/two_wheel.yaml");
    let p = gearforge::Project::from_path(&model).expect("two_wheel loads");
    let (m, d) = (p.model(), p.derivation().expect("two_wheel derives"));
    let r = sweep(m, d, "nominal", Sampling::Corners, None).expect("the sweep runs");
    assert_eq!(
        r.runs.len(),
        5,
        "as written, then 2^2 corners of (c, delta)"
    );
    assert!(r.runs[0].parameters.is_empty());
    let mut corners = std::collections::BTreeSet::new();
    for run in &r.runs[1..] {
        let mut bits = Vec::new();
        let mut truth = std::collections::BTreeMap::new();
        for (name, v) in &run.parameters {
            let (lo, hi) = m.parameters[name].range();
            assert!(
                *v == lo || *v == hi,
                "{name} = {v} is not an end of [{lo}, {hi}]"
            );
            bits.push((name.clone(), *v == hi));
            truth.insert(name.clone(), *v);
        }
        assert_eq!(truth.len(), 2, "{:?}", run.parameters);
        corners.insert(bits);
        // The same corner simulated directly gives the same run.
        let (late, _) = at_corner(m, d, "nominal", &truth, run.index);
        assert_eq!(late, run.max_abs_e_after_settle);
    }
    assert_eq!(corners.len(), 4, "every corner once: {corners:?}");
    // `stiffness_loss` gives c a true value (a function of t): only delta's two ends are left.
    let s = sweep(m, d, "stiffness_loss", Sampling::Corners, None).expect("the sweep runs");
    let ends: Vec<_> = s.runs[1..].iter().map(|r| r.parameters.clone()).collect();
    assert_eq!(
        ends,
        [
            vec![("delta".to_owned(), 0.3)],
            vec![("delta".to_owned(), 0.4)]
        ]
    );
    // The command lists every run with its verdict, and refuses a run count beside --corners.
    let model = model.to_str().expect("a UTF-8 path");
    let o = gearforge(&["sweep", model, "--scenario", "nominal", "--corners"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{out}");
    assert!(out.contains("5 runs"), "{out}");
    assert!(
        out.contains("run 4 (c = 1.400000e6, delta = 4.000000e-1): tracks"),
        "{out}"
    );
    let o = gearforge(&[
        "sweep",
        model,
        "--scenario",
        "nominal",
        "--corners",
        "--runs",
        "3",
    ]);
    assert_eq!(o.status.code(), Some(2));
    // A scenario that does not exist is named with its location and the list, as elsewhere.
    let o = gearforge(&["sweep", model, "--scenario", "nope", "--corners"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("no scenario `nope`; the scenarios are: jitter,"),
        "{err}"
    );
}

#[test]
fn run_warns_of_the_corners_where_a_scenario_stops_tracking() {
    // two_wheel_encoder without its declared backlash: its `rough_step` (the mesh's 1e-4 m
    // backlash, one load encoder) tracks within 1e-2 rad as written and is lost at three
    // corners of the box (measured with `sweep --corners`).
    let src = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("models/two_wheel_encoder.yaml"),
    )
    .expect("reads");
    let cut = src
        .find("  # The sine through the same gap")
        .expect("rough_sine");
    let end = cut
        + src[cut..]
            .find("  # Firmware's view")
            .expect("setpoint_steps");
    let undeclared = format!("{}{}", &src[..cut], &src[end..])
        .replace(", backlash: 1.0e-4 }", " }")
        .replace(
            "expect: { max_error: 3.0e-3, allow_limit_cycle: true }",
            "expect: { max_error: 1.0e-2, allow_limit_cycle: true }",
        );
    let tmp = tempfile::tempdir().expect("a temporary directory");
    let path = tmp.path().join("two_wheel_encoder.yaml");
    std::fs::write(&path, undeclared).expect("writes");
    let p = gearforge::Project::from_path(path).expect("loads");
    let job = gearforge::job::run(&p).expect("runs");
    assert!(
        job.passed(),
        "the verdicts as written stand: {}",
        job.summary
    );
    let lost: Vec<(&str, usize)> = job
        .corners
        .iter()
        .map(|c| (c.scenario.as_str(), c.lost()))
        .filter(|(_, n)| *n > 0)
        .collect();
    assert_eq!(lost, [("rough_step", 3)], "{}", job.summary);
    // Each corner run is the scenario simulated at that corner.
    let rough = job
        .corners
        .iter()
        .find(|c| c.scenario == "rough_step")
        .and_then(|c| c.runs.as_ref().ok())
        .expect("rough_step ran at its corners");
    let d = p.derivation().expect("derives");
    for r in rough {
        let truth = r.parameters.iter().cloned().collect();
        let (late, passed) = at_corner(p.model(), d, "rough_step", &truth, r.index);
        assert_eq!((late, passed), (r.max_abs_e_after_settle, r.passed));
    }
    assert!(
        job.summary.contains(
            "rough_step             1 of 4 corners meet the acceptance; worst at c = 6.0000e5, \
             delta = 3.0000e-1: tracking lost"
        ),
        "{}",
        job.summary
    );
    assert!(
        job.summary.contains(
            "warning: the acceptance fails at a corner of the parameter box in 1 scenario: rough_step"
        ),
        "{}",
        job.summary
    );
}

#[test]
fn run_replays_a_gap_plan_with_its_readings_perturbed() {
    // The gap plan's knocks turn on single counts: `run` replays each scenario with the load's
    // reading perturbed by a hundredth of a count (three seeds). The pan axis's pan, which
    // tracks as written, misses in two of them, and `run` warns; two_wheel_encoders' step
    // holds in all three; a design without the plan is not replayed.
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("pan");
    let o = gearforge(&[
        "run",
        "tests/fixtures/pan_axis.yaml",
        "--out",
        out.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}");
    let summary = std::fs::read_to_string(out.join("summary.txt")).unwrap();
    assert!(
        summary.contains("with the load's reading perturbed by up to 0.01 of a count"),
        "{summary}"
    );
    let pan = summary
        .lines()
        .find(|l| l.trim_start().starts_with("pan ") && l.contains("meet the acceptance; worst:"))
        .unwrap_or_else(|| panic!("{summary}"));
    assert!(!pan.contains("3 of 3"), "{pan}");
    assert!(
        summary.contains(
            "warning: the acceptance fails with the readings perturbed in 1 scenario: pan"
        ),
        "{summary}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let runs = json["scenarios"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["scenario"] == "pan")
        .unwrap()["perturbed"]
        .as_array()
        .unwrap()
        .clone();
    assert_eq!(runs.len(), 3);
    assert!(runs.iter().any(|r| r["passed"] == false), "{runs:?}");

    let p = gearforge::Project::from_path(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("models/two_wheel_encoders.yaml"),
    )
    .unwrap();
    let d = p.derivation().unwrap();
    let runs = gearforge::job::perturbed_runs(&p, d, "rough_step").unwrap();
    assert_eq!(runs.len(), 3);
    assert!(runs.iter().all(|r| r.passed), "{runs:?}");
    let plain = gearforge::Project::from_path(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("models/two_wheel_encoder.yaml"),
    )
    .unwrap();
    let d = plain.derivation().unwrap();
    assert!(gearforge::job::perturbed_runs(&plain, d, "rough_step").is_err());
}
