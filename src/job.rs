//! The main job, `gearforge run`, as data: every artefact of a model (check summary,
//! derivation reports, design, generated C and Rust, scenario traces and plots, verification)
//! as a list of files, built in memory and written by the caller in one go; and the
//! scenario runs and their text shared with `gearforge simulate`.
//!
//! Each scenario also runs at every corner of the box of the unknown parameters it leaves
//! free ([`crate::sweep::Sampling::Corners`]): a scenario's verdict is for its parameters as
//! written, and the summary says where over the box the design stops tracking.

use crate::codegen::{self, GeneratedFile};
use crate::core::control::Design;
use crate::core::reduce;
use crate::core::scenario::{Judgement, Setup};
use crate::core::sim::Trace;
use crate::verify::Verification;
use crate::{Error, Project};

use serde_json::json;

/// The trace as CSV text.
pub fn csv(trace: &Trace) -> String {
    let mut buf = Vec::new();
    // Writing into a Vec cannot fail; the CSV is ASCII.
    let _ = trace.write_csv(&mut buf);
    String::from_utf8_lossy(&buf).into_owned()
}

/// The SVG plots of a trace, titled `<model> / <scenario>`, with the run's `verdict` (its
/// limit cycle named over the input's panel).
pub fn svg(project: &Project, scenario: &str, trace: &Trace, verdict: &Judgement) -> String {
    // Each estimate's physical value of one unit (a lumped unknown's nominal value).
    let setup = project.scenario(scenario);
    let scales: Vec<f64> = setup
        .as_ref()
        .map(|s| s.design.estimates.iter().map(|e| e.scale).collect())
        .unwrap_or_default();
    let motion = setup
        .as_ref()
        .map_or(Default::default(), |s| s.design.output_motion);
    crate::plot::svg(
        trace,
        &format!("{} / {scenario}", project.name()),
        &scales,
        verdict.cycle(),
        motion,
    )
}

/// The metrics of one scenario run as `gearforge simulate` prints them, with its `verdict`.
pub fn simulation_text(name: &str, setup: &Setup, trace: &Trace, verdict: &Judgement) -> String {
    let mt = &trace.metrics;
    let mut text = format!(
        "scenario {name}: {} samples{}\n  max|e| {:.4e}, rms e {:.4e}, max|e| after {:.3} s {}\n  max|u| {:.4e}, rms u {:.4e}\n",
        mt.samples,
        trace
            .diverged_at
            .map(|t| format!(", DIVERGED at t = {t:.4} s"))
            .unwrap_or_default(),
        mt.max_abs_e,
        mt.rms_e,
        setup.cfg.settle_time,
        if mt.samples_after_settle == 0 {
            "n/a (not reached)".to_owned()
        } else {
            format!("{:.4e}", mt.max_abs_e_after_settle)
        },
        mt.max_abs_u,
        mt.rms_u,
    );
    if mt.samples_after_settle > 0 {
        let (lo, hi) = mt.u_range_after_settle;
        text.push_str(&format!(
            "  u after {:.3} s in [{lo:.4e}, {hi:.4e}]\n",
            setup.cfg.settle_time
        ));
    }
    for (i, (nm, (lo, hi))) in trace
        .estimate_names
        .iter()
        .zip(&mt.estimate_ranges)
        .enumerate()
    {
        text.push_str(&format!("  hat_{nm} in [{lo:.4e}, {hi:.4e}]"));
        // A lumped unknown is estimated as a ratio to its nominal value: its physical range too.
        match setup.design.estimates.get(i).map(|e| e.scale) {
            Some(k) if k != 1.0 => text.push_str(&format!(
                " x {k:.4e} (nominal) = [{:.4e}, {:.4e}]\n",
                lo * k,
                hi * k
            )),
            _ => text.push('\n'),
        }
    }
    text.push_str(&format!("  verdict: {verdict}\n"));
    text
}

