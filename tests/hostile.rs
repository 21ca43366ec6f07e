//! Names that could inject code are refused before generation (by the model loader), and the
//! code generator refuses a bad symbol prefix on its own (defence in depth).

mod common;

use gearforge::codegen::backend::{C, Rust};
use gearforge::codegen::{self, CodegenError, Precision, Provenance, check_prefix};
use gearforge::core::model;

fn vcm() -> String {
    std::fs::read_to_string(common::root().join("models/vcm2012.yaml")).expect("vcm2012.yaml")
}

#[test]
fn hostile_model_names_are_refused_by_the_loader() {
    let text = vcm();
    for bad in [
        r#"name: "x; system(\"rm\")""#,
        "name: int",
        "name: fn",
        "name: Two_Wheel",
        "name: \"a b\"",
        "name: \"x */ int y; /*\"",
    ] {
        let yaml = text.replacen("name: vcm2012", bad, 1);
        assert_ne!(yaml, text);
        let e = model::load_str(&yaml, "hostile.yaml").expect_err(bad);
        let msg = e.to_string();
        assert!(msg.contains("hostile.yaml:"), "{bad}: {msg}");
    }
}

#[test]
fn hostile_parameter_names_are_refused_by_the_loader() {
    let text = vcm();
    for bad in [r#""J1); //""#, "int", r#""tf2; x""#] {
        let yaml = text.replacen("  tf2:", &format!("  {bad}:"), 1);
        assert_ne!(yaml, text);
        assert!(model::load_str(&yaml, "hostile.yaml").is_err(), "{bad}");
    }
}

#[test]
fn codegen_refuses_a_bad_prefix_even_in_a_valid_design() {
    let l = common::load(&common::root().join("models/vcm2012.yaml"));
    let prov = Provenance::new("0.1.0", "x.yaml", b"");
    for bad in [
        "x; system(\"rm\")",
        "int",
        "static",
        "match",
        "Upper",
        "_x",
        "9lives",
        "",
        "a-b",
        "a\nb",
    ] {
        assert!(check_prefix(bad).is_err(), "{bad:?}");
        let mut d = l.design.clone();
        d.model = bad.to_owned();
        for lang in codegen::backends().iter().copied() {
            let e = codegen::generate(&d, lang, Precision::F64, &prov).expect_err(bad);
            assert!(
                matches!(e, CodegenError::BadIdentifier { .. }),
                "{bad:?}: {e}"
            );
        }
        assert!(codegen::rust_module(&d, Precision::F32, &prov).is_err());
    }
    let mut d = l.design.clone();
    d.estimates[0].name = "x */".into();
    assert!(codegen::generate(&d, &C, Precision::F64, &prov).is_err());
}

#[test]
fn codegen_refuses_non_finite_constants_and_bad_provenance() {
    let l = common::load(&common::root().join("models/vcm2012.yaml"));
    let prov = Provenance::new("0.1.0", "x.yaml", b"");
    let mut d = l.design.clone();
    d.beta = f64::NAN;
    assert!(matches!(
        codegen::generate(&d, &C, Precision::F64, &prov),
        Err(CodegenError::NonFinite { .. })
    ));
    let mut d = l.design.clone();
    d.surface[0] = f64::INFINITY;
    assert!(codegen::generate(&d, &Rust, Precision::F64, &prov).is_err());
    let mut d = l.design.clone();
    d.g_bounds = (3.0, 1.0);
    assert!(codegen::generate(&d, &C, Precision::F64, &prov).is_err());
    let mut bad = prov.clone();
    bad.model_file = "a*/b.yaml".into();
    assert!(matches!(
        codegen::generate(&l.design, &C, Precision::F64, &bad),
        Err(CodegenError::BadProvenance(_))
    ));
}

/// A write error on standard output is an error message and exit 1, never a panic (exit 101):
/// a full device, and a reader that closes the pipe at once.
#[test]
fn write_errors_on_stdout_do_not_panic() {
    use std::process::{Command, Stdio};
    let exe = env!("CARGO_BIN_EXE_gearforge");
    let model = common::root().join("models/three_body.yaml");
    if let Ok(full) = std::fs::OpenOptions::new().write(true).open("/dev/full") {
        let o = Command::new(exe)
            .args(["derive".as_ref(), model.as_os_str()])
            .stdout(full)
            .output()
            .expect("runs");
        assert_eq!(o.status.code(), Some(1));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("cannot write the output"), "{err}");
    }
    let mut child = Command::new(exe)
        .args([
            "derive".as_ref(),
            model.as_os_str(),
            "--format".as_ref(),
            "json".as_ref(),
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("runs");
    drop(child.stdout.take());
    let o = child.wait_with_output().expect("waits");
    assert_ne!(
        o.status.code(),
        Some(101),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        !String::from_utf8_lossy(&o.stderr).contains("panicked"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Counts on the command line are bounded before anything is allocated: `sweep --runs` 0 or
/// past 100000 and `simulate --every 0` are usage errors (exit 2), not a panic, an abort on an
/// allocation or NaN statistics.
#[test]
fn counts_on_the_command_line_are_bounded() {
    let exe = env!("CARGO_BIN_EXE_gearforge");
    let model = common::root().join("models/two_wheel.yaml");
    let run = |args: &[&str]| {
        std::process::Command::new(exe)
            .arg(args[0])
            .arg(&model)
            .args(&args[1..])
            .output()
            .expect("runs")
    };
    for runs in ["0", "100001", "1000000000000", "18446744073709551615"] {
        let o = run(&["sweep", "--scenario", "sine", "--runs", runs]);
        assert_eq!(o.status.code(), Some(2), "--runs {runs}");
        assert!(String::from_utf8_lossy(&o.stderr).contains("1..=100000"));
    }
    let o = run(&["simulate", "--scenario", "sine", "--every", "0"]);
    assert_eq!(o.status.code(), Some(2));
    // The smallest valid count still runs.
    let o = run(&["sweep", "--scenario", "sine", "--runs", "1"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!String::from_utf8_lossy(&o.stdout).contains("NaN"));
}
