//! The `generate` and `verify` subcommands.

use super::Failure;
use gearforge::codegen::{self, GeneratedFile, Lang, Precision, Provenance};
use gearforge::core::control::{self, FAULT_NONFINITE_INPUT};
use gearforge::core::model::Model;
use gearforge::core::reduce::Derivation;
use gearforge::core::scenario;
use gearforge::core::sim::{Metrics, Trace};
use gearforge::sil::{CController, CLibrary};
use gearforge::verify::{self, Deviation, F64_TOLERANCE};
use std::path::{Path, PathBuf};

/// The model's design, or the located failure.
pub(super) fn design(m: &Model, d: &Derivation) -> Result<control::Design, Failure> {
    control::design(m, &d.normal_form, None).map_err(|e| {
        Failure::from_errors(
            &format!(
                "the controller of model `{}` cannot be designed",
                m.name.value
            ),
            &e,
        )
    })
}

/// `gearforge generate`: load, derive, design, generate, write every file atomically.
pub(super) fn generate(
    path: &Path,
    m: &Model,
    d: &Derivation,
    lang: Lang,
    precision: Precision,
    out: &Path,
) -> Result<String, Failure> {
    let design = design(m, d)?;
    let yaml = std::fs::read(path).map_err(|e| Failure {
        cause: format!("cannot read {}", path.display()),
        details: vec![e.to_string()],
    })?;
    let prov = Provenance::new(
        env!("CARGO_PKG_VERSION"),
        &path.display().to_string(),
        &yaml,
    );
    let files = codegen::generate(&design, lang, precision, &prov).map_err(|e| Failure {
        cause: format!("cannot generate code for model `{}`", m.name.value),
        details: vec![e.to_string()],
    })?;
    write_all(out, &files)
}

/// Writes `files` into `dir`: every file to a temporary first, then each renamed into place,
/// so that a failure leaves no partial file behind. A file whose bytes are unchanged is not
/// rewritten. Names are plain file names (no separators), so nothing lands outside `dir`.
fn write_all(dir: &Path, files: &[GeneratedFile]) -> Result<String, Failure> {
    let fail = |what: String, e: std::io::Error| Failure {
        cause: what,
        details: vec![e.to_string()],
    };
    for f in files {
        let plain = Path::new(&f.name)
            .file_name()
            .is_some_and(|n| n == f.name.as_str());
        if !plain || f.name.starts_with('.') {
            return Err(Failure {
                cause: format!("refusing to write `{}`: not a plain file name", f.name),
                details: vec![],
            });
        }
    }
    std::fs::create_dir_all(dir)
        .map_err(|e| fail(format!("cannot create {}", dir.display()), e))?;
    let mut pending: Vec<(PathBuf, PathBuf)> = Vec::new();
    let cleanup = |pending: &[(PathBuf, PathBuf)]| {
        for (tmp, _) in pending {
            let _ = std::fs::remove_file(tmp);
        }
    };
    let mut report = String::new();
    for f in files {
        let target = dir.join(&f.name);
        if std::fs::read(&target).is_ok_and(|b| b == f.contents.as_bytes()) {
            report.push_str(&format!("unchanged {}\n", target.display()));
            continue;
        }
        let tmp = dir.join(format!(".{}.gearforge-tmp", f.name));
        if let Err(e) = std::fs::write(&tmp, &f.contents) {
            let _ = std::fs::remove_file(&tmp);
            cleanup(&pending);
            return Err(fail(format!("cannot write {}", tmp.display()), e));
        }
        pending.push((tmp, target));
    }
    for (i, (tmp, target)) in pending.iter().enumerate() {
        if let Err(e) = std::fs::rename(tmp, target) {
            cleanup(&pending[i..]);
            return Err(fail(format!("cannot write {}", target.display()), e));
        }
        report.push_str(&format!("wrote {}\n", target.display()));
    }
    Ok(report)
}

fn metrics_row(name: &str, f: impl Fn(&Metrics) -> f64, t: [&Trace; 3]) -> String {
    format!(
        "    {name:<22}{:>14.4e}{:>14.4e}{:>14.4e}\n",
        f(&t[0].metrics),
        f(&t[1].metrics),
        f(&t[2].metrics)
    )
}

fn dev_line(label: &str, d: &Deviation) -> String {
    format!(
        "  replay {label}: {} samples, max rel. deviation u {:.3e}, s {:.3e}, estimates {:.3e}; {} fault-flag mismatch{}; {}\n",
        d.samples,
        d.u,
        d.s,
        d.estimates,
        d.fault_mismatches,
        if d.fault_mismatches == 1 { "" } else { "es" },
        if d.bit_mismatches == 0 {
            "bit-identical".to_owned()
        } else {
            format!(
                "{} samples differ in some bit (first at {})",
                d.bit_mismatches,
                d.first_mismatch.unwrap_or(0)
            )
        }
    )
}

fn rel_diff(a: f64, b: f64) -> f64 {
    if a == b {
        0.0
    } else {
        (a - b).abs() / a.abs().max(b.abs())
    }
}

/// `gearforge verify`.
pub(super) fn verify(m: &Model, d: &Derivation, only: Option<String>) -> Result<String, Failure> {
    let (out, failures) = verify_report(m, d, only)?;
    if failures.is_empty() {
        Ok(out)
    } else {
        print!("{out}");
        Err(verification_failed(m, failures))
    }
}

