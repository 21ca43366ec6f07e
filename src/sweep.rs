//! Parallel scenario runs: one scenario over many samples of the unknown parameters (uniform
//! over their ranges) and noise seeds, on all cores.
//!
//! ```no_run
//! # let m = gearforge::core::model::load(std::path::Path::new("models/two_wheel.yaml")).unwrap();
//! # let d = gearforge::core::reduce::derive(&m).unwrap();
//! let report = gearforge::sweep::sweep(&m, &d, "sine", 64, 1, None).unwrap();
//! assert_eq!(report.runs.len(), 64);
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
    /// The verdict on the run, in words.
    pub verdict: String,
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

/// Runs scenario `name` `runs` times with the unknown parameters drawn uniformly over their
/// ranges (run 0 uses the scenario as written) and the noise seeds offset by the run index.
/// `progress` is called after each finished run with the number finished so far.
pub fn sweep(
    m: &Model,
    d: &Derivation,
    name: &str,
    runs: usize,
    seed: u64,
    progress: Option<&(dyn Fn(usize) + Sync)>,
) -> Result<SweepReport, String> {
    // The design is computed once, here (failing early with the scenario's own error); each
    // run only rebuilds the plant at its true parameter values.
    let base = scenario::setup(m, d, name).map_err(|e| e.to_string())?;
    let written = &m
        .scenarios
        .get(name)
        .ok_or_else(|| format!("no scenario `{name}`"))?
        .truth;
    let unknown: Vec<(String, f64, f64)> = m
        .parameters
        .values()
        .filter(|p| !p.is_known())
        .map(|p| {
            let (lo, hi) = p.range();
            (p.name.value.clone(), lo, hi)
        })
        .collect();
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
                for (k, (p, lo, hi)) in unknown.iter().enumerate() {
                    // A parameter the scenario gives a true value keeps it (and its draw index).
                    if written.contains_key(p) {
                        continue;
                    }
                    let x = lo + (hi - lo) * unit(seed, i as u64, k as u64);
                    overrides.insert(p.clone(), x);
                    parameters.push((p.clone(), x));
                }
                base.with_truth(&overrides)
                    .map_err(|e| e.to_string())?
                    .with_seed_offset(i as u64)
            };
            let samples = (setup.cfg.duration / setup.cfg.sample_time).round() as usize;
            let trace = setup.run_reference(samples.max(1))?;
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
