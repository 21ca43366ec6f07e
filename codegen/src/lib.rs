//! Code generation for gearforge: the controller IR, its backends (C, Rust) and the writer of
//! generated files.
//!
//! Built on the contracts of `gearforge-core` (`NormalForm`, `Design`); it never reads YAML.
//! The pipeline is [`Design`] -> [`ControllerIr`] -> [`View`] (printed by a [`Backend`]) ->
//! askama templates (`templates/c/*`, `templates/rust/*`) -> [`GeneratedFile`]s ->
//! [`write_files`] or [`replace_dir`].
//!
//! ```
//! # let yaml = include_str!("../../models/vcm2012.yaml");
//! # let m = gearforge_core::model::load_str(yaml, "vcm2012.yaml").unwrap();
//! # let d = gearforge_core::reduce::derive(&m).unwrap();
//! use gearforge_codegen::{Precision, Provenance, backend, generate};
//! let design = gearforge_core::control::design(&m, &d.normal_form, None).unwrap();
//! let prov = Provenance::new("0.1.0", "models/vcm2012.yaml", yaml.as_bytes());
//! let c = backend("c").unwrap();
//! let files = generate(&design, c, Precision::F64, &prov).unwrap();
//! assert_eq!(files[0].name, "vcm2012.h");
//! assert!(files[1].contents.contains("double vcm2012_step(vcm2012_state *st"));
//! ```

pub mod backend;
mod emit;
mod ir;
pub mod macro_support;
mod print;
mod write;

pub use backend::{Backend, backend, backends};
pub use emit::{EstimateView, EstimatorView, GeneratedFile, Provenance, View};
pub use ir::{
    Assign, BinOp, ControllerIr, EstimateIr, EstimatorIr, Expr, Func, Local, OpCount, Operand,
    Place, Precision, StateVar, check_prefix,
};
pub use print::{Printer, literal};
pub use write::{WriteError, WriteReport, replace_dir, replaceable_dir, staging_file, write_files};

use gearforge_core::control::{Design, EstimatorDesign};

/// Why code cannot be generated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CodegenError {
    /// A name that would reach generated code is not a valid identifier.
    #[error("`{name}` cannot be used in generated code: {why}")]
    BadIdentifier {
        /// The offending name.
        name: String,
        /// What would be valid.
        why: String,
    },
    /// A design constant is NaN or infinite (or an interval is NaN or reversed).
    #[error("the design's {what} is {value}, which generated code cannot use; it must be finite")]
    NonFinite {
        /// Which constant.
        what: String,
        /// Its value.
        value: f64,
    },
    /// A finite design constant that the precision cannot represent (it would overflow to
    /// infinity or flush to zero).
    #[error(
        "the design's {what} is {value:e}, outside the range of {}: it would become {} there; \
         generate f64",
        .precision.name(),
        if .value.abs() > 1.0 { "infinite" } else { "zero" }
    )]
    OutOfRange {
        /// Which constant.
        what: String,
        /// Its value.
        value: f64,
        /// The precision.
        precision: Precision,
    },
    /// The design's vectors and matrices do not fit its order and number of estimates.
    #[error("the design's dimensions do not match: {0}")]
    Dimension(String),
    /// The design needs something the generated code does not implement yet.
    #[error("{0}")]
    Unsupported(String),
    /// The provenance line would break a comment.
    #[error("bad provenance: {0}")]
    BadProvenance(String),
    /// A template failed to render.
    #[error("template error: {0}")]
    Template(String),
}

/// The precisions `design` can be generated in: f64 and f32, or f64 alone with an estimator
/// (the K-filter's sums cancel terms many orders of magnitude larger than the state estimate,
/// which f32 does not resolve: measured on two_wheel, the f32 closed loop loses the sine by
/// 178 rad where f64 tracks to 2e-5).
pub fn precisions(design: &Design) -> &'static [Precision] {
    if f32_refusal(design).is_some() {
        &[Precision::F64]
    } else {
        &[Precision::F64, Precision::F32]
    }
}

/// Why `design` is generated in f64 only (`None` when f32 is generated too): an estimator, or
/// a design constant outside f32's range (a stiff train's theta_g bounds beyond 3.4e38).
pub fn f32_refusal(design: &Design) -> Option<String> {
    if design.gap_plan.is_some() {
        return Some(gearforge_core::control::gap_plan::F32_REFUSAL.to_owned());
    }
    if let Some(EstimatorDesign::KFilter(kf)) = &design.estimator
        && let Some(why) = gearforge_core::control::kfilter::f32_limit(kf)
    {
        return Some(why);
    }
    match ControllerIr::new(design, Precision::F32) {
        Err(e @ CodegenError::OutOfRange { .. }) => Some(e.to_string()),
        _ => None,
    }
}

/// Generates the controller of `design` with `backend` in `precision`: `<prefix>.h` and
/// `<prefix>.c` for C, `<prefix>.rs` for Rust, in that order.
///
/// `backend` comes from [`backend()`] or [`backends`], or is a backend's unit struct
/// (`&backend::C`).
pub fn generate(
    design: &Design,
    backend: &dyn Backend,
    precision: Precision,
    provenance: &Provenance,
) -> Result<Vec<GeneratedFile>, CodegenError> {
    let ir = ControllerIr::new(design, precision)?;
    emit::emit(&ir, backend, provenance)
}

/// The Rust module of `design` as one string (what the `controller!` macro expands to).
pub fn rust_module(
    design: &Design,
    precision: Precision,
    provenance: &Provenance,
) -> Result<String, CodegenError> {
    let ir = ControllerIr::new(design, precision)?;
    let files = emit::emit(&ir, &backend::Rust, provenance)?;
    files
        .into_iter()
        .next()
        .map(|f| f.contents)
        .ok_or_else(|| CodegenError::Template("the rust backend rendered no file".to_owned()))
}
