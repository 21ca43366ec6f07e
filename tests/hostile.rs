//! Names that could inject code are refused before generation (by the model loader), and the
//! code generator refuses a bad symbol prefix on its own (defence in depth).

#[path = "../core/tests/common/chain.rs"]
mod chain;
mod common;

use gearforge::codegen::backend::{C, Rust};
use gearforge::codegen::{self, CodegenError, Precision, Provenance, check_prefix};
use gearforge::core::model;

fn vcm() -> String {
    std::fs::read_to_string(common::root().join("models/vcm2012.yaml")).expect("vcm2012.yaml")
}

/// `yaml` written as `vcm2012.yaml` in a fresh temporary folder (kept while the guard lives).
fn model_file(yaml: &str) -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let path = dir.path().join("vcm2012.yaml");
    std::fs::write(&path, yaml).expect("write the model");
    (dir, path)
}

/// `gearforge COMMAND PATH ARGS..`.
fn gearforge(command: &str, path: &std::path::Path, args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_gearforge"))
        .arg(command)
        .arg(path)
        .args(args)
        .output()
        .expect("runs")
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

/// Input size is bounded before parsing: an expression over 10000 characters is refused at
/// its location with a short excerpt (not the whole text), a file over 1 MiB or an endless
/// device is refused after reading at most 1 MiB + 1 byte, and a file that is not UTF-8 is
/// refused at the line and column of its first bad byte.
#[test]
fn oversized_and_undecodable_input_is_refused_with_a_location() {
    let text = std::fs::read_to_string(common::root().join("models/two_wheel.yaml")).unwrap();
    let long = vec!["c"; 5001].join("+");
    assert!(long.len() > gearforge::core::expr::MAX_LEN);
    let yaml = text.replacen("stiffness: \"c*", &format!("stiffness: \"({long})*"), 1);
    assert_ne!(yaml, text);
    let msg = model::load_str(&yaml, "long.yaml").unwrap_err().to_string();
    assert!(msg.contains("longer than 10000 characters"), "{msg}");
    assert!(msg.contains("long.yaml:30:"), "{msg}");
    assert!(
        msg.len() < 400,
        "the message quotes an excerpt: {} bytes",
        msg.len()
    );
    // Just under the bound: a sum of 4980 terms is accepted (it is c times 4980).
    let ok = vec!["c"; 4980].join("+");
    let yaml = text.replacen("stiffness: \"c*", &format!("stiffness: \"({ok})/4980*"), 1);
    model::load_str(&yaml, "ok.yaml").expect("a 9979-character expression loads");

    let dir = tempfile::tempdir().unwrap();
    let big = dir.path().join("big.yaml");
    std::fs::write(&big, format!("{text}\n#{}\n", "x".repeat(1 << 20))).unwrap();
    for path in [big.as_path(), std::path::Path::new("/dev/zero")] {
        if !path.exists() {
            continue;
        }
        let msg = model::load(path).unwrap_err().to_string();
        assert!(msg.contains("larger than 1024 KiB"), "{msg}");
    }
    let bad = dir.path().join("latin1.yaml");
    std::fs::write(&bad, b"name: x\ndescription: \"caf\xe9\"\n").unwrap();
    let Err(e) = gearforge::core::Project::from_path(&bad) else {
        panic!("a Latin-1 file is refused");
    };
    let msg = e.errors.to_string();
    assert!(
        msg.contains("latin1.yaml:2:18: the file is not UTF-8"),
        "{msg}"
    );
}

/// `simulate --csv` names one file: a symbolic link is followed (the file it points to is
/// replaced, the link stays), a FIFO is written into as it is (a reader gets the CSV, the FIFO
/// stays a FIFO), a dangling link is an error, never a new file.
#[cfg(unix)]
#[test]
fn csv_targets_that_are_links_or_fifos_are_kept() {
    use std::process::Command;
    let exe = env!("CARGO_BIN_EXE_gearforge");
    let model = common::root().join("models/vcm2012.yaml");
    let dir = tempfile::tempdir().unwrap();
    let csv = |target: &std::path::Path| {
        Command::new(exe)
            .arg("simulate")
            .arg(&model)
            .args(["--scenario", "paper", "--every", "100", "--csv"])
            .arg(target)
            .output()
            .expect("runs")
    };
    let file = dir.path().join("trace.csv");
    std::fs::write(&file, "old\n").unwrap();
    let link = dir.path().join("link.csv");
    std::os::unix::fs::symlink(&file, &link).unwrap();
    assert!(csv(&link).status.success());
    assert!(
        std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink()
    );
    let written = std::fs::read_to_string(&file).unwrap();
    assert!(written.starts_with("t,w,y,e,s,u,"), "{written:.80}");

    let dangling = dir.path().join("dangling.csv");
    std::os::unix::fs::symlink(dir.path().join("missing/x.csv"), &dangling).unwrap();
    let o = csv(&dangling);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot write"));
    assert!(!dir.path().join("missing").exists());

    let fifo = dir.path().join("fifo.csv");
    if Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .is_ok_and(|s| s.success())
    {
        let reader = {
            let fifo = fifo.clone();
            std::thread::spawn(move || std::fs::read_to_string(fifo).unwrap())
        };
        assert!(csv(&fifo).status.success());
        let got = reader.join().unwrap();
        assert_eq!(got, written, "the FIFO's reader gets the same CSV");
        let kind = std::fs::symlink_metadata(&fifo).unwrap().file_type();
        assert!(std::os::unix::fs::FileTypeExt::is_fifo(&kind));
    }
}

/// Verification's memory is bounded: a scenario longer than the replay bound is replayed bit
/// for bit over its first `MAX_REPLAY_SAMPLES` samples and run in closed loop over the whole.
#[test]
fn verification_replays_a_bounded_prefix_of_a_long_scenario() {
    use gearforge::verify::MAX_REPLAY_SAMPLES;
    let text = vcm();
    let yaml = text.replacen(
        "  paper:\n    duration: 70\n",
        "  paper:\n    duration: 120\n",
        1,
    );
    assert_ne!(yaml, text);
    let (_dir, path) = model_file(&yaml);
    let o = gearforge("verify", &path, &["--scenario", "paper"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // 120 s at the model's 0.1 ms sample time.
    assert!(out.contains("scenario paper: 1200000 samples"), "{out}");
    assert!(
        out.contains(&format!("replay C f64: {MAX_REPLAY_SAMPLES} samples")),
        "{out}"
    );
    assert!(out.contains("bit-identical"), "{out}");
}

/// A simulated trace is bounded: `--every 1` on a 3-million-sample scenario is refused before
/// the run with the smallest `--every` that fits, and that one runs.
#[test]
fn simulate_refuses_a_trace_past_its_row_bound() {
    use gearforge::MAX_TRACE_ROWS;
    let text = vcm();
    let yaml = text.replacen("    duration: 70\n", "    duration: 300\n", 1);
    let (_dir, path) = model_file(&yaml);
    let run = |every: &str| {
        gearforge(
            "simulate",
            &path,
            &["--scenario", "paper", "--every", every],
        )
    };
    let o = run("1");
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains(&format!("more than the {MAX_TRACE_ROWS} rows")),
        "{err}"
    );
    let smallest = 3_000_000usize.div_ceil(MAX_TRACE_ROWS);
    assert!(
        err.contains(&format!("pass --every {smallest} or more")),
        "{err}"
    );
    let o = run(&smallest.to_string());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// A design constant that f32 cannot represent is refused in f32, never printed as
/// `HUGE_VALF` / `f32::INFINITY` or flushed to zero: theta_g bounds beyond 3.4e38 or a
/// sigma of 1e-50. Such a design is generated in f64 only, and `check` says why.
#[test]
fn constants_outside_f32_are_refused_in_f32_only() {
    let l = common::load(&common::root().join("models/vcm2012.yaml"));
    let base = l.design.clone();
    assert_eq!(codegen::precisions(&base), [Precision::F64, Precision::F32]);
    assert_eq!(codegen::f32_refusal(&base), None);
    let huge = gearforge::core::control::Design {
        g_bounds: (0.2, 5e38),
        ..base.clone()
    };
    let tiny = gearforge::core::control::Design {
        sigma: 1e-50,
        ..base.clone()
    };
    for (d, needle) in [(&huge, "theta_g bounds is 5e38"), (&tiny, "sigma is 1e-50")] {
        let e = codegen::generate(d, &C, Precision::F32, &l.provenance).unwrap_err();
        assert!(matches!(e, CodegenError::OutOfRange { .. }), "{e}");
        assert!(e.to_string().contains(needle), "{e}");
        assert!(e.to_string().contains("outside the range of f32"), "{e}");
        assert_eq!(codegen::precisions(d), [Precision::F64]);
        assert!(codegen::f32_refusal(d).is_some_and(|w| w.contains(needle)));
        for backend in [&C as &dyn codegen::Backend, &Rust] {
            let files = codegen::generate(d, backend, Precision::F64, &l.provenance)
                .expect("f64 represents it");
            assert!(files.iter().all(|f| !f.contents.contains("HUGE_VAL")));
        }
    }

    let text = vcm()
        .replacen(
            "tg:  { nominal: 1.0, range: [0.2, 3.0] }",
            "tg:  { nominal: 1.0e38, range: [2.0e37, 5.0e38] }",
            1,
        )
        .replacen("theta_g: 1 }", "theta_g: 1.0e38 }", 1);
    let (_dir, path) = model_file(&text);
    let o = gearforge("check", &path, &[]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        out.contains("generated code: f64 only (f32 not generated: the design's theta_g bounds"),
        "{out}"
    );
}

/// A model file name with a bidirectional control character (or any non-ASCII letter) reaches
/// the generated comments escaped, so gcc -Werror and rustc accept the code.
#[test]
fn a_hostile_file_name_is_escaped_in_generated_comments() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("vcm\u{202e}lmay.évil.yaml");
    std::fs::write(&path, vcm()).unwrap();
    let out = dir.path().join("out");
    for lang in ["c", "rust"] {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_gearforge"))
            .arg("generate")
            .arg(&path)
            .args(["--lang", lang, "--out"])
            .arg(&out)
            .output()
            .expect("runs");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    for name in ["vcm2012.c", "vcm2012.h", "vcm2012.mk", "vcm2012.rs"] {
        let text = std::fs::read_to_string(out.join(name)).unwrap();
        assert!(text.is_ascii(), "{name} holds non-ASCII text");
        assert!(
            text.contains("from vcm\\u{202e}lmay.\\u{e9}vil.yaml"),
            "{name}"
        );
    }
    let o = std::process::Command::new("cc")
        .args(["-std=c99", "-Wall", "-Wextra", "-Werror", "-c", "-o"])
        .arg(dir.path().join("vcm2012.o"))
        .arg(out.join("vcm2012.c"))
        .output()
        .expect("cc runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".to_owned());
    let o = std::process::Command::new(rustc)
        .args([
            "--crate-type",
            "lib",
            "--edition",
            "2021",
            "-D",
            "warnings",
            "--out-dir",
        ])
        .arg(dir.path())
        .arg(out.join("vcm2012.rs"))
        .output()
        .expect("rustc runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// A train with more independent coordinates than derivation is sized for is refused up front,
/// at its bodies, in milliseconds (a chain of ten elastic shafts took 41 s and 1.2 GB to check):
/// here a chain of meshes and shafts one body past the bound.
#[test]
fn a_train_past_the_coordinate_bound_is_refused_up_front() {
    use gearforge::core::reduce::MAX_COORDINATES;
    let n = MAX_COORDINATES + 1;
    let s = chain::chain_yaml(n);
    let model = model::load_str(&s, "chain.yaml").expect("loads");
    let e = gearforge::core::reduce::derive(&model)
        .unwrap_err()
        .to_string();
    assert!(e.contains("chain.yaml:"), "{e}");
    assert!(
        e.contains(&format!("the train has {n} independent coordinates")),
        "{e}"
    );
    assert!(e.contains(&format!("at most {MAX_COORDINATES}")), "{e}");
}

/// `run --out` naming an existing file is refused at once and leaves the file as it was; a
/// model read from a pipe is read once, so the provenance hash is that of the bytes piped.
#[test]
fn an_out_file_is_kept_and_a_piped_model_is_read_once() {
    use sha2::Digest;
    use std::io::Write;
    use std::process::{Command, Stdio};
    let exe = env!("CARGO_BIN_EXE_gearforge");
    let dir = tempfile::tempdir().unwrap();
    let notes = dir.path().join("notes.txt");
    std::fs::write(&notes, "keep\n").unwrap();
    let model = common::root().join("models/vcm2012.yaml");
    let o = Command::new(exe)
        .arg("run")
        .arg(&model)
        .arg("--out")
        .arg(&notes)
        .output()
        .expect("runs");
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("it is not a folder"));
    assert_eq!(std::fs::read_to_string(&notes).unwrap(), "keep\n");
    // Refused before the stages ran (they take seconds): no verification output at all.
    assert!(
        o.stdout.is_empty(),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );

    let yaml = vcm();
    let out = dir.path().join("gen");
    let mut child = Command::new(exe)
        .args(["generate", "/dev/stdin", "--lang", "c", "--out"])
        .arg(&out)
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .expect("runs");
    child
        .stdin
        .take()
        .unwrap()
        .write_all(yaml.as_bytes())
        .unwrap();
    assert!(child.wait().unwrap().success());
    let header = std::fs::read_to_string(out.join("vcm2012.h")).unwrap();
    let sha: String = sha2::Sha256::digest(yaml.as_bytes())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    assert!(
        header
            .lines()
            .next()
            .unwrap()
            .contains(&format!("(sha256 {sha})")),
        "{header:.200}"
    );
}
