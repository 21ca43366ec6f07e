//! The closed-loop verdict on generated C: for each scenario, record the reference controller,
//! replay the recorded inputs into the generated C (f64 and f32), run both in closed loop, and
//! decide. The result is a typed [`Verification`]; its `Display` is what `gearforge verify`
//! prints.

use super::{
    Deviation, F64_TOLERANCE, Recording, check_f32, check_f64, compare, record, replay,
    s_rounding_ratio, sensor_scale,
};
use crate::codegen::Precision;
use crate::core::control::FAULT_NONFINITE_INPUT;
use crate::core::scenario::{Judgement, Setup};
use crate::core::sim::{Metrics, Trace};
use crate::core::{Project, StageError};
use crate::sil::{CController, CLibrary, CReferenceFilter, SilError};
use std::fmt;

/// Why a verification could not be carried out (as opposed to carried out and failed).
#[derive(Debug, thiserror::Error)]
pub enum VerifyError {
    /// A pipeline stage failed.
    #[error(transparent)]
    Stage(#[from] StageError),
    /// The generated C could not be built or loaded.
    #[error("cannot build the generated C ({}) of scenario `{scenario}`", precision.name())]
    Build {
        /// The scenario.
        scenario: String,
        /// The precision.
        precision: Precision,
        /// What went wrong.
        #[source]
        error: SilError,
    },
    /// A closed-loop run failed to start.
    #[error("scenario `{scenario}` failed to run")]
    Run {
        /// The scenario.
        scenario: String,
        /// What went wrong.
        message: String,
    },
}

impl VerifyError {
    /// The located details under the one-line cause.
    pub fn details(&self) -> Vec<String> {
        match self {
            VerifyError::Stage(e) => e.details(),
            VerifyError::Build { error, .. } => {
                error.to_string().lines().map(str::to_owned).collect()
            }
            VerifyError::Run { message, .. } => vec![message.clone()],
        }
    }
}

/// The closed-loop result of one controller on one scenario.
#[derive(Clone, Debug, PartialEq)]
pub struct RunResult {
    /// The metrics of the run.
    pub metrics: Metrics,
    /// When the run diverged, if it did.
    pub diverged_at: Option<f64>,
}

impl From<&Trace> for RunResult {
    fn from(t: &Trace) -> RunResult {
        RunResult {
            metrics: t.metrics.clone(),
            diverged_at: t.diverged_at,
        }
    }
}

/// The verdict on one scenario.
#[derive(Clone, Debug, PartialEq)]
pub struct ScenarioVerdict {
    /// The scenario.
    pub scenario: String,
    /// Samples of the scenario (the replays compare at most the first
    /// [`MAX_REPLAY_SAMPLES`](super::MAX_REPLAY_SAMPLES); each [`Deviation`] says how many).
    pub samples: usize,
    /// Number of estimates.
    pub estimates: usize,
    /// The replay of the recorded inputs into the C f64 controller.
    pub replay_f64: Deviation,
    /// The replay into the C f32 controller (`None` when the design is generated in f64 only,
    /// [`gearforge_codegen::precisions`]).
    pub replay_f32: Option<Deviation>,
    /// The f32 replay's largest deviation in s over its rounding-error bound (`None` with an
    /// estimator, where s depends on the filters' state and the bound does not apply).
    pub f32_s_rounding: Option<f64>,
    /// With an estimator and an f32 replay: how far the reference's outputs move under half a
    /// sensor step of error on the readings, as noise or as an offset
    /// ([`super::sensor_scale`]), the scale the f32 replay is held to.
    pub sensor_scale: Option<Deviation>,
    /// Why the design is not generated in f32 (`None` when it is).
    pub f32_refusal: Option<String>,
    /// With a scenario run through the reference filter: the set-points replayed into the
    /// generated C f64 reference filter, (samples, samples whose w .. w^(n) differ in any bit
    /// from what the reference filter gave the controller).
    pub reference_filter: Option<(usize, usize)>,
    /// Samples whose inputs were not finite (the controller's fault path).
    pub nonfinite_inputs: usize,
    /// The closed loop with the reference controller.
    pub reference: RunResult,
    /// The closed loop with the C f64 controller.
    pub c_f64: RunResult,
    /// The closed loop with the C f32 controller (`None` as for `replay_f32`).
    pub c_f32: Option<RunResult>,
    /// Whether the design meets the scenario's acceptance (the reference controller's run,
    /// judged by `expect:`); separate from whether the generated code equals the reference.
    pub tracking: Judgement,
    /// The checks that failed (empty: the scenario passed).
    pub failures: Vec<String>,
}

impl ScenarioVerdict {
    /// Every check passed.
    pub fn passed(&self) -> bool {
        self.failures.is_empty()
    }
}

/// The verdict on a model: one [`ScenarioVerdict`] per scenario verified.
#[derive(Clone, Debug, PartialEq)]
pub struct Verification {
    /// The model's name.
    pub model: String,
    /// The scenarios, in order.
    pub scenarios: Vec<ScenarioVerdict>,
}

impl Verification {
    /// Every check of every scenario passed.
    pub fn passed(&self) -> bool {
        self.scenarios.iter().all(ScenarioVerdict::passed)
    }

