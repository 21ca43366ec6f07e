//! The targets of code generation: the [`Backend`] trait, one file per target (`c.rs`,
//! `rust.rs`) and the registry [`backends`].
//!
//! A backend owns everything that depends on the target language: the type of a real, literal
//! syntax, the spelling of operators, functions and statements, and the files it renders from
//! the language-neutral [`View`]. Adding a target takes its own file in this folder, one line
//! in [`BACKENDS`] and its templates under `templates/`.

mod c;
mod rust;

pub use c::C;
pub use rust::Rust;

use crate::CodegenError;
use crate::emit::{GeneratedFile, View};
use crate::ir::{BinOp, Precision};

/// A target language of the generated controller.
///
/// The [`Printer`](crate::Printer) walks the IR and asks the backend how each piece is spelled;
/// [`Backend::render`] turns the printed [`View`] into files. Implementations are stateless
/// unit structs, listed in [`backends`].
///
/// ```
/// use gearforge_codegen::{Precision, backend};
/// let c = backend("c").unwrap();
/// assert_eq!(c.real(Precision::F32), "float");
/// assert_eq!(c.literal(0.5, Precision::F32), "0.5f");
/// assert_eq!(backend("rust").unwrap().literal(0.5, Precision::F32), "0.5_f32");
/// ```
pub trait Backend: Sync + std::fmt::Debug {
    /// The backend's name, lower case, as the command line spells it: `c`, `rust`.
    fn name(&self) -> &'static str;

    /// One line for `--help` and listings, lower case, no final period.
    fn description(&self) -> &'static str;

    /// The type name of a real in `precision`: `double`, `f32`, ...
    fn real(&self, precision: Precision) -> &'static str;

    /// A literal of `v` in `precision` that reads back as exactly the same value, for every
    /// `v` including infinities and NaN (which the IR never needs: it refuses NaN constants).
    /// A negative value may come parenthesised (`(-HUGE_VAL)`); otherwise the printer adds
    /// parentheses where an operand needs them.
    fn literal(&self, v: f64, precision: Precision) -> String;

    /// The current estimate `rho[j]` as the step reads and writes it (it lives in the state).
    fn estimate(&self, j: usize) -> String;

    /// A field of the controller state (`eta[2]`, `u_prev`) as the step reads and writes it.
    /// The default spells it as [`Backend::estimate`] spells `rho[0]`, with the field in its
    /// place (`st->eta[2]`, `self.eta[2]`).
    fn state(&self, field: &str) -> String {
        self.estimate(0).replacen("rho[0]", field, 1)
    }

    /// The spelling of a binary operator.
    fn operator(&self, op: BinOp) -> &'static str {
        match op {
            BinOp::Add => "+",
            BinOp::Sub => "-",
            BinOp::Mul => "*",
            BinOp::Div => "/",
        }
    }

    /// Whether an operand that is a binary operation of another precedence is parenthesised
    /// too (`a + (b * c)`, MISRA C 2012 rule 12.1), not only where precedence requires it.
    fn explicit_precedence(&self) -> bool {
        false
    }

    /// sgn(x): 1, -1 or 0 (NaN gives 0). `x` is printed as an operand (parenthesised unless
    /// it is a leaf or a call).
    fn sign(&self, precision: Precision, x: &str) -> String;

    /// clamp(`v`, `lo`, `hi`), a NaN going to `lo`, with the literals printed; `prefix` is the
    /// controller's symbol prefix (for a helper function of the generated file).
    fn clamp(&self, prefix: &str, v: &str, lo: &str, hi: &str) -> String;

    /// tanh(`x`) in `precision`.
    fn tanh(&self, precision: Precision, x: &str) -> String;

    /// |`x`| in `precision` (the sign bit cleared).
    fn abs(&self, precision: Precision, x: &str) -> String;

    /// `cond ? a : b`, only the chosen value evaluated; `a` and `b` printed as operands
    /// (parenthesised unless a leaf or a call) where [`Backend::select_operands`] says so.
    fn select(&self, cond: &str, a: &str, b: &str) -> String;

    /// Whether the values of a select are printed as operands (C's `c ? (a + b) : d`), not as
    /// whole expressions (Rust's `if c { a + b } else { d }`, whose blocks need no parentheses).
    fn select_operands(&self) -> bool {
        true
    }

    /// The statement declaring local `name` of type `real` with `value`.
    fn declare(&self, real: &str, name: &str, value: &str) -> String;

    /// The statement giving the declared local `name` (of type `real`) a new `value`.
    fn reassign(&self, real: &str, name: &str, value: &str) -> String;

    /// The statement storing `value` into `place` (an estimate or a state field), or with `op`
    /// `Some(Add)`, `Some(Sub)` or `Some(Mul)` the compound statement adding, subtracting or
    /// multiplying by it.
    fn store(&self, place: &str, op: Option<BinOp>, value: &str) -> String {
        match op {
            Some(op) => format!("{place} {}= {value};", self.operator(op)),
            None => format!("{place} = {value};"),
        }
    }

    /// The files of one controller, rendered from its view, in a fixed order. Names are
    /// relative paths; the built-in backends give plain file names (`<prefix>.h`, ...).
    fn render(&self, view: &View) -> Result<Vec<GeneratedFile>, CodegenError>;
}

