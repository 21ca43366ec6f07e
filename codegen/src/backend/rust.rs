//! The Rust backend: one `no_std`-compatible module `<prefix>.rs` (templates/rust/), with a
//! `core`-only tanh.

use super::{Backend, finish};
use crate::CodegenError;
use crate::emit::{GeneratedFile, View};
use crate::ir::Precision;
use askama::Template;

/// Rust: one module, `#![no_std]`-compatible, what the `controller!` macro expands to.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Rust;

#[derive(Template)]
#[template(path = "rust/controller.rs")]
struct Module<'a> {
    v: &'a View,
    /// The estimate names as string literals, comma-separated.
    estimate_names_quoted: String,
}

impl Backend for Rust {
    fn name(&self) -> &'static str {
        "rust"
    }

    fn description(&self) -> &'static str {
        "rust module, no_std-compatible (what the controller! macro expands to)"
    }

    fn real(&self, precision: Precision) -> &'static str {
        precision.name()
    }

    fn literal(&self, v: f64, precision: Precision) -> String {
        let ty = precision.name();
        if v.is_nan() {
            return format!("{ty}::NAN");
        }
        if v.is_infinite() {
            let inf = if v.is_sign_negative() {
                "NEG_INFINITY"
            } else {
                "INFINITY"
            };
            return format!("{ty}::{inf}");
        }
        match precision {
            Precision::F64 => format!("{v:?}"),
            Precision::F32 => format!("{:?}_f32", v as f32),
        }
    }

    fn estimate(&self, j: usize) -> String {
        format!("self.rho[{j}]")
    }

    fn sign(&self, precision: Precision, x: &str) -> String {
        let (one, zero) = (self.literal(1.0, precision), self.literal(0.0, precision));
        format!("if {x} > {zero} {{ {one} }} else if {x} < {zero} {{ -{one} }} else {{ {zero} }}")
    }

    fn clamp(&self, _prefix: &str, v: &str, lo: &str, hi: &str) -> String {
        format!("project({v}, {lo}, {hi})")
    }

    fn tanh(&self, _precision: Precision, x: &str) -> String {
        format!("tanh({x})")
    }

    fn abs(&self, _precision: Precision, x: &str) -> String {
        format!("{x}.abs()")
    }

    fn select(&self, cond: &str, a: &str, b: &str) -> String {
        // A chosen value that is itself an `if` chains as `else if`.
        if b.starts_with("if ") {
            format!("if {cond} {{ {a} }} else {b}")
        } else {
            format!("if {cond} {{ {a} }} else {{ {b} }}")
        }
    }

    fn select_operands(&self) -> bool {
        false
    }

    fn declare(&self, _real: &str, name: &str, value: &str) -> String {
        format!("let {name} = {value};")
    }

    /// A shadowing `let` (the generated locals are immutable).
    fn reassign(&self, real: &str, name: &str, value: &str) -> String {
        self.declare(real, name, value)
    }

    fn render(&self, v: &View) -> Result<Vec<GeneratedFile>, CodegenError> {
        let estimate_names_quoted = v
            .estimates
            .iter()
            .map(|e| format!("\"{}\"", e.name))
            .collect::<Vec<_>>()
            .join(", ");
        let module = Module {
            v,
            estimate_names_quoted,
        };
        Ok(vec![GeneratedFile::new(
            format!("{}.rs", v.prefix),
            finish(module.render())?,
        )])
    }
}
