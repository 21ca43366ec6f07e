//! gearforge core: the model language ([`model`]), the expression language ([`expr`]), symbolic
//! reduction to the normal form, controller design and the simulator.

pub mod control;
pub mod expr;
pub mod model;
mod project;
pub mod reduce;
pub mod scenario;
pub mod sim;
pub mod timing;

pub use project::{CheckReport, ControllerSummary, PlantSummary, Project, Stage, StageError};
