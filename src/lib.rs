//! gearforge: model-based design of adaptive sliding-mode tracking controllers for gear trains.
//!
//! This facade re-exports the layers, [`core`] (model, expressions, reduction, control,
//! simulation, and the pipeline type [`Project`]) and [`codegen`] (controller IR, backends and
//! the file writer), and adds what needs both: the full [`check`], code generation for a
//! project ([`generate`]), software-in-the-loop builds of the generated C ([`sil`]) and the
//! verification verdict ([`verify`]).
//!
//! ```no_run
//! use gearforge::{Project, codegen::Precision};
//! let project = Project::from_path("models/two_wheel.yaml")?;
//! let report = gearforge::check(&project)?;
//! let verdict = gearforge::verify::verify(&project, None)?;
//! assert!(verdict.passed(), "{verdict}");
//! # Ok::<(), gearforge::Error>(())
//! ```

pub use gearforge_codegen as codegen;
pub use gearforge_core as core;
pub use gearforge_core::{CheckReport, Project, Stage, StageError};
pub use gearforge_macros::controller;

pub mod fmu;
mod pipeline;
pub mod sil;
pub mod target;
pub mod verify;

pub use pipeline::{Error, MAX_TRACE_ROWS, check, generate, provenance, simulate};

#[cfg(feature = "cli")]
pub mod job;
#[cfg(feature = "cli")]
pub mod plot;
#[cfg(feature = "cli")]
pub mod sweep;