    /// The failed checks, each prefixed with its scenario.
    pub fn failures(&self) -> Vec<String> {
        self.scenarios
            .iter()
            .flat_map(|s| {
                s.failures
                    .iter()
                    .map(move |f| format!("scenario {}: {f}", s.scenario))
            })
            .collect()
    }
}

/// Verifies the generated C of `project` on the scenarios `only` selects (all for `None`).
pub fn verify(project: &Project, only: Option<&str>) -> Result<Verification, VerifyError> {
    let mut scenarios = Vec::new();
    for name in project.select(only)? {
        scenarios.push(verify_scenario(project.scenario(&name)?)?);
    }
    Ok(Verification {
        model: project.name().to_owned(),
        scenarios,
    })
}

fn rel_diff(a: f64, b: f64) -> f64 {
    if a == b {
        0.0
    } else {
        (a - b).abs() / a.abs().max(b.abs())
    }
}

/// Verifies the generated C on one set-up.
pub fn verify_scenario(mut setup: Setup) -> Result<ScenarioVerdict, VerifyError> {
    let name = setup.name.clone();
    let build = |p: Precision| {
        CLibrary::build(&setup.design, p, &[]).map_err(|error| VerifyError::Build {
            scenario: name.clone(),
            precision: p,
            error,
        })
    };
    let lib64 = build(Precision::F64)?;
    let lib32 = if crate::codegen::precisions(&setup.design).contains(&Precision::F32) {
        Some(build(Precision::F32)?)
    } else {
        None
    };
    let run_fail = |message: String| VerifyError::Run {
        scenario: name.clone(),
        message,
    };
    let (rec, ref_trace) = record(&mut setup).map_err(run_fail)?;
    let faults = |c: &CController| c.faults();
    let mut c64 = lib64.controller();
    let d64 = compare(&replay(&mut c64, &rec, &faults), &rec.out);
    let every = (rec.total / ref_trace.t.len().max(1)).max(1);
    let t64 = setup.run(&mut c64, every).map_err(run_fail)?;
    let mut f32_failures = Vec::new();
    let mut sensor = None;
    let (d32, f32_s_rounding, t32) = match &lib32 {
        Some(lib32) => {
            let mut c32 = lib32.controller();
            let out32 = replay(&mut c32, &rec, &faults);
            let d32 = compare(&out32, &rec.out);
            let ratio = s_rounding_ratio(&setup.design, &rec, &out32);
            sensor = sensor_scale(&setup.design, &rec);
            f32_failures = check_f32(
                &setup.design,
                &rec,
                &out32,
                &d32,
                ref_trace.diverged_at.is_some(),
                sensor.as_ref(),
            );
            let t32 = setup.run(&mut c32, every).map_err(run_fail)?;
            // Where the readings are too far out for f32, the closed loop's failure says so too
            // (unless the replay's already did).
            let hint = if f32_failures
                .iter()
                .any(|f| f.contains("where f32 steps are"))
            {
                String::new()
            } else {
                super::frame_hint(&setup.design, &rec)
            };
            if ref_trace.diverged_at.is_none() && t32.diverged_at.is_some() {
                f32_failures.push(format!(
                    "the C f32 closed loop diverged where the reference did not{hint}"
                ));
            }
            // With an estimator the f32 replay is held to the sensor's noise, not to a fixed
            // bound: the f32 closed loop must then also meet the scenario's own acceptance.
            let f32_tracking = setup.judge(&t32);
            if sensor.is_some() && setup.judge(&ref_trace).passed() && !f32_tracking.passed() {
                f32_failures.push(format!("the C f32 closed loop: {f32_tracking}{hint}"));
            }
            (Some(d32), ratio, Some(RunResult::from(&t32)))
        }
        None => (None, None, None),
    };
    let nonfinite_inputs = rec
        .out
        .faults
        .iter()
        .filter(|f| **f & FAULT_NONFINITE_INPUT != 0)
        .count();

    let reference_filter = setup
        .reference_filter
        .as_ref()
        .and_then(|_| lib64.reference_filter())
        .map(|mut f| replay_reference_filter(&mut f, &setup, &rec));

    let mut failures = check_f64(&d64);
    failures.extend(f32_failures);
    if let Some((_, differ @ 1..)) = reference_filter {
        failures.push(format!(
            "the C reference filter differs from the reference's in {differ} samples"
        ));
    }
    let (rm, cm) = (&ref_trace.metrics, &t64.metrics);
    let closed = [
        rel_diff(rm.max_abs_e, cm.max_abs_e),
        rel_diff(rm.rms_e, cm.rms_e),
        rel_diff(rm.max_abs_u, cm.max_abs_u),
        rel_diff(rm.rms_u, cm.rms_u),
    ]
    .into_iter()
    .fold(0.0, f64::max);
    if closed > F64_TOLERANCE || ref_trace.diverged_at != t64.diverged_at {
        failures.push(format!(
            "the C f64 closed loop differs from the reference's (metrics by {closed:.3e})"
        ));
    }
    let tracking = setup.judge(&ref_trace);
    if !tracking.passed() {
        failures.push(format!("the design: {tracking}"));
    }
    Ok(ScenarioVerdict {
        scenario: name,
        samples: rec.total,
        estimates: rec.m,
        replay_f64: d64,
        replay_f32: d32,
        f32_s_rounding,
        sensor_scale: sensor,
        f32_refusal: crate::codegen::f32_refusal(&setup.design),
        reference_filter,
        nonfinite_inputs,
        reference: RunResult::from(&ref_trace),
        c_f64: RunResult::from(&t64),
        c_f32: t32,
        tracking,
        failures,
    })
}

/// Replays the scenario's set-points (r at k Ts, as the simulator gives them) into the generated
/// reference filter: (samples, samples whose w .. w^(n) differ in any bit from the recording).
fn replay_reference_filter(
    f: &mut CReferenceFilter,
    setup: &Setup,
    rec: &Recording,
) -> (usize, usize) {
    let ts = setup.cfg.sample_time;
    let mut r = [0.0];
    let mut w = vec![0.0; rec.n + 1];
    let mut differ = 0;
    f.reset();
    for k in 0..rec.len() {
        setup.reference.eval(k as f64 * ts, &mut r);
        f.step(r[0], &mut w);
        if w.iter()
            .zip(rec.w(k))
            .any(|(a, b)| a.to_bits() != b.to_bits())
        {
            differ += 1;
        }
    }
    (rec.len(), differ)
}

fn dev_line(f: &mut fmt::Formatter<'_>, label: &str, d: &Deviation) -> fmt::Result {
    let bits = if d.bit_mismatches == 0 {
        "bit-identical".to_owned()
    } else {
        format!(
            "{} samples differ in some bit (first at {})",
            d.bit_mismatches,
            d.first_mismatch.unwrap_or(0)
        )
    };
    writeln!(
        f,
        "  replay {label}: {} samples, max rel. deviation u {:.3e}, s {:.3e}, estimates {:.3e}; {} fault-flag mismatch{}; {bits}",
        d.samples,
        d.u,
        d.s,
        d.estimates,
        d.fault_mismatches,
        if d.fault_mismatches == 1 { "" } else { "es" },
    )
}

impl fmt::Display for ScenarioVerdict {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "scenario {}: {} samples, {} estimate{}",
            self.scenario,
            self.samples,
            self.estimates,
            if self.estimates == 1 { "" } else { "s" }
        )?;
        dev_line(f, "C f64", &self.replay_f64)?;
        match &self.replay_f32 {
            Some(d32) => {
                dev_line(f, "C f32", d32)?;
                match self.f32_s_rounding {
                    Some(r) => writeln!(
                        f,
                        "  f32 surface: within {r:.3e} of its rounding-error bound"
                    )?,
                    None => writeln!(
                        f,
                        "  f32 surface: no per-sample bound (s depends on the estimator's state)"
                    )?,
                }
                if let Some(sc) = &self.sensor_scale {
                    writeln!(
                        f,
                        "  half a sensor step of error (noise or offset) moves the reference's u by {:.3e} of max|u|, the estimates by {:.3e}: twice that is the f32 bound where larger than the fixed one",
                        sc.u, sc.estimates
                    )?;
                    if sc.u > 1.0 {
                        writeln!(
                            f,
                            "  note: more than max|u| itself: replayed without the plant, this controller amplifies any change of its readings over the run, so the replay bounds nothing here; the f32 closed loop is judged by the scenario's acceptance"
                        )?;
                    }
                }
            }
            None => writeln!(
                f,
                "  replay C f32: not generated ({})",
                self.f32_refusal.as_deref().unwrap_or("f64 only")
            )?,
        }
        if let Some((samples, differ)) = self.reference_filter {
            if differ == 0 {
                writeln!(
                    f,
                    "  replay C reference filter: {samples} set-points, w .. w^(n) bit-identical"
                )?;
            } else {
                writeln!(
                    f,
                    "  replay C reference filter: {samples} set-points, {differ} samples differ in some bit"
                )?;
            }
        }
        if self.reference.diverged_at.is_some() {
            writeln!(
                f,
                "  note: the reference run diverged; the f32 comparison is for information only"
            )?;
        }
        if self.nonfinite_inputs > 0 {
            writeln!(
                f,
                "  note: {} samples had non-finite inputs",
                self.nonfinite_inputs
            )?;
        }
        let runs = [
            Some(&self.reference),
            Some(&self.c_f64),
            self.c_f32.as_ref(),
        ];
        writeln!(
            f,
            "  closed loop {:<12}{:>14}{:>14}{:>14}",
            "", "reference", "C f64", "C f32"
        )?;
        type Row = (&'static str, fn(&Metrics) -> f64);
        let rows: [Row; 5] = [
            ("max|e|", |m| m.max_abs_e),
            ("rms e", |m| m.rms_e),
            ("max|e| after settle", |m| m.max_abs_e_after_settle),
            ("max|u|", |m| m.max_abs_u),
            ("rms u", |m| m.rms_u),
        ];
        for (label, get) in rows {
            write!(f, "    {label:<22}")?;
            for r in runs {
                match r {
                    Some(r) => write!(f, "{:>14.4e}", get(&r.metrics))?,
                    None => write!(f, "{:>14}", "-")?,
                }
            }
            writeln!(f)?;
        }
        write!(f, "    {:<22}", "diverged")?;
        for r in runs {
            let d = match r {
                Some(r) => r
                    .diverged_at
                    .map_or("no".to_owned(), |x| format!("at {x:.4} s")),
                None => "-".to_owned(),
            };
            write!(f, "{d:>14}")?;
        }
        writeln!(f)?;
        writeln!(f, "  design: {}", self.tracking)?;
        if self.passed() {
            writeln!(f, "  verdict: ok")
        } else {
            writeln!(f, "  verdict: FAILED")?;
            for x in &self.failures {
                writeln!(f, "    - {x}")?;
            }
            Ok(())
        }
    }
}

impl fmt::Display for Verification {
    /// The report `gearforge verify` prints.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for s in &self.scenarios {
            write!(f, "{s}")?;
        }
        writeln!(
            f,
            "generated Rust: not compiled here (it cannot be compiled at run time); it is verified step by step against the reference in gearforge's test suite (tests/generated_rust.rs)"
        )
    }
}
