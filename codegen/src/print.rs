//! Printing IR expressions and statements as C or Rust source.
//!
//! Parentheses follow the expression tree exactly (C and Rust share the precedence and left
//! associativity of `+ - * /`): a right operand of equal precedence is always parenthesised, so
//! `a + (b + c)` is never printed as `a + b + c`. In C, an operand that is a binary operation of
//! another precedence is parenthesised as well (`a + (b * c)`, MISRA C 2012 rule 12.1).

use crate::ir::{Assign, BinOp, Expr, Func, Operand, Place, Precision};

/// The target language.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Lang {
    /// C99 (.h and .c).
    C,
    /// Rust (`no_std`-compatible module).
    Rust,
}

/// A floating-point literal that round-trips: `{:?}` of the value in the target precision, with
/// `f` (C) or `_f32` (Rust) for f32. Infinities map to `HUGE_VAL`/`HUGE_VALF` (C, needs
/// `<math.h>`) and `f64::INFINITY`/`f64::NEG_INFINITY` (Rust); NaN maps to `NAN` (C) and
/// `f64::NAN` (Rust), which the IR never needs: it refuses NaN constants.
///
/// ```
/// use gearforge_codegen::{Lang, Precision, literal};
/// assert_eq!(literal(0.1, Precision::F64, Lang::C), "0.1");
/// assert_eq!(literal(0.1, Precision::F32, Lang::C), "0.1f");
/// assert_eq!(literal(1e-9, Precision::F32, Lang::Rust), "1e-9_f32");
/// assert_eq!(literal(-f64::INFINITY, Precision::F64, Lang::Rust), "f64::NEG_INFINITY");
/// ```
pub fn literal(v: f64, p: Precision, lang: Lang) -> String {
    let neg = v.is_sign_negative();
    if v.is_nan() {
        return match (lang, p) {
            (Lang::C, _) => "NAN".into(),
            (Lang::Rust, Precision::F64) => "f64::NAN".into(),
            (Lang::Rust, Precision::F32) => "f32::NAN".into(),
        };
    }
    if v.is_infinite() {
        let base = match (lang, p) {
            (Lang::C, Precision::F64) => "HUGE_VAL",
            (Lang::C, Precision::F32) => "HUGE_VALF",
            (Lang::Rust, Precision::F64) => "f64::INFINITY",
            (Lang::Rust, Precision::F32) => "f32::INFINITY",
        };
        return match (neg, lang) {
            (false, _) => base.into(),
            (true, Lang::C) => format!("(-{base})"),
            (true, Lang::Rust) => base.replace("INFINITY", "NEG_INFINITY"),
        };
    }
    match (p, lang) {
        (Precision::F64, _) => format!("{v:?}"),
        (Precision::F32, Lang::C) => format!("{:?}f", v as f32),
        (Precision::F32, Lang::Rust) => format!("{:?}_f32", v as f32),
    }
}

/// Prints IR for one language and precision.
#[derive(Clone, Debug)]
pub struct Printer {
    /// Language.
    pub lang: Lang,
    /// Precision.
    pub precision: Precision,
    /// The C symbol prefix (for helper functions).
    pub prefix: String,
}

fn prec(e: &Expr) -> u8 {
    match e {
        Expr::Op(Operand::Const(c)) if c.is_sign_negative() => 0,
        Expr::Op(_) | Expr::Call(..) => 4,
        Expr::Neg(_) => 3,
        Expr::Bin(BinOp::Mul | BinOp::Div, ..) => 2,
        Expr::Bin(BinOp::Add | BinOp::Sub, ..) => 1,
    }
}

impl Printer {
    /// A literal in this printer's language and precision.
    pub fn lit(&self, v: f64) -> String {
        literal(v, self.precision, self.lang)
    }

    fn operand(&self, o: &Operand) -> String {
        match (o, self.lang) {
            (Operand::W(k), _) => format!("w[{k}]"),
            (Operand::X(k), _) => format!("x[{k}]"),
            (Operand::Rho(j), Lang::C) => format!("st->rho[{j}]"),
            (Operand::Rho(j), Lang::Rust) => format!("self.rho[{j}]"),
            (Operand::U, _) => "u".into(),
            (Operand::Local(l), _) => l.name(),
            (Operand::Const(c), _) => {
                let s = self.lit(*c);
                if c.is_sign_negative() && !s.starts_with('(') {
                    format!("({s})")
                } else {
                    s
                }
            }
        }
    }

