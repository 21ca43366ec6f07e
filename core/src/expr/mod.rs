//! The expression language: the infix text used in YAML models (`c*cos(delta)^2`,
//! `1 + 0.4*sin(0.5*t)`, `J1*phi1''`), parsed into an egg [`RecExpr`] over [`Math`].
//!
//! ```
//! use gearforge_core::expr::Expr;
//! let e = Expr::parse("c*r1^2*cos(delta)^2").unwrap();
//! assert_eq!(e.to_string(), "c*r1^2*cos(delta)^2");
//! let v = e.eval(&|s: &str| match s { "c" => Some(2.0), "r1" => Some(0.5), "delta" => Some(0.0), _ => None }).unwrap();
//! assert!((v - 0.5).abs() < 1e-15);
//! ```

mod diff;
mod eval;
mod interval;
mod language;
mod number;
mod parse;
mod print;
mod taylor;

pub use eval::EvalError;
pub use interval::Interval;
pub use language::{Builder, Expr, FUNCTIONS, Math};
pub use number::Number;
pub use parse::{MAX_DEPTH, MAX_LEN, ParseError};
pub use print::latex_symbol;
