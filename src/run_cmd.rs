//! `gearforge run MODEL --out DIR`: the main job, end to end.
//!
//! Everything is built in a staging folder beside DIR and moved into place only when every
//! stage succeeded, so a failed run leaves DIR as it was.

use super::Failure;
use gearforge::codegen::{self, Lang, Precision, Provenance};
use gearforge::core::control::Design;
use gearforge::core::model::Model;
use gearforge::core::reduce::{self, Derivation};
use serde_json::json;
use std::path::{Path, PathBuf};

fn io_fail(what: String) -> impl Fn(std::io::Error) -> Failure {
    move |e| Failure {
        cause: what.clone(),
        details: vec![e.to_string()],
    }
}

fn design_json(d: &Design) -> serde_json::Value {
    json!({
        "model": d.model,
        "order": d.order,
        "surface": d.surface,
        "beta": d.beta,
        "switching": format!("{:?}", d.switching).to_lowercase(),
        "width": d.width,
        "sample_time": d.sample_time,
        "actuator_limit": d.actuator_limit,
        "sigma": d.sigma,
        "projection": d.projection,
        "structure": format!("{:?}", d.structure).to_lowercase(),
        "known_f": d.known_f,
        "known_g": d.known_g,
        "estimates": d.estimates.iter().map(|e| json!({
            "name": e.name, "initial": e.initial, "nominal": e.nominal,
            "lo": e.lo, "hi": e.hi, "scale": e.scale,
        })).collect::<Vec<_>>(),
        "regressor": d.regressor,
        "input_regressor": d.input_regressor,
        "gain": d.gain,
        "g_bounds": [d.g_bounds.0, d.g_bounds.1],
    })
}

struct Staging {
    root: PathBuf,
    files: Vec<String>,
}

impl Staging {
    fn write(&mut self, rel: &str, bytes: &[u8]) -> Result<(), Failure> {
        let path = self.root.join(rel);
        if let Some(p) = path.parent() {
            std::fs::create_dir_all(p)
                .map_err(io_fail(format!("cannot create {}", p.display())))?;
        }
        std::fs::write(&path, bytes)
            .map_err(io_fail(format!("cannot write {}", path.display())))?;
        self.files.push(rel.to_owned());
        Ok(())
    }
}

/// Moves the staging folder to `out`, replacing what was there.
fn commit(stage: &Path, out: &Path) -> Result<(), Failure> {
    let old = out.with_file_name(format!(
        ".{}.gearforge-old",
        out.file_name()
            .map(|n| n.to_string_lossy())
            .unwrap_or_default()
    ));
    let _ = std::fs::remove_dir_all(&old);
    if out.exists() {
        std::fs::rename(out, &old).map_err(io_fail(format!("cannot replace {}", out.display())))?;
    }
    if let Err(e) = std::fs::rename(stage, out) {
        let _ = std::fs::rename(&old, out);
        return Err(io_fail(format!("cannot write {}", out.display()))(e));
    }
    let _ = std::fs::remove_dir_all(&old);
    Ok(())
}

pub(super) fn run(
    path: &Path,
    m: &Model,
    d: &Derivation,
    check_summary: String,
    out: &Path,
) -> Result<String, Failure> {
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .filter(|n| !n.is_empty() && n != "." && n != "..")
        .ok_or_else(|| Failure {
            cause: format!("--out {} must name a folder", out.display()),
            details: vec![],
        })?;
    let parent = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent)
        .map_err(io_fail(format!("cannot create {}", parent.display())))?;
    let stage_root = parent.join(format!(".{name}.gearforge-stage"));
    let _ = std::fs::remove_dir_all(&stage_root);
    let mut stage = Staging {
        root: stage_root.clone(),
        files: Vec::new(),
    };
    let result = build(path, m, d, check_summary, &mut stage);
    match result {
        Ok(summary) => {
            commit(&stage_root, out)?;
            let mut report = summary;
            report.push_str(&format!(
                "\nwrote {} files into {}\n",
                stage.files.len(),
                out.display()
            ));
            for f in &stage.files {
                report.push_str(&format!("  {}\n", out.join(f).display()));
            }
            Ok(report)
        }
        Err(e) => {
            let _ = std::fs::remove_dir_all(&stage_root);
            Err(e)
        }
    }
}

