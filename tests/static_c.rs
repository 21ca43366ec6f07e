//! Static checks of the generated C of every shipped model, f32 and f64: cppcheck with every
//! check enabled and its MISRA C 2012 addon, and gcc's static analyzer (`-fanalyzer`). Any
//! finding fails the test.
//!
//! cppcheck is optional on a developer machine: without it this test prints a notice and skips
//! the cppcheck part, unless `CI` is set (then a missing cppcheck fails; the CI image installs
//! it with `apt-get install -y cppcheck`). Nothing is installed here.
//!
//! # Deviations (suppressed, with the reason)
//!
//! - cppcheck `unusedFunction`: the `<prefix>_*` functions are the public API of a library
//!   translation unit; their callers are in the user's code.
//! - MISRA C 2012 rule 2.5 (advisory, unused macro): `<PREFIX>_ORDER`, `_ESTIMATES` and the
//!   `_FAULT_*` flags are public API of the header, for the user's code.
//! - MISRA C 2012 rule 15.5 (advisory, single point of exit): `<prefix>_step` returns the last
//!   good u early on a fault, before anything is updated; the early return keeps the fault
//!   paths obviously side-effect free, which a flag-and-nest rewrite would obscure.

mod common;

use common::models;
use gearforge::codegen::backend::C;
use std::path::Path;
use std::process::{Command, Output};

const SUPPRESSED: &[&str] = &["unusedFunction", "misra-c2012-2.5", "misra-c2012-15.5"];

fn run(cmd: &mut Command) -> Option<Output> {
    cmd.output().ok()
}

fn have(tool: &str) -> bool {
    run(Command::new(tool).arg("--version")).is_some_and(|o| o.status.success())
}

fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| !v.is_empty() && v != "false" && v != "0")
}

/// Every model's generated C, f32 and f64, each in its own folder: (label, folder, .c name).
fn generated() -> (tempfile::TempDir, Vec<(String, std::path::PathBuf, String)>) {
    let root = tempfile::tempdir().expect("temp dir");
    let mut v = Vec::new();
    for l in models() {
        for &p in common::precisions(&l.design) {
            let dir = root.path().join(format!("{}_{}", l.name(), p.name()));
            std::fs::create_dir_all(&dir).expect("mkdir");
            for f in l.generate(&C, p) {
                std::fs::write(dir.join(&f.name), &f.contents).expect("write");
            }
            v.push((
                format!("{} {}", l.name(), p.name()),
                dir,
                format!("{}.c", l.name()),
            ));
        }
    }
    (root, v)
}

/// cppcheck's findings on `file` in `dir` (one per line), with the deviations suppressed.
fn cppcheck(dir: &Path, file: &str, suppress: &[&str]) -> Vec<String> {
    let mut cmd = Command::new("cppcheck");
    cmd.args([
        "--enable=all",
        "--std=c99",
        "--language=c",
        "--addon=misra",
        "--quiet",
        "--error-exitcode=1",
        "--suppress=missingIncludeSystem",
        "--template={file}:{line}:{column}: {severity}: {id}: {message}",
    ])
    .args(suppress.iter().map(|s| format!("--suppress={s}")))
    .arg(file)
    .current_dir(dir);
    let out = run(&mut cmd).expect("cppcheck runs");
    let mut findings: Vec<String> = String::from_utf8_lossy(&out.stderr)
        .lines()
        .chain(String::from_utf8_lossy(&out.stdout).lines())
        .filter(|l| !l.trim().is_empty() && !l.starts_with("Checking "))
        .map(str::to_owned)
        .collect();
    if !out.status.success() && findings.is_empty() {
        findings.push(format!("cppcheck exited with {}", out.status));
    }
    findings
}

#[test]
fn cppcheck_and_its_misra_addon_report_nothing() {
    if !have("cppcheck") {
        assert!(
            !in_ci(),
            "cppcheck is not installed, and CI is set: install it (apt-get install -y cppcheck)"
        );
        println!(
            "NOTICE: cppcheck is not installed; skipping the cppcheck and MISRA checks of the \
             generated C (apt-get install -y cppcheck). Under CI=true this fails."
        );
        return;
    }
    // The MISRA addon must really run (it needs python3): a canary with a known violation of
    // rule 17.8 (a parameter is modified) must be reported.
    let canary = tempfile::tempdir().expect("temp dir");
    std::fs::write(
        canary.path().join("canary.c"),
        "int canary(int v);\nint canary(int v)\n{\n    v = v + 1;\n    return v;\n}\n",
    )
    .expect("write");
    let found = cppcheck(canary.path(), "canary.c", &["unusedFunction"]);
    assert!(
        found.iter().any(|f| f.contains("misra-c2012-17.8")),
        "the MISRA addon does not run (is python3 installed?): {found:?}"
    );

    let (_root, files) = generated();
    let mut failures = Vec::new();
    for (label, dir, c) in &files {
        for f in cppcheck(dir, c, SUPPRESSED) {
            failures.push(format!("{label}: {f}"));
        }
    }
    assert!(
        failures.is_empty(),
        "cppcheck findings in the generated C:\n{}",
        failures.join("\n")
    );
}

#[test]
fn gcc_fanalyzer_reports_nothing() {
    assert!(have("gcc"), "gcc is needed for the C tests");
    let probe = tempfile::tempdir().expect("temp dir");
    std::fs::write(
        probe.path().join("p.c"),
        "int p(void);\nint p(void) { return 0; }\n",
    )
    .expect("write");
    let supported = run(Command::new("gcc")
        .args(["-fanalyzer", "-c", "p.c", "-o", "/dev/null"])
        .current_dir(probe.path()))
    .is_some_and(|o| o.status.success());
    if !supported {
        println!("NOTICE: this gcc has no -fanalyzer (gcc >= 10 has); skipping the analysis");
        return;
    }
    let (_root, files) = generated();
    let mut failures = Vec::new();
    for (label, dir, c) in &files {
        for opt in ["-O0", "-O2"] {
            let out = run(Command::new("gcc")
                .args([
                    "-std=c99",
                    opt,
                    "-fanalyzer",
                    "-Wall",
                    "-Wextra",
                    "-Werror",
                    "-c",
                    c,
                    "-o",
                    "/dev/null",
                ])
                .current_dir(dir))
            .expect("gcc runs");
            let diag = String::from_utf8_lossy(&out.stderr);
            if !out.status.success() || !diag.trim().is_empty() {
                failures.push(format!("{label} {opt}:\n{diag}"));
            }
        }
    }
    assert!(
        failures.is_empty(),
        "gcc -fanalyzer:\n{}",
        failures.join("\n")
    );
}