/// The failure of a verification with the failed checks as details.
pub(super) fn verification_failed(m: &Model, failures: Vec<String>) -> Failure {
    Failure {
        cause: format!(
            "verification of model `{}` failed ({} check{})",
            m.name.value,
            failures.len(),
            if failures.len() == 1 { "" } else { "s" }
        ),
        details: failures,
    }
}

/// The verification report and the list of failed checks (empty: every check passed).
pub(super) fn verify_report(
    m: &Model,
    d: &Derivation,
    only: Option<String>,
) -> Result<(String, Vec<String>), Failure> {
    let names: Vec<String> = match only {
        Some(s) => vec![s],
        None => m.scenarios.keys().cloned().collect(),
    };
    let mut out = String::new();
    let mut failures = Vec::new();
    for name in &names {
        let mut setup = scenario::setup(m, d, name).map_err(|e| {
            Failure::from_errors(&format!("scenario `{name}` cannot be set up"), &e)
        })?;
        let build = |p: Precision| {
            CLibrary::build(&setup.design, p, &[]).map_err(|e| Failure {
                cause: format!(
                    "cannot build the generated C ({}) of scenario `{name}`",
                    p.name()
                ),
                details: e.lines().map(str::to_owned).collect(),
            })
        };
        let (lib64, lib32) = (build(Precision::F64)?, build(Precision::F32)?);
        let run_fail = |e: String| Failure {
            cause: format!("scenario `{name}` failed to run"),
            details: vec![e],
        };
        let (rec, ref_trace) = verify::record(&mut setup).map_err(run_fail)?;
        let faults = |c: &CController| c.faults();
        let mut c64 = lib64.controller();
        let mut c32 = lib32.controller();
        let d64 = verify::compare(&verify::replay(&mut c64, &rec, &faults), &rec.out);
        let d32 = verify::compare(&verify::replay(&mut c32, &rec, &faults), &rec.out);
        let every = ref_trace.t.len().max(1);
        let every = (rec.len() / every).max(1);
        let t64 = setup.run(&mut c64, every).map_err(run_fail)?;
        let t32 = setup.run(&mut c32, every).map_err(run_fail)?;
        let input_faults = rec
            .out
            .faults
            .iter()
            .filter(|f| **f & FAULT_NONFINITE_INPUT != 0)
            .count();
        out.push_str(&format!(
            "scenario {name}: {} samples, {} estimate{}\n",
            rec.len(),
            rec.m,
            if rec.m == 1 { "" } else { "s" }
        ));
        out.push_str(&dev_line("C f64", &d64));
        out.push_str(&dev_line("C f32", &d32));
        if ref_trace.diverged_at.is_some() {
            out.push_str(
                "  note: the reference run diverged; the f32 comparison is for information only\n",
            );
        }
        if input_faults > 0 {
            out.push_str(&format!(
                "  note: {input_faults} samples had non-finite inputs\n"
            ));
        }
        let t = [&ref_trace, &t64, &t32];
        out.push_str(&format!(
            "  closed loop {:<12}{:>14}{:>14}{:>14}\n",
            "", "reference", "C f64", "C f32"
        ));
        out.push_str(&metrics_row("max|e|", |m| m.max_abs_e, t));
        out.push_str(&metrics_row("rms e", |m| m.rms_e, t));
        out.push_str(&metrics_row(
            "max|e| after settle",
            |m| m.max_abs_e_after_settle,
            t,
        ));
        out.push_str(&metrics_row("max|u|", |m| m.max_abs_u, t));
        out.push_str(&metrics_row("rms u", |m| m.rms_u, t));
        let div = |t: &Trace| {
            t.diverged_at
                .map_or("no".to_owned(), |x| format!("at {x:.4} s"))
        };
        out.push_str(&format!(
            "    {:<22}{:>14}{:>14}{:>14}\n",
            "diverged",
            div(&ref_trace),
            div(&t64),
            div(&t32)
        ));
        let mut fail = verify::check_f64(&d64);
        fail.extend(verify::check_f32(
            &setup.design,
            &d32,
            ref_trace.diverged_at.is_some(),
        ));
        let rm = &ref_trace.metrics;
        let cm = &t64.metrics;
        let closed = [
            rel_diff(rm.max_abs_e, cm.max_abs_e),
            rel_diff(rm.rms_e, cm.rms_e),
            rel_diff(rm.max_abs_u, cm.max_abs_u),
            rel_diff(rm.rms_u, cm.rms_u),
        ]
        .into_iter()
        .fold(0.0, f64::max);
        if closed > F64_TOLERANCE || ref_trace.diverged_at != t64.diverged_at {
            fail.push(format!(
                "the C f64 closed loop differs from the reference's (metrics by {closed:.3e})"
            ));
        }
        if ref_trace.diverged_at.is_none() && t32.diverged_at.is_some() {
            fail.push("the C f32 closed loop diverged where the reference did not".to_owned());
        }
        if fail.is_empty() {
            out.push_str("  verdict: ok\n");
        } else {
            out.push_str("  verdict: FAILED\n");
            for f in &fail {
                out.push_str(&format!("    - {f}\n"));
                failures.push(format!("scenario {name}: {f}"));
            }
        }
    }
    out.push_str("generated Rust: not compiled here (it cannot be compiled at run time); it is verified step by step against the reference in gearforge's test suite (tests/generated_rust.rs)\n");
    Ok((out, failures))
}
