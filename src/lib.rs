//! gearforge: model-based design of adaptive sliding-mode tracking controllers for gear trains.
//!
//! This facade re-exports the layers: [`core`] (model, expressions, reduction, control,
//! simulation) and [`codegen`] (controller IR and C/Rust emitters).

pub use gearforge_codegen as codegen;
pub use gearforge_core as core;
pub use gearforge_macros::controller;

pub mod plot;
pub mod sil;
pub mod sweep;
pub mod verify;