/// Every backend, in the order listings show them (C, then Rust). Adding a backend adds its
/// line here.
pub const BACKENDS: &[&dyn Backend] = &[&C, &Rust];

/// Every backend, in order: C, Rust.
///
/// ```
/// let names: Vec<&str> = gearforge_codegen::backends().iter().map(|b| b.name()).collect();
/// assert_eq!(names, ["c", "rust"]);
/// ```
pub fn backends() -> &'static [&'static dyn Backend] {
    BACKENDS
}

/// The backend called `name` (exactly, as [`Backend::name`] gives it), if there is one.
///
/// ```
/// use gearforge_codegen::backend;
/// assert_eq!(backend("rust").map(|b| b.name()), Some("rust"));
/// assert!(backend("Rust").is_none() && backend("fmu").is_none());
/// ```
pub fn backend(name: &str) -> Option<&'static dyn Backend> {
    BACKENDS.iter().copied().find(|b| b.name() == name)
}

/// A rendered template with exactly one final newline (askama drops the template's own).
pub(crate) fn finish(r: Result<String, askama::Error>) -> Result<String, CodegenError> {
    let mut s = r.map_err(|e| CodegenError::Template(e.to_string()))?;
    while s.ends_with('\n') {
        s.pop();
    }
    s.push('\n');
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn registry_names_are_unique_lower_case_and_found() {
        let names: Vec<&str> = backends().iter().map(|b| b.name()).collect();
        assert_eq!(names, ["c", "rust"]);
        for b in backends() {
            assert_eq!(backend(b.name()).map(|x| x.name()), Some(b.name()));
            assert!(!b.description().is_empty());
            assert_eq!(b.description(), b.description().to_lowercase());
        }
        assert_eq!(C.name(), "c");
        assert_eq!(Rust.name(), "rust");
        assert!(backend("").is_none() && backend("C").is_none());
    }

    /// (backend, value, precision, literal)
    const LITERALS: &[(&str, f64, Precision, &str)] = &[
        ("c", 0.1, Precision::F64, "0.1"),
        ("c", 0.1, Precision::F32, "0.1f"),
        ("c", f64::INFINITY, Precision::F64, "HUGE_VAL"),
        ("c", f64::NEG_INFINITY, Precision::F32, "(-HUGE_VALF)"),
        ("c", f64::NAN, Precision::F32, "NAN"),
        ("rust", 1e-9, Precision::F32, "1e-9_f32"),
        ("rust", -2.5, Precision::F64, "-2.5"),
        (
            "rust",
            f64::NEG_INFINITY,
            Precision::F64,
            "f64::NEG_INFINITY",
        ),
        ("rust", f64::INFINITY, Precision::F32, "f32::INFINITY"),
        ("rust", f64::NAN, Precision::F64, "f64::NAN"),
    ];

    #[test]
    fn literals_table() {
        for (name, v, p, want) in LITERALS {
            let b = backend(name).expect("registered");
            assert_eq!(b.literal(*v, *p), *want, "{name} {v} {p:?}");
        }
    }
}