/// Where a run that failed (lost, or holding a limit cycle) went through a coupling's gap the
/// model does not declare: the key to declare it at, so that the design checks the loop there
/// (docs/method.md 3.6, "Declared backlash"). `None` otherwise.
pub fn gap_hint(project: &Project, scenario: &str, verdict: &Judgement) -> Option<String> {
    if verdict.passed() {
        return None;
    }
    let model = project.model();
    let crate::core::model::Plant::Train(train) = &model.plant else {
        return None;
    };
    let sc = model.scenarios.get(scenario)?;
    let undeclared: Vec<String> = sc
        .backlash
        .iter()
        .filter(|b| b.width > 0.0)
        .filter(|b| {
            train
                .couplings
                .get(b.coupling.value)
                .is_some_and(|c| c.backlash.is_none())
        })
        .map(|b| {
            format!(
                "`train.couplings[{}].backlash: {:e}`",
                b.coupling.value, b.width
            )
        })
        .collect();
    (!undeclared.is_empty()).then(|| {
        format!(
            "hint: the run goes through a gap the model does not declare; with {} the design \
             checks the loop where the gap leaves part of the stiffness (docs/method.md 3.6)",
            undeclared.join(", ")
        )
    })
}

/// The design as JSON (`design.json` of `gearforge run`).
pub fn design_json(d: &Design) -> serde_json::Value {
    json!({
        "model": d.model,
        "order": d.order,
        "surface": d.surface,
        "beta": d.beta,
        "switching": format!("{:?}", d.switching).to_lowercase(),
        "width": d.width,
        "sample_time": d.sample_time,
        "actuator_limit": d.actuator_limit,
        "fault_output": d.fault_output.keyword(),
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
        "rationale": d.rationale.iter().map(|c| json!({
            "quantity": c.quantity, "value": c.value, "rule": c.rule,
        })).collect::<Vec<_>>(),
        "warnings": d.warnings.iter().map(ToString::to_string).collect::<Vec<_>>(),
    })
}

fn pretty(v: &serde_json::Value) -> String {
    let mut s = serde_json::to_string_pretty(v).unwrap_or_default();
    s.push('\n');
    s
}

/// Everything `gearforge run` produces.
#[derive(Debug)]
pub struct Job {
    /// The files, with paths relative to the output folder.
    pub files: Vec<GeneratedFile>,
    /// The summary printed (and written as `summary.txt`).
    pub summary: String,
    /// The verification of the generated C and of the design; the files record it either way.
    pub verification: Verification,
    /// The first scenario replayed on the emulated Cortex-M4F when its tools are installed
    /// (`None` without them): `Err` with the reason when it could not be built or run.
    pub target: Option<Result<crate::target::TargetVerification, String>>,
    /// Each scenario at the corners of the box of its free unknown parameters, in scenario
    /// order.
    pub corners: Vec<Corners>,
    /// With the gap plan, each scenario as written run again with its readings perturbed
    /// ([`perturbed_runs`]), in scenario order; empty otherwise.
    pub perturbed: Vec<Perturbed>,
}

/// How many perturbed replays `run` makes of each scenario of a gap-plan design.
pub const PERTURBED_SEEDS: u64 = 3;

/// The perturbation of the load's reading in those replays, as a share of its encoder's count
/// (uniform, added before the rounding).
pub const PERTURBATION: f64 = 0.01;

/// One scenario as written, run again with its readings perturbed by far less than a count:
/// the gap plan's crossings and knocks meet the flanks at velocities the counts decide sample
/// by sample, so one trajectory need not speak for its neighbours (docs/method.md 3.7,
/// "Equally good trajectories").
#[derive(Debug)]
pub struct Perturbed {
    /// The scenario.
    pub scenario: String,
    /// One run per seed, or why there are none.
    pub runs: Result<Vec<crate::sweep::SweepRun>, String>,
}

impl Perturbed {
    /// The replays that miss the scenario's acceptance.
    pub fn lost(&self) -> usize {
        missed(&self.runs)
    }

    /// The summary's line: how many replays meet the acceptance, and the worst.
    fn line(&self) -> String {
        runs_line(&self.runs, "", |w| format!("; worst: {}", w.verdict))
    }
}

/// "k of n `what`meet the acceptance" followed by `worst_text` of the worst run ([`worst`]),
/// or why the runs were not made.
fn runs_line(
    runs: &Result<Vec<crate::sweep::SweepRun>, String>,
    what: &str,
    worst_text: impl Fn(&crate::sweep::SweepRun) -> String,
) -> String {
    let runs = match runs {
        Err(why) => return why.clone(),
        Ok(r) => r,
    };
    let missing = runs.iter().filter(|r| !r.passed).count();
    let mut line = format!(
        "{} of {} {what}meet the acceptance",
        runs.len() - missing,
        runs.len()
    );
    if let Some(w) = worst(runs) {
        line.push_str(&worst_text(w));
    }
    line
}