    fn wrap(&self, e: &Expr, parens: bool) -> String {
        let s = self.expr(e);
        if parens { format!("({s})") } else { s }
    }

    /// An expression.
    pub fn expr(&self, e: &Expr) -> String {
        match e {
            Expr::Op(o) => self.operand(o),
            Expr::Bin(op, a, b) => {
                let p = prec(e);
                let sym = match op {
                    BinOp::Add => "+",
                    BinOp::Sub => "-",
                    BinOp::Mul => "*",
                    BinOp::Div => "/",
                };
                // C (MISRA C 2012 rule 12.1): an operand that is itself a binary operation of
                // another precedence is parenthesised too, so that precedence is explicit.
                let explicit =
                    |x: &Expr| self.lang == Lang::C && matches!(x, Expr::Bin(..)) && prec(x) != p;
                format!(
                    "{} {sym} {}",
                    self.wrap(a, prec(a) < p || explicit(a)),
                    self.wrap(b, prec(b) <= p || explicit(b))
                )
            }
            Expr::Neg(a) => format!("-{}", self.wrap(a, prec(a) < 3)),
            Expr::Call(f, a) => self.call(f, a),
        }
    }

    fn call(&self, f: &Func, a: &Expr) -> String {
        let arg = self.expr(a);
        let (one, zero) = (self.lit(1.0), self.lit(0.0));
        match (f, self.lang) {
            (Func::Sign, Lang::C) => {
                let x = self.wrap(a, prec(a) < 4);
                format!("({x} > {zero}) ? {one} : (({x} < {zero}) ? -{one} : {zero})")
            }
            (Func::Sign, Lang::Rust) => {
                let x = self.wrap(a, prec(a) < 4);
                format!(
                    "if {x} > {zero} {{ {one} }} else if {x} < {zero} {{ -{one} }} else {{ {zero} }}"
                )
            }
            (Func::Clamp(lo, hi), Lang::C) => format!(
                "{}_clamp({arg}, {}, {})",
                self.prefix,
                self.lit(*lo),
                self.lit(*hi)
            ),
            (Func::Clamp(lo, hi), Lang::Rust) => {
                format!("project({arg}, {}, {})", self.lit(*lo), self.lit(*hi))
            }
            (Func::Tanh, Lang::C) => match self.precision {
                Precision::F64 => format!("tanh({arg})"),
                Precision::F32 => format!("tanhf({arg})"),
            },
            (Func::Tanh, Lang::Rust) => format!("tanh({arg})"),
        }
    }

    /// The C or Rust type name of a real.
    pub fn real(&self) -> &'static str {
        match (self.lang, self.precision) {
            (Lang::C, Precision::F64) => "double",
            (Lang::C, Precision::F32) => "float",
            (Lang::Rust, p) => p.name(),
        }
    }

    /// One statement, without indentation or a newline.
    pub fn stmt(&self, a: &Assign) -> String {
        let real = self.real();
        // rho[j] = rho[j] - t  is printed  rho[j] -= t  (the same evaluation).
        let compound = |place: &str, j: usize| -> Option<String> {
            if let Expr::Bin(op @ (BinOp::Sub | BinOp::Add), l, r) = &a.expr
                && **l == Expr::Op(Operand::Rho(j))
            {
                let sym = if *op == BinOp::Sub { "-=" } else { "+=" };
                return Some(format!("{place} {sym} {};", self.expr(r)));
            }
            None
        };
        match (a.dst, self.lang) {
            (Place::Local(l), Lang::C) => format!("{real} {} = {};", l.name(), self.expr(&a.expr)),
            (Place::Local(l) | Place::Reassign(l), Lang::Rust) => {
                format!("let {} = {};", l.name(), self.expr(&a.expr))
            }
            (Place::Reassign(l), Lang::C) => format!("{} = {};", l.name(), self.expr(&a.expr)),
            (Place::Rho(j), _) => {
                let place = self.operand(&Operand::Rho(j));
                compound(&place, j).unwrap_or_else(|| format!("{place} = {};", self.expr(&a.expr)))
            }
        }
    }
}