fn build(
    path: &Path,
    m: &Model,
    d: &Derivation,
    check_summary: String,
    stage: &mut Staging,
) -> Result<String, Failure> {
    stage.write("check.txt", check_summary.as_bytes())?;
    stage.write("derivation.txt", reduce::to_text(d).as_bytes())?;
    stage.write("derivation.json", reduce::to_json(d).as_bytes())?;
    stage.write("derivation.tex", reduce::to_latex(d).as_bytes())?;
    let design = super::generate_cmd::design(m, d)?;
    let mut dj = serde_json::to_string_pretty(&design_json(&design)).unwrap_or_default();
    dj.push('\n');
    stage.write("design.json", dj.as_bytes())?;

    let yaml = std::fs::read(path).map_err(io_fail(format!("cannot read {}", path.display())))?;
    let prov = Provenance::new(
        env!("CARGO_PKG_VERSION"),
        &path.display().to_string(),
        &yaml,
    );
    for (lang, precision, dir) in [
        (Lang::C, Precision::F64, "c/f64"),
        (Lang::C, Precision::F32, "c/f32"),
        (Lang::Rust, Precision::F64, "rust/f64"),
        (Lang::Rust, Precision::F32, "rust/f32"),
    ] {
        let files = codegen::generate(&design, lang, precision, &prov).map_err(|e| Failure {
            cause: format!("cannot generate code for model `{}`", m.name.value),
            details: vec![e.to_string()],
        })?;
        for f in files {
            stage.write(&format!("{dir}/{}", f.name), f.contents.as_bytes())?;
        }
    }

    let mut scenarios = Vec::new();
    for name in m.scenarios.keys() {
        let (_, trace) = super::run_scenario(m, d, name, None)?;
        let csv = super::csv_bytes(&trace)?;
        stage.write(&format!("scenarios/{name}.csv"), &csv)?;
        let svg = gearforge::plot::svg(&trace, &format!("{} / {name}", m.name.value));
        stage.write(&format!("scenarios/{name}.svg"), svg.as_bytes())?;
        scenarios.push(json!({
            "scenario": name,
            "diverged_at": trace.diverged_at,
            "metrics": trace.metrics,
        }));
    }

    let (verify_text, failures) = super::generate_cmd::verify_report(m, d, None)?;
    stage.write("verify.txt", verify_text.as_bytes())?;
    if !failures.is_empty() {
        eprint!("{verify_text}");
        return Err(super::generate_cmd::verification_failed(m, failures));
    }
    let summary = json!({
        "model": m.name.value,
        "file": path.display().to_string(),
        "order": d.normal_form.order,
        "lumped": d.normal_form.lumped.iter().map(|l| json!({"name": l.name, "expr": l.expr.to_string()})).collect::<Vec<_>>(),
        "estimates": design.estimates.iter().map(|e| e.name.clone()).collect::<Vec<_>>(),
        "scenarios": scenarios,
        "verification": "ok",
    });
    let mut sj = serde_json::to_string_pretty(&summary).unwrap_or_default();
    sj.push('\n');
    stage.write("summary.json", sj.as_bytes())?;
    let mut text = check_summary;
    text.push_str("\nclosed loop (reference controller):\n");
    for s in &scenarios {
        let mt = &s["metrics"];
        text.push_str(&format!(
            "  {:<22} max|e| {:.3e}  max|e| after settling {:.3e}  max|u| {:.3e}{}\n",
            s["scenario"].as_str().unwrap_or(""),
            mt["max_abs_e"].as_f64().unwrap_or(f64::NAN),
            mt["max_abs_e_after_settle"].as_f64().unwrap_or(f64::NAN),
            mt["max_abs_u"].as_f64().unwrap_or(f64::NAN),
            if s["diverged_at"].is_null() {
                ""
            } else {
                "  DIVERGED"
            },
        ));
    }
    text.push_str("SIL verification: ok (generated C f64 bit-identical, f32 within its bounds)\n");
    stage.write("summary.txt", text.as_bytes())?;
    Ok(text)
}