/// How many of `runs` miss their scenario's acceptance (none where they were not run).
fn missed(runs: &Result<Vec<crate::sweep::SweepRun>, String>) -> usize {
    runs.as_ref()
        .map_or(0, |r| r.iter().filter(|r| !r.passed).count())
}

/// The worst of `runs`: of those that miss the acceptance where any does (for a scenario that
/// expects to diverge, a run that tracks), the largest error after settling, a diverged run
/// the worst whatever its error before it diverged.
fn worst(runs: &[crate::sweep::SweepRun]) -> Option<&crate::sweep::SweepRun> {
    let failing = runs.iter().any(|r| !r.passed);
    runs.iter()
        .filter(|r| !failing || !r.passed)
        .max_by(|a, b| {
            (a.diverged_at.is_some(), a.max_abs_e_after_settle)
                .partial_cmp(&(b.diverged_at.is_some(), b.max_abs_e_after_settle))
                .unwrap_or(std::cmp::Ordering::Equal)
        })
}

/// Scenario `name` as written, once per seed of [`PERTURBED_SEEDS`], with uniform noise of
/// [`PERTURBATION`] of a count added to the load's reading before the rounding; or why not (a
/// scenario that already perturbs its readings).
pub fn perturbed_runs(
    project: &Project,
    d: &reduce::Derivation,
    name: &str,
) -> Result<Vec<crate::sweep::SweepRun>, String> {
    let m = project.model();
    let design = project.design().map_err(|e| e.to_string())?;
    let Some(plan) = &design.gap_plan else {
        return Err("not run: no gap plan".to_owned());
    };
    match m.scenarios.get(name) {
        None => return Err(format!("not run: no scenario `{name}`")),
        Some(s) if s.measurement_noise.is_some() => {
            return Err("not run: the scenario perturbs its readings itself".to_owned());
        }
        Some(_) => {}
    }
    use rayon::prelude::*;
    (1..=PERTURBED_SEEDS)
        .into_par_iter()
        .map(|seed| {
            let mut tried = m.clone();
            if let Some(s) = tried.scenarios.get_mut(name) {
                s.measurement_noise = Some(crate::core::model::Noise {
                    kind: crate::core::model::NoiseKind::Uniform,
                    bound: PERTURBATION * plan.load_resolution,
                    seed,
                });
            }
            let sampling = crate::sweep::Sampling::Uniform { runs: 1, seed: 0 };
            crate::sweep::sweep(&tried, d, name, sampling, None)
                .map_err(|e| format!("not run: {e}"))?
                .runs
                .into_iter()
                .next()
                .ok_or_else(|| "not run: no run".to_owned())
        })
        .collect()
}

/// The most corners `run` checks a scenario at (six free unknown parameters); `sweep
/// --corners` takes up to [`crate::sweep::MAX_CORNER_PARAMETERS`].
pub const RUN_CORNERS: usize = 64;

/// One scenario run at every corner of the box of the unknown parameters it leaves free.
#[derive(Debug)]
pub struct Corners {
    /// The scenario.
    pub scenario: String,
    /// The corner runs (the scenario as written left out), or why there are none: every
    /// unknown parameter given by the scenario, or more than [`RUN_CORNERS`] corners.
    pub runs: Result<Vec<crate::sweep::SweepRun>, String>,
    /// Where a corner loses the loop: the first larger switching margin with which neither
    /// the scenario as written nor any corner does ([`margin_remedy`]).
    pub remedy: Option<MarginRemedy>,
}

/// The switching margins (beta / delta_d) `run` tries, in turn, where a scenario loses the
/// loop at a corner of the box: a knock through a gap can throw s out of its layer for good,
/// and a larger reaching gain brings it back (with the default layer, 2 beta T_s wide, the
/// law inside it is unchanged).
pub const REMEDY_MARGINS: [f64; 3] = [4.0, 6.0, 8.0];

