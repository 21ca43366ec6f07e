//! The stages above the core: code generation for a [`Project`] and the full `check` (every
//! core stage, then code generation's own checks for every backend and precision).

use crate::codegen::{
    self, Backend, CodegenError, GeneratedFile, Precision, Provenance, WriteError,
};
use crate::core::scenario::Setup;
use crate::core::sim::Trace;
use crate::core::{CheckReport, Project, StageError};
use crate::verify::VerifyError;

/// Why a command of the pipeline failed: a one-line [`cause`](Error::cause) and located
/// [`details`](Error::details).
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A core stage failed (load, derive, design, scenario set-up).
    #[error(transparent)]
    Stage(#[from] StageError),
    /// Code generation refused the design.
    #[error("cannot generate code for model `{model}`")]
    Codegen {
        /// The model.
        model: String,
        /// Why.
        error: CodegenError,
    },
    /// The verification could not be carried out.
    #[error(transparent)]
    Verify(#[from] VerifyError),
    /// The verification was carried out and failed.
    #[error("verification of model `{model}` failed ({} check{})", failures.len(), if failures.len() == 1 { "" } else { "s" })]
    Failed {
        /// The model.
        model: String,
        /// The failed checks.
        failures: Vec<String>,
    },
    /// Closed-loop runs missed their scenarios' acceptance.
    #[error("the acceptance fails in {} of model `{model}`: {}", plural_scenarios(lost.len()), lost.iter().map(|(s, _)| s.as_str()).collect::<Vec<_>>().join(", "))]
    TrackingLost {
        /// The model.
        model: String,
        /// Each failing scenario (or run) and why.
        lost: Vec<(String, String)>,
    },
    /// A scenario could not be run.
    #[error("scenario `{scenario}` failed to run")]
    Run {
        /// The scenario.
        scenario: String,
        /// Why.
        message: String,
    },
    /// Writing output failed.
    #[error(transparent)]
    Write(#[from] WriteError),
}

impl Error {
    /// The one-line cause.
    pub fn cause(&self) -> String {
        self.to_string()
    }

    /// The details under the cause, one per line.
    pub fn details(&self) -> Vec<String> {
        match self {
            Error::Stage(e) => e.details(),
            Error::Codegen { error, .. } => vec![error.to_string()],
            Error::Verify(e) => e.details(),
            Error::Failed { failures, .. } => failures.clone(),
            Error::Run { message, .. } => vec![message.clone()],
            Error::TrackingLost { lost, .. } => {
                lost.iter().map(|(s, why)| format!("{s}: {why}")).collect()
            }
            Error::Write(_) => Vec::new(),
        }
    }
}

pub(crate) fn plural_scenarios(n: usize) -> String {
    if n == 1 {
        "1 scenario".to_owned()
    } else {
        format!("{n} scenarios")
    }
}

/// The provenance of code generated from `project` by this version of gearforge.
pub fn provenance(project: &Project) -> Provenance {
    Provenance::new(env!("CARGO_PKG_VERSION"), project.file(), project.source())
}

/// The generated controller of `project` for `backend` in `precision`.
pub fn generate(
    project: &Project,
    backend: &dyn Backend,
    precision: Precision,
) -> Result<Vec<GeneratedFile>, Error> {
    let design = project.design()?;
    codegen::generate(design, backend, precision, &provenance(project)).map_err(|error| {
        Error::Codegen {
            model: project.name().to_owned(),
            error,
        }
    })
}

/// A simulated trace keeps at most this many rows (about 80 bytes each for an order-4 train:
/// 160 MB); a smaller `every` is refused before the run.
pub const MAX_TRACE_ROWS: usize = 2_000_000;

/// Runs scenario `name` of `project` with the reference controller, keeping every
/// `every`-th sample in the trace (default: at most about 20,000 rows; at most
/// [`MAX_TRACE_ROWS`]).
pub fn simulate(
    project: &Project,
    name: &str,
    every: Option<usize>,
) -> Result<(Setup, Trace), Error> {
    let mut setup = project.scenario(name)?;
    let samples = (setup.cfg.duration / setup.cfg.sample_time).round() as usize;
    let every = every.unwrap_or_else(|| samples.div_ceil(20_000).max(1));
    let rows = samples.div_ceil(every.max(1));
    if rows > MAX_TRACE_ROWS {
        return Err(Error::Run {
            scenario: name.to_owned(),
            message: format!(
                "--every {every} would keep {rows} of the {samples} samples, more than the \
                 {MAX_TRACE_ROWS} rows a trace holds; pass --every {} or more",
                samples.div_ceil(MAX_TRACE_ROWS)
            ),
        });
    }
    let trace = setup.run_reference(every).map_err(|message| Error::Run {
        scenario: name.to_owned(),
        message,
    })?;
    Ok((setup, trace))
}

/// Every validation the later stages run: the core's (derivation, design, scenario set-ups)
/// and code generation's (identifiers, constants) for every backend and precision.
pub fn check(project: &Project) -> Result<CheckReport, Error> {
    let report = project.check()?;
    if project.is_plant_only() {
        return Ok(report);
    }
    let design = project.design()?;
    for backend in codegen::backends() {
        for &precision in codegen::precisions(design) {
            generate(project, *backend, precision)?;
        }
    }
    Ok(report)
}
