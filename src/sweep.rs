//! Parallel scenario runs: one scenario over many samples of the unknown parameters (uniform
//! over their ranges, or every corner of their box) and noise seeds, on all cores.
//!
//! ```no_run
//! # let m = gearforge::core::model::load(std::path::Path::new("models/two_wheel.yaml")).unwrap();
//! # let d = gearforge::core::reduce::derive(&m).unwrap();
//! use gearforge::sweep::{Sampling, sweep};
//! let report = sweep(&m, &d, "sine", Sampling::Uniform { runs: 64, seed: 1 }, None).unwrap();
//! assert_eq!(report.runs.len(), 64);
//! // The scenario as written, then the 2^p corners of the p unknown parameters it leaves free.
//! let corners = sweep(&m, &d, "sine", Sampling::Corners, None).unwrap();
//! ```

use gearforge_core::model::Model;
use gearforge_core::reduce::Derivation;
use gearforge_core::scenario;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::time::Instant;

/// One run of a sweep.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SweepRun {
    /// Run index.
    pub index: usize,
    /// The true values of the unknown parameters in this run.
    pub parameters: Vec<(String, f64)>,
    /// max |e| after the settling time.
    pub max_abs_e_after_settle: f64,
    /// max |e| over the run.
    pub max_abs_e: f64,
    /// max |u|.
    pub max_abs_u: f64,
    /// When the run diverged, if it did.
    pub diverged_at: Option<f64>,
    /// Whether the run meets the scenario's acceptance.
    pub passed: bool,
    /// Whether it lost the loop: diverged, ran away, saturated, or over its bound to the end
    /// (not a limit cycle, a transient, or a divergence the scenario expects).
    pub lost: bool,
    /// The verdict on the run, in words.
    pub verdict: String,
}

impl SweepRun {
    /// The run's true parameters as `name = value` with `digits` digits after the point, or
    /// "as written" for run 0.
    pub fn parameters_text(&self, digits: usize) -> String {
        if self.parameters.is_empty() {
            return "as written".to_owned();
        }
        self.parameters
            .iter()
            .map(|(p, v)| format!("{p} = {v:.digits$e}"))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// The whole sweep.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SweepReport {
    /// The scenario.
    pub scenario: String,
    /// Every run, in index order.
    pub runs: Vec<SweepRun>,
    /// Simulated seconds over all runs.
    pub simulated_seconds: f64,
    /// Wall-clock seconds of the parallel part.
    pub wall_seconds: f64,
    /// Worker threads used.
    pub threads: usize,
}

/// How a sweep chooses the true parameter values of its runs (run 0 is always the scenario as
/// written).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sampling {
    /// `runs` runs, each unknown parameter drawn uniformly over its range from `seed`.
    Uniform {
        /// The number of runs, run 0 included.
        runs: usize,
        /// The seed of the draws.
        seed: u64,
    },
    /// Every corner of the box of the unknown parameters the scenario does not give a true
    /// value: 2^p runs after run 0 for p > 0 such parameters ([`MAX_CORNER_PARAMETERS`] at most),
    /// run 0 alone for none.
    Corners,
}

/// The most free unknown parameters a corner sweep takes (2^10 = 1024 corners).
pub const MAX_CORNER_PARAMETERS: usize = 10;