/// A switching margin with which a scenario loses the loop nowhere in the box.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct MarginRemedy {
    /// `controller.switching.margin`.
    pub margin: f64,
    /// How many corners then meet the scenario's acceptance.
    pub meet: usize,
    /// Of how many.
    pub corners: usize,
}

impl std::fmt::Display for MarginRemedy {
    /// The hint `run` and `sweep --corners` print.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "hint: with `controller.switching.margin: {}` (beta = {} x delta_d) neither the \
             scenario nor any corner loses the loop; {} of {} corners then meet the acceptance",
            self.margin, self.margin, self.meet, self.corners
        )
    }
}

/// The first of [`REMEDY_MARGINS`] above the model's margin with which scenario `name`, as
/// written and at every corner of the box, keeps the loop (a limit cycle or a transient may
/// remain), where some of `runs` lost it; `None` where none lost it, where the model fixes
/// beta itself (`controller.switching.gain`), or where no margin tried does.
pub fn margin_remedy(
    project: &Project,
    d: &reduce::Derivation,
    name: &str,
    runs: &[crate::sweep::SweepRun],
) -> Option<MarginRemedy> {
    if !runs.iter().any(|r| r.lost) {
        return None;
    }
    let m = project.model();
    let spec = m.controller.as_ref()?;
    if spec.switching.gain.is_some() {
        return None;
    }
    let current = spec
        .switching
        .margin
        .as_ref()
        .map_or(crate::core::control::SWITCHING_MARGIN, |l| l.value);
    REMEDY_MARGINS
        .iter()
        .filter(|margin| **margin > current)
        .find_map(|margin| {
            let mut tried = m.clone();
            tried.controller.as_mut()?.switching.margin = Some(crate::core::model::Located {
                value: *margin,
                loc: spec.loc,
            });
            let all = crate::sweep::sweep(&tried, d, name, crate::sweep::Sampling::Corners, None)
                .ok()?
                .runs;
            (!all.iter().any(|r| r.lost)).then(|| MarginRemedy {
                margin: *margin,
                meet: all.iter().skip(1).filter(|r| r.passed).count(),
                corners: all.len().saturating_sub(1),
            })
        })
}

impl Corners {
    /// The corner runs that miss the scenario's acceptance.
    pub fn lost(&self) -> usize {
        missed(&self.runs)
    }

    /// The summary's line: how many corners track, and the worst: of the runs that miss the
    /// acceptance where any does (for a scenario that expects to diverge, a run that tracks).
    fn line(&self) -> String {
        runs_line(&self.runs, "corners ", |w| {
            format!("; worst at {}: {}", w.parameters_text(4), w.verdict)
        })
    }
}

impl Job {
    /// The target replay's failures that fail the job: a replay that differs from the host,
    /// or one that could not be built or run. A step over the chip's budget is reported, not
    /// failed: `run` names no chip (`verify --target` does, and refuses it).
    pub fn target_failures(&self) -> Vec<String> {
        match &self.target {
            None => Vec::new(),
            Some(Err(e)) => vec![format!("the replay on the Cortex-M4F: {e}")],
            Some(Ok(tv)) => tv.mismatches(),
        }
    }

    /// Whether the verification passed and the target replay, when run, matched.
    pub fn passed(&self) -> bool {
        self.verification.passed() && self.target_failures().is_empty()
    }
}

/// The first scenario of `project` replayed on the Cortex-M4F, when `arm-none-eabi-gcc` and
/// `qemu-system-arm` answer `--version`.
fn target_replay(project: &Project) -> Option<Result<crate::target::TargetVerification, String>> {
    let t = crate::target::find("cortex-m4f")?;
    let answers = |program: &str| {
        std::process::Command::new(program)
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success())
    };
    if !(answers(t.cc) && answers(t.qemu)) {
        return None;
    }
    let first = project.scenario_names().into_iter().next()?;
    Some(crate::target::verify(project, Some(&first), t).map_err(|e| e.to_string()))
}

