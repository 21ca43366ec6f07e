//! Code generation for gearforge: the controller IR and its C and Rust emitters.
//!
//! Built on the contracts of `gearforge-core` (`NormalForm`, `Design`); it never reads YAML.
//! The pipeline is [`Design`] -> [`ControllerIr`] -> askama templates (`templates/c/*`,
//! `templates/rust/*`) -> [`GeneratedFile`]s.
//!
//! ```
//! # let yaml = include_str!("../../models/vcm2012.yaml");
//! # let m = gearforge_core::model::load_str(yaml, "vcm2012.yaml").unwrap();
//! # let d = gearforge_core::reduce::derive(&m).unwrap();
//! use gearforge_codegen::{Lang, Precision, Provenance, generate};
//! let design = gearforge_core::control::design(&m, &d.normal_form, None).unwrap();
//! let prov = Provenance::new("0.1.0", "models/vcm2012.yaml", yaml.as_bytes());
//! let files = generate(&design, Lang::C, Precision::F64, &prov).unwrap();
//! assert_eq!(files[0].name, "vcm2012.h");
//! assert!(files[1].contents.contains("double vcm2012_step(vcm2012_state *st"));
//! ```

mod emit;
mod ir;
pub mod macro_support;
mod print;

pub use emit::{GeneratedFile, Provenance};
pub use ir::{
    Assign, BinOp, ControllerIr, EstimateIr, Expr, Func, Local, OpCount, Operand, Place, Precision,
    check_prefix,
};
pub use print::{Lang, Printer, literal};

use gearforge_core::control::Design;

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
    /// The design's vectors and matrices do not fit its order and number of estimates.
    #[error("the design's dimensions do not match: {0}")]
    Dimension(String),
    /// The provenance line would break a comment.
    #[error("bad provenance: {0}")]
    BadProvenance(String),
    /// A template failed to render.
    #[error("template error: {0}")]
    Template(String),
}

/// Generates the controller of `design` in `lang` and `precision`: `<prefix>.h` and
/// `<prefix>.c` for C, `<prefix>.rs` for Rust.
pub fn generate(
    design: &Design,
    lang: Lang,
    precision: Precision,
    provenance: &Provenance,
) -> Result<Vec<GeneratedFile>, CodegenError> {
    let ir = ControllerIr::new(design, precision)?;
    emit::emit(&ir, lang, provenance)
}

/// The Rust module of `design` as one string (what the `controller!` macro expands to).
pub fn rust_module(
    design: &Design,
    precision: Precision,
    provenance: &Provenance,
) -> Result<String, CodegenError> {
    let mut files = generate(design, Lang::Rust, precision, provenance)?;
    Ok(files.remove(0).contents)
}