/// SplitMix64: the run's parameter sample is a function of (seed, index) only, so a sweep is
/// reproducible whatever the number of threads.
fn unit(seed: u64, index: u64, k: u64) -> f64 {
    let mut z = seed
        .wrapping_add(index.wrapping_mul(0x9E37_79B9_7F4A_7C15))
        .wrapping_add(k.wrapping_mul(0xD1B5_4A32_D192_ED03));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

/// The number of runs a sweep of a scenario that leaves `free` unknown parameters free makes:
/// `Err` when a corner sweep has more than [`MAX_CORNER_PARAMETERS`].
pub fn run_count(sampling: Sampling, free: usize) -> Result<usize, String> {
    match sampling {
        Sampling::Uniform { runs, .. } => Ok(runs),
        Sampling::Corners if free > MAX_CORNER_PARAMETERS => Err(format!(
            "{free} unknown parameters are free in this scenario: their box has 2^{free} corners, \
             more than a corner sweep takes (2^{MAX_CORNER_PARAMETERS}); sample it with `--runs`"
        )),
        // With every unknown given, the box is the point written.
        Sampling::Corners if free == 0 => Ok(1),
        Sampling::Corners => Ok(1 + (1usize << free)),
    }
}

/// The unknown parameters scenario `name` leaves free (gives no true value), in draw order:
/// (draw index among all unknown parameters, name, lower bound, upper bound).
fn free_unknowns(m: &Model, name: &str) -> Result<Vec<(usize, String, f64, f64)>, String> {
    let written = &m
        .scenarios
        .get(name)
        .ok_or_else(|| format!("no scenario `{name}`"))?
        .truth;
    // A parameter the scenario gives a true value keeps it (and, in a uniform sweep, its draw
    // index, so that the other draws do not depend on it).
    Ok(m.parameters
        .values()
        .filter(|p| !p.is_known())
        .enumerate()
        .filter(|(_, p)| !written.contains_key(&p.name.value))
        .map(|(k, p)| {
            let (lo, hi) = p.range();
            (k, p.name.value.clone(), lo, hi)
        })
        .collect())
}

/// The number of runs [`sweep`] makes of scenario `name`, or why it cannot.
pub fn planned_runs(m: &Model, name: &str, sampling: Sampling) -> Result<usize, String> {
    run_count(sampling, free_unknowns(m, name)?.len())
}

/// Runs scenario `name` with the unknown parameters the scenario does not give a true value
/// drawn as `sampling` says (run 0 uses the scenario as written), and the noise seeds offset by
/// the run index. `progress` is called after each finished run with the number finished so far.
pub fn sweep(
    m: &Model,
    d: &Derivation,
    name: &str,
    sampling: Sampling,
    progress: Option<&(dyn Fn(usize) + Sync)>,
) -> Result<SweepReport, String> {
    // The design is computed once, here (failing early with the scenario's own error); each
    // run only rebuilds the plant at its true parameter values.
    let base = scenario::setup(m, d, name).map_err(|e| e.to_string())?;
    let unknown = free_unknowns(m, name)?;
    let runs = run_count(sampling, unknown.len())?;
    let done = std::sync::atomic::AtomicUsize::new(0);
    let start = Instant::now();
    let results: Vec<Result<(SweepRun, f64), String>> = (0..runs)
        .into_par_iter()
        .map(|i| {
            let mut parameters = Vec::new();
            let mut setup = if i == 0 {
                base.clone()
            } else {
                let mut overrides = BTreeMap::new();
                for (bit, (k, p, lo, hi)) in unknown.iter().enumerate() {
                    let x = match sampling {
                        Sampling::Uniform { seed, .. } => {
                            lo + (hi - lo) * unit(seed, i as u64, *k as u64)
                        }
                        // Run i is corner i - 1: bit j of it picks the j-th free parameter's end.
                        Sampling::Corners if (i - 1) >> bit & 1 == 1 => *hi,
                        Sampling::Corners => *lo,
                    };
                    overrides.insert(p.clone(), x);
                    parameters.push((p.clone(), x));
                }
                base.with_truth(&overrides)
                    .map_err(|e| e.to_string())?
                    .with_seed_offset(i as u64)
            };
            // Recorded as `simulate` records (at most about 20,000 rows): the verdict's checks
            // on the recorded samples (u held at the limit, a limit cycle) see the run.
            let samples = (setup.cfg.duration / setup.cfg.sample_time).round() as usize;
            let trace = setup.run_reference(samples.div_ceil(20_000).max(1))?;
            let simulated = trace.metrics.samples as f64 * setup.cfg.sample_time;
            let verdict = setup.judge(&trace);
            let finished = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            if let Some(p) = progress {
                p(finished);
            }
            Ok((
                SweepRun {
                    index: i,
                    parameters,
                    max_abs_e_after_settle: trace.metrics.max_abs_e_after_settle,
                    max_abs_e: trace.metrics.max_abs_e,
                    max_abs_u: trace.metrics.max_abs_u,
                    diverged_at: trace.diverged_at,
                    passed: verdict.passed(),
                    lost: matches!(verdict, scenario::Judgement::Lost { .. }),
                    verdict: verdict.to_string(),
                },
                simulated,
            ))
        })
        .collect();
    let wall = start.elapsed().as_secs_f64();
    let mut out = Vec::with_capacity(runs);
    let mut simulated = 0.0;
    for r in results {
        let (run, s) = r?;
        simulated += s;
        out.push(run);
    }
    Ok(SweepReport {
        scenario: name.to_owned(),
        runs: out,
        simulated_seconds: simulated,
        wall_seconds: wall,
        threads: rayon::current_num_threads(),
    })
}