/// Scenario `name` at every corner of the box of the unknown parameters it leaves free (the
/// run as written left out), or why not.
fn corner_runs(
    project: &Project,
    d: &reduce::Derivation,
    name: &str,
) -> Result<Vec<crate::sweep::SweepRun>, String> {
    let m = project.model();
    match crate::sweep::planned_runs(m, name, crate::sweep::Sampling::Corners) {
        Err(why) => Err(format!("not run: {why}")),
        Ok(1) => Err("every unknown parameter given by the scenario".to_owned()),
        Ok(n) if n > 1 + RUN_CORNERS => Err(format!(
            "not run: {} corners, more than `run` takes ({RUN_CORNERS}); `gearforge sweep \
             --corners` runs them",
            n - 1
        )),
        Ok(_) => crate::sweep::sweep(m, d, name, crate::sweep::Sampling::Corners, None)
            .map(|r| r.runs.into_iter().skip(1).collect())
            .map_err(|e| format!("not run: {e}")),
    }
}

/// Builds every artefact of `project` in memory. The stages `check` runs come first; code
/// generation's checks are the generation of the files themselves.
pub fn run(project: &Project) -> Result<Job, Error> {
    let check = project.check()?.to_string();
    let d = project.derivation()?;
    let design = project.design()?;
    let mut files = Vec::new();
    let mut file = |name: String, contents: String| files.push(GeneratedFile { name, contents });
    file("check.txt".into(), check.clone());
    file("derivation.txt".into(), reduce::to_text(d));
    file("derivation.json".into(), reduce::to_json(d));
    file("derivation.tex".into(), reduce::to_latex(d));
    file("design.json".into(), pretty(&design_json(design)));
    file("design.txt".into(), design.explain());
    for backend in codegen::backends() {
        for &precision in codegen::precisions(design) {
            for f in crate::generate(project, *backend, precision)? {
                let dir = format!("{}/{}", backend.name(), precision.name());
                file(format!("{dir}/{}", f.name), f.contents);
            }
        }
    }
    let mut runs = Vec::new();
    for name in project.scenario_names() {
        let (setup, trace) = crate::simulate(project, &name, None)?;
        file(format!("scenarios/{name}.csv"), csv(&trace));
        let verdict = setup.judge(&trace);
        file(
            format!("scenarios/{name}.svg"),
            svg(project, &name, &trace, &verdict),
        );
        runs.push((name, trace, verdict));
    }
    let corners: Vec<Corners> = project
        .scenario_names()
        .into_iter()
        .map(|name| {
            let runs = corner_runs(project, d, &name);
            let remedy = runs
                .as_ref()
                .ok()
                .and_then(|r| margin_remedy(project, d, &name, r));
            Corners {
                runs,
                remedy,
                scenario: name,
            }
        })
        .collect();
    let perturbed: Vec<Perturbed> = if design.gap_plan.is_some() {
        project
            .scenario_names()
            .into_iter()
            .map(|name| Perturbed {
                runs: perturbed_runs(project, d, &name),
                scenario: name,
            })
            .collect()
    } else {
        Vec::new()
    };
    let verification = crate::verify::verify(project, None)?;
    file("verify.txt".into(), verification.to_string());
    let target = target_replay(project);
    match &target {
        Some(Ok(tv)) => file("target_cortex-m4f.txt".into(), tv.to_string()),
        Some(Err(e)) => file("target_cortex-m4f.txt".into(), format!("{e}\n")),
        None => {}
    }
    let scenarios: Vec<serde_json::Value> = runs
        .iter()
        .zip(&corners)
        .map(|((name, trace, verdict), c)| {
            json!({
                "scenario": name,
                "diverged_at": trace.diverged_at,
                "metrics": trace.metrics,
                "passed": verdict.passed(),
                "verdict": verdict.to_string(),
                "limit_cycle": verdict.cycle(),
                "corners": match &c.runs {
                    Ok(r) => json!(r),
                    Err(why) => json!({ "not_run": why }),
                },
                "corner_remedy": c.remedy,
                "perturbed": perturbed.iter().find(|p| &p.scenario == name).map(|p| match &p.runs {
                    Ok(r) => json!(r),
                    Err(why) => json!({ "not_run": why }),
                }),
            })
        })
        .collect();
    let summary = json!({
        "model": project.name(),
        "file": project.file(),
        "order": d.normal_form.order,
        "lumped": d.normal_form.lumped.iter().map(|l| json!({"name": l.name, "expr": l.expr.to_string()})).collect::<Vec<_>>(),
        "estimates": design.estimates.iter().map(|e| e.name.clone()).collect::<Vec<_>>(),
        "scenarios": scenarios,
        "verification": if verification.passed() { "ok" } else { "failed" },
        "target_cortex_m4f": match &target {
            None => json!("not run"),
            Some(Err(e)) => json!({ "error": e }),
            Some(Ok(tv)) => json!({
                "bit_identical": tv.mismatches().is_empty(),
                "fits_sample_time": tv.over_budget().is_empty(),
                "instructions_per_step": tv.replays.iter().map(|r| json!({
                    "precision": r.report.precision.name(),
                    "instructions": r.report.instructions,
                })).collect::<Vec<_>>(),
            }),
        },
    });
    file("summary.json".into(), pretty(&summary));
    let mut text = check;
    text.push_str("\nclosed loop (reference controller):\n");
    for (name, trace, verdict) in &runs {
        let mt = &trace.metrics;
        text.push_str(&format!(
            "  {name:<22} max|e| {:.3e}  max|e| after settling {:.3e}  max|u| {:.3e}{}\n",
            mt.max_abs_e,
            mt.max_abs_e_after_settle,
            mt.max_abs_u,
            if trace.diverged_at.is_none() {
                ""
            } else {
                "  DIVERGED"
            },
        ));
        text.push_str(&format!("  {:<22} {verdict}\n", ""));
        if let Some(h) = gap_hint(project, name, verdict) {
            text.push_str(&format!("  {:<22} {h}\n", ""));
        }
    }
    text.push_str(
        "at the corners of the parameter box (each scenario with the unknown parameters it \
         leaves free at the ends of their ranges; `gearforge sweep --corners`):\n",
    );
    for c in &corners {
        text.push_str(&format!("  {:<22} {}\n", c.scenario, c.line()));
        if let Some(r) = &c.remedy {
            text.push_str(&format!("  {:<22} {r}\n", ""));
        }
    }
    let lost: Vec<&str> = corners
        .iter()
        .filter(|c| c.lost() > 0)
        .map(|c| c.scenario.as_str())
        .collect();
    if !lost.is_empty() {
        text.push_str(&format!(
            "warning: the acceptance fails at a corner of the parameter box in {}: {} (tracking \
             lost, a limit cycle, or a divergence the scenario expects that does not come; the \
             verdicts above are for each scenario's parameters as written)\n",
            crate::pipeline::plural_scenarios(lost.len()),
            lost.join(", ")
        ));
    }
    if !perturbed.is_empty() {
        text.push_str(&format!(
            "with the load's reading perturbed by up to {} of a count before its rounding ({} \
             seeds; the gap plan's knocks and crossings turn on single counts):\n",
            PERTURBATION, PERTURBED_SEEDS
        ));
        for p in &perturbed {
            text.push_str(&format!("  {:<22} {}\n", p.scenario, p.line()));
        }
        let fragile: Vec<&str> = perturbed
            .iter()
            .filter(|p| p.lost() > 0)
            .map(|p| p.scenario.as_str())
            .collect();
        if !fragile.is_empty() {
            text.push_str(&format!(
                "warning: the acceptance fails with the readings perturbed in {}: {} (the \
                 verdicts above are one trajectory among equally good ones)\n",
                crate::pipeline::plural_scenarios(fragile.len()),
                fragile.join(", ")
            ));
        }
    }
    if verification.passed() {
        let f32 = match codegen::f32_refusal(design) {
            None => "f32 within its bounds".to_owned(),
            Some(why) => format!("f32 not generated: {why}"),
        };
        text.push_str(&format!(
            "verification: ok (generated C f64 bit-identical, {f32}, every scenario meets its acceptance)\n"
        ));
    } else {
        text.push_str("verification: FAILED\n");
        for f in verification.failures() {
            text.push_str(&format!("  - {f}\n"));
        }
    }
    text.push_str(&target_summary(&target));
    file("summary.txt".into(), text.clone());
    Ok(Job {
        files,
        summary: text,
        verification,
        target,
        corners,
        perturbed,
    })
}

