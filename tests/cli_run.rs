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
        "c/f64/two_wheel.h",
        "c/f64/two_wheel.c",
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
    .replace("switching: { gain: 3.0e5", "switching: { gain: 1.0e5");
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
    let m = gearforge::core::model::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("models/two_wheel.yaml"),
    )
    .unwrap();
    let d = gearforge::core::reduce::derive(&m).unwrap();
    let a = gearforge::sweep::sweep(&m, &d, "nominal", 6, 9, None).unwrap();
    let b = gearforge::sweep::sweep(&m, &d, "nominal", 6, 9, None).unwrap();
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
