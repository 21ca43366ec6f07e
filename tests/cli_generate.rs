//! `gearforge generate` and `gearforge verify` as a user runs them.

mod common;

use gearforge::codegen::Precision;
use std::path::Path;
use std::process::{Command, Output};

fn gearforge() -> Command {
    Command::new(env!("CARGO_BIN_EXE_gearforge"))
}

/// `gearforge generate MODEL --lang LANG --precision PREC --out OUT`.
fn generate(model: &Path, lang: &str, prec: &str, out: &Path) -> Output {
    gearforge()
        .arg("generate")
        .arg(model)
        .args(["--lang", lang, "--precision", prec, "--out"])
        .arg(out)
        .output()
        .expect("run gearforge")
}

#[test]
fn generate_writes_the_files_it_prints() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out_dir = dir.path().join("out");
    let model = common::root().join("models/two_wheel.yaml");
    let l = common::load(&model);
    for (lang, prec, p) in [
        ("c", "f64", Precision::F64),
        ("c", "f32", Precision::F32),
        ("rust", "f64", Precision::F64),
    ] {
        let sub = out_dir.join(format!("{lang}_{prec}"));
        let o = generate(&model, lang, prec, &sub);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let stdout = String::from_utf8_lossy(&o.stdout);
        let want = l.generate(gearforge::codegen::backend(lang).expect("a backend"), p);
        assert_eq!(stdout.lines().count(), want.len(), "{stdout}");
        let mut names: Vec<String> = std::fs::read_dir(&sub)
            .expect("out exists")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        let mut want_names: Vec<String> = want.iter().map(|f| f.name.clone()).collect();
        want_names.sort();
        assert_eq!(names, want_names, "no temporaries are left behind");
        for f in &want {
            assert!(stdout.contains(&format!("wrote {}", sub.join(&f.name).display())));
            let got = std::fs::read_to_string(sub.join(&f.name)).expect("written");
            assert_eq!(got, f.contents, "the CLI writes what the library generates");
        }
        // Again: unchanged files are not rewritten.
        let o = generate(&model, lang, prec, &sub);
        assert!(o.status.success());
        assert!(String::from_utf8_lossy(&o.stdout).starts_with("unchanged "));
    }
}

#[test]
fn generate_writes_nothing_on_error() {
    let dir = tempfile::tempdir().expect("temp dir");
    let bad = dir.path().join("bad.yaml");
    let text = std::fs::read_to_string(common::root().join("models/vcm2012.yaml"))
        .expect("model")
        .replacen("gain: 1.0, function: sign", "gain: 0.1, function: sign", 1);
    std::fs::write(&bad, text).expect("write");
    let out_dir = dir.path().join("out");
    let o = generate(&bad, "c", "f64", &out_dir);
    assert_eq!(o.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("bad.yaml:"), "located message: {stderr}");
    assert!(o.stdout.is_empty());
    assert!(!out_dir.exists(), "nothing written on error");

    let o = generate(&dir.path().join("missing.yaml"), "rust", "f64", &out_dir);
    assert_eq!(o.status.code(), Some(1));
    assert!(!out_dir.exists());

    let o = gearforge()
        .args(["generate", "x.yaml", "--lang", "cobol", "--out"])
        .arg(&out_dir)
        .output()
        .expect("run");
    assert_eq!(o.status.code(), Some(2), "usage error");
    assert!(!out_dir.exists());
}

#[test]
fn verify_reports_a_verdict_per_scenario() {
    let dir = tempfile::tempdir().expect("temp dir");
    // A short copy of vcm2012 (1 s scenarios) keeps this fast.
    let text = std::fs::read_to_string(common::root().join("models/vcm2012.yaml"))
        .expect("model")
        .replace("duration: 70", "duration: 1")
        .replace("duration: 100", "duration: 1")
        // One second is far from settled: the bound admits the transient.
        .replacen(
            "  paper:\n    duration: 1\n",
            "  paper:\n    duration: 1\n    expect: { max_error: 0.5 }\n",
            1,
        );
    let short = dir.path().join("vcm2012.yaml");
    std::fs::write(&short, text).expect("write");
    let o = gearforge()
        .arg("verify")
        .arg(&short)
        .args(["--scenario", "paper"])
        .output()
        .expect("run");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("scenario paper: 10000 samples"), "{stdout}");
    assert!(stdout.contains("replay C f64") && stdout.contains("bit-identical"));
    assert!(stdout.contains("replay C f32"));
    assert!(stdout.contains("design: tracks"), "{stdout}");
    assert!(stdout.contains("f32 surface: within"), "{stdout}");
    assert!(stdout.contains("verdict: ok"));
    assert!(stdout.contains("generated Rust"));
    let o = gearforge()
        .arg("verify")
        .arg(&short)
        .args(["--scenario", "nope"])
        .output()
        .expect("run");
    assert_eq!(o.status.code(), Some(1));
}