/// The summary's lines on the target replay.
fn target_summary(target: &Option<Result<crate::target::TargetVerification, String>>) -> String {
    let Some(t) = crate::target::find("cortex-m4f") else {
        return String::new();
    };
    match target {
        None => format!(
            "target {}: not run ({} or {} missing; Debian packages: {})\n",
            t.name, t.cc, t.qemu, t.packages
        ),
        Some(Err(e)) => format!("target {}: FAILED: {e}\n", t.name),
        Some(Ok(tv)) => {
            let mut out = String::new();
            let scenario = tv.replays.first().map_or("", |r| r.scenario.as_str());
            let identical = tv.mismatches().is_empty();
            out.push_str(&format!(
                "target {} (scenario {scenario}): {}\n",
                t.name,
                if identical {
                    "bit-identical to the host"
                } else {
                    "FAILED: the replay differs from the host"
                }
            ));
            for r in &tv.replays {
                let p = &r.report;
                out.push_str(&format!(
                    "  {} {:.0} instructions per step, {:.1} % of the sample time on {}{}\n",
                    p.precision.name(),
                    p.instructions,
                    100.0 * p.step_time(t) / tv.sample_time,
                    t.part,
                    if p.soft_float {
                        " (f64 in software)"
                    } else {
                        ""
                    }
                ));
            }
            for p in tv.over_budget() {
                out.push_str(&format!(
                    "  warning: {} does not fit the sample time on {} (`gearforge verify MODEL --target {}` refuses it)\n",
                    p.precision.name(),
                    t.part,
                    t.name
                ));
            }
            out
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn run_leaves_a_box_of_more_than_64_corners_to_sweep() {
        // Seven unknown coefficients: 128 corners, named and not run.
        let yaml = r#"
name: wide
description: "seven unknowns"
parameters:
  a0: { nominal: 0, range: [-1, 1] }
  a1: { nominal: 0, range: [-1, 1] }
  a2: { nominal: 0, range: [-1, 1] }
  a3: { nominal: 0, range: [-1, 1] }
  a4: { nominal: 0, range: [-1, 1] }
  a5: { nominal: 0, range: [-1, 1] }
  g: { nominal: 1, range: [0.5, 2] }
normal_form: { order: 6, theta_f: [a0, a1, a2, a3, a4, a5], theta_g: g }
disturbance: { bound: 0.1 }
controller: { bandwidth: 5, sample_time: 1.0e-3 }
scenarios:
  s: { duration: 1, reference: { kind: sine, amplitude: 1, frequency: 1 } }
"#;
        let p = crate::Project::from_bytes(yaml.as_bytes(), "wide.yaml").expect("loads");
        let d = p.derivation().expect("derives");
        let e = super::corner_runs(&p, d, "s").expect_err("not run");
        assert_eq!(
            e,
            "not run: 128 corners, more than `run` takes (64); `gearforge sweep --corners` runs them"
        );
    }
}

#[cfg(test)]
mod corner_lines {
    use super::Corners;
    use crate::sweep::SweepRun;

    fn run(index: usize, error: f64, passed: bool, verdict: &str) -> SweepRun {
        SweepRun {
            index,
            parameters: vec![("m".to_owned(), index as f64)],
            max_abs_e_after_settle: error,
            max_abs_e: error,
            max_abs_u: 1.0,
            diverged_at: None,
            passed,
            lost: !passed,
            verdict: verdict.to_owned(),
        }
    }

    #[test]
    fn the_worst_corner_is_one_that_misses_the_acceptance_where_any_does() {
        // A scenario that expects to diverge: the corners that lose tracking meet it, with the
        // larger errors; the one that tracks misses it, and the line names that one.
        let corners = Corners {
            scenario: "bellows".to_owned(),
            runs: Ok(vec![
                run(1, 1.2e-2, true, "loses tracking, as expected"),
                run(2, 1.4e-4, false, "expected to lose tracking, but tracked"),
                run(3, 3.0e-3, true, "loses tracking, as expected"),
            ]),
            remedy: None,
        };
        let line = corners.line();
        assert!(
            line.starts_with("2 of 3 corners meet the acceptance; worst at m = 2")
                && line.ends_with("expected to lose tracking, but tracked"),
            "{line}"
        );
        // Where every corner meets it, the worst is the largest error.
        let corners = Corners {
            runs: Ok(vec![run(1, 1.0e-4, true, "a"), run(2, 2.0e-4, true, "b")]),
            ..corners
        };
        assert!(corners.line().ends_with("b"), "{}", corners.line());
    }
}
