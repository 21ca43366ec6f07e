//! The C99 backend: `<prefix>.h` and `<prefix>.c` (templates/c/), MISRA-style explicit
//! precedence, `HUGE_VAL` for infinities, and `<prefix>.mk`, the build flags that reproduce the
//! verified arithmetic as a Makefile include.

use super::{Backend, finish};
use crate::CodegenError;
use crate::emit::{GeneratedFile, View};
use crate::ir::Precision;
use askama::Template;

/// C99: a header and a source file, no heap, no globals.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct C;

#[derive(Template)]
#[template(path = "c/controller.h")]
struct Header<'a> {
    v: &'a View,
    /// The length of `rho` (a C array cannot be empty).
    m_alloc: usize,
}

#[derive(Template)]
#[template(path = "c/controller.c")]
struct Source<'a> {
    v: &'a View,
    /// The finiteness test of every input, one `&&` term a line.
    finite_inputs: String,
}

#[derive(Template)]
#[template(path = "c/controller.mk")]
struct Build<'a> {
    v: &'a View,
}

impl Backend for C {
    fn name(&self) -> &'static str {
        "c"
    }

    fn description(&self) -> &'static str {
        "c99 header and source, no heap, no globals"
    }

    fn real(&self, precision: Precision) -> &'static str {
        match precision {
            Precision::F64 => "double",
            Precision::F32 => "float",
        }
    }

    fn literal(&self, v: f64, precision: Precision) -> String {
        if v.is_nan() {
            return "NAN".into();
        }
        if v.is_infinite() {
            let base = match precision {
                Precision::F64 => "HUGE_VAL",
                Precision::F32 => "HUGE_VALF",
            };
            return if v.is_sign_negative() {
                format!("(-{base})")
            } else {
                base.into()
            };
        }
        match precision {
            Precision::F64 => format!("{v:?}"),
            Precision::F32 => format!("{:?}f", v as f32),
        }
    }

    fn estimate(&self, j: usize) -> String {
        format!("st->rho[{j}]")
    }

    fn explicit_precedence(&self) -> bool {
        true
    }

    fn sign(&self, precision: Precision, x: &str) -> String {
        let (one, zero) = (self.literal(1.0, precision), self.literal(0.0, precision));
        format!("({x} > {zero}) ? {one} : (({x} < {zero}) ? -{one} : {zero})")
    }

    fn clamp(&self, prefix: &str, v: &str, lo: &str, hi: &str) -> String {
        format!("{prefix}_clamp({v}, {lo}, {hi})")
    }

    fn tanh(&self, precision: Precision, x: &str) -> String {
        match precision {
            Precision::F64 => format!("tanh({x})"),
            Precision::F32 => format!("tanhf({x})"),
        }
    }

    fn abs(&self, precision: Precision, x: &str) -> String {
        match precision {
            Precision::F64 => format!("fabs({x})"),
            Precision::F32 => format!("fabsf({x})"),
        }
    }

    fn select(&self, cond: &str, a: &str, b: &str) -> String {
        format!("({cond}) ? {a} : {b}")
    }

    fn declare(&self, real: &str, name: &str, value: &str) -> String {
        format!("{real} {name} = {value};")
    }

    fn reassign(&self, _real: &str, name: &str, value: &str) -> String {
        format!("{name} = {value};")
    }

    fn render(&self, v: &View) -> Result<Vec<GeneratedFile>, CodegenError> {
        let finite_inputs = (0..=v.n)
            .map(|k| format!("{}_finite(w[{k}])", v.prefix))
            .chain(match v.estimator {
                Some(_) => (0..v.inputs)
                    .map(|k| format!("{}_finite(meas[{k}])", v.prefix))
                    .collect::<Vec<_>>(),
                None => (0..v.n)
                    .map(|k| format!("{}_finite(x[{k}])", v.prefix))
                    .collect(),
            })
            .collect::<Vec<_>>()
            .join("\n          && ");
        let header = Header {
            v,
            m_alloc: v.m.max(1),
        };
        Ok(vec![
            GeneratedFile::new(format!("{}.h", v.prefix), finish(header.render())?),
            GeneratedFile::new(
                format!("{}.c", v.prefix),
                finish(Source { v, finite_inputs }.render())?,
            ),
            GeneratedFile::new(format!("{}.mk", v.prefix), finish(Build { v }.render())?),
        ])
    }
}
