//! Printing IR expressions and statements through a [`Backend`].
//!
//! Parentheses follow the expression tree exactly (the built-in targets share the precedence
//! and left associativity of `+ - * /`): a right operand of equal precedence is always
//! parenthesised, so `a + (b + c)` is never printed as `a + b + c`. A backend with
//! [`Backend::explicit_precedence`] (C) parenthesises an operand that is a binary operation of
//! another precedence as well (`a + (b * c)`, MISRA C 2012 rule 12.1).

use crate::backend::Backend;
use crate::ir::{Assign, BinOp, Cond, Expr, Func, Operand, Place, Precision};

/// A floating-point literal that round-trips, in `backend`'s syntax: `{:?}` of the value in the
/// target precision, with `f` (C) or `_f32` (Rust) for f32. Infinities map to
/// `HUGE_VAL`/`HUGE_VALF` (C, needs `<math.h>`) and `f64::INFINITY`/`f64::NEG_INFINITY` (Rust);
/// NaN maps to `NAN` (C) and `f64::NAN` (Rust), which the IR never needs: it refuses NaN
/// constants. The same as [`Backend::literal`].
///
/// ```
/// use gearforge_codegen::backend::{C, Rust};
/// use gearforge_codegen::{Precision, backend, literal};
/// assert_eq!(literal(0.1, Precision::F64, &C), "0.1");
/// assert_eq!(literal(0.1, Precision::F32, &C), "0.1f");
/// assert_eq!(literal(1e-9, Precision::F32, &Rust), "1e-9_f32");
/// let rust = backend("rust").unwrap();
/// assert_eq!(literal(-f64::INFINITY, Precision::F64, rust), "f64::NEG_INFINITY");
/// ```
pub fn literal(v: f64, p: Precision, backend: &dyn Backend) -> String {
    backend.literal(v, p)
}

/// Prints IR for one backend and precision.
///
/// ```
/// use gearforge_codegen::{BinOp, Expr, Operand, Precision, Printer, backend};
/// let p = Printer::new(backend("c").unwrap(), Precision::F64, "m");
/// let x = |k| Expr::Op(Operand::X(k));
/// let e = Expr::Bin(BinOp::Add, Box::new(x(0)), Box::new(Expr::Bin(BinOp::Mul, Box::new(x(1)), Box::new(x(2)))));
/// assert_eq!(p.expr(&e), "x[0] + (x[1] * x[2])");
/// ```
#[derive(Clone, Copy, Debug)]
pub struct Printer<'a> {
    /// The target.
    pub backend: &'a dyn Backend,
    /// Precision.
    pub precision: Precision,
    /// The symbol prefix (for helper functions).
    pub prefix: &'a str,
}

fn prec(e: &Expr) -> u8 {
    match e {
        // A negative constant is printed parenthesised (`operand`): a leaf too.
        Expr::Op(_) | Expr::Call(..) => 4,
        // Always parenthesised as an operand.
        Expr::Select(..) => 0,
        Expr::Neg(_) => 3,
        Expr::Bin(BinOp::Mul | BinOp::Div, ..) => 2,
        Expr::Bin(BinOp::Add | BinOp::Sub, ..) => 1,
    }
}

impl<'a> Printer<'a> {
    /// A printer for `backend` in `precision`, for the controller with symbol prefix `prefix`.
    pub fn new(backend: &'a dyn Backend, precision: Precision, prefix: &'a str) -> Printer<'a> {
        Printer {
            backend,
            precision,
            prefix,
        }
    }

    /// A literal in this printer's backend and precision.
    pub fn lit(&self, v: f64) -> String {
        self.backend.literal(v, self.precision)
    }

    fn operand(&self, o: &Operand) -> String {
        match o {
            Operand::W(k) => format!("w[{k}]"),
            Operand::X(k) => format!("x[{k}]"),
            Operand::Meas(k) => format!("meas[{k}]"),
            Operand::SetPoint => "r".into(),
            Operand::Shift(k) => format!("shift[{k}]"),
            Operand::SetPointShift => "shift".into(),
            Operand::State(v) => self.backend.state(&v.field()),
            Operand::Rho(j) => self.backend.estimate(*j),
            Operand::U => "u".into(),
            Operand::Local(l) => l.name(),
            Operand::Const(c) => {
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
                let sym = self.backend.operator(*op);
                let explicit = |x: &Expr| {
                    self.backend.explicit_precedence() && matches!(x, Expr::Bin(..)) && prec(x) != p
                };
                format!(
                    "{} {sym} {}",
                    self.wrap(a, prec(a) < p || explicit(a)),
                    self.wrap(b, prec(b) <= p || explicit(b))
                )
            }
            Expr::Neg(a) => format!("-{}", self.wrap(a, prec(a) < 3)),
            Expr::Call(f, a) => self.call(f, a),
            Expr::Select(c, a, b) => {
                // The chosen values as operands: parenthesised unless a leaf or a call.
                let operands = self.backend.select_operands();
                let side = |x: &Expr| match x {
                    // A whole value that is a constant needs no parentheses (Rust lints them).
                    Expr::Op(Operand::Const(c)) if !operands => self.lit(*c),
                    x => self.wrap(x, operands && prec(x) < 4),
                };
                self.backend.select(&self.cond(c, true), &side(a), &side(b))
            }
        }
    }

    /// A condition; `top`: the whole condition of a select (C parenthesises each comparison
    /// and each combination below it, Rust only what precedence needs).
    fn cond(&self, c: &Cond, top: bool) -> String {
        let explicit = self.backend.explicit_precedence();
        let s = match c {
            Cond::Cmp(op, a, b) => {
                // Arithmetic binds tighter than comparisons in both languages; a select operand
                // is parenthesised, and with explicit precedence (C) a binary operation too.
                let side = |x: &Expr| {
                    self.wrap(
                        x,
                        matches!(x, Expr::Select(..))
                            || (explicit && matches!(x, Expr::Bin(..) | Expr::Neg(_))),
                    )
                };
                return if explicit && !top {
                    format!("({} {} {})", side(a), op.symbol(), side(b))
                } else {
                    format!("{} {} {}", side(a), op.symbol(), side(b))
                };
            }
            Cond::And(a, b) => {
                format!("{} && {}", self.cond_side(a, true), self.cond_side(b, true))
            }
            Cond::Or(a, b) => format!(
                "{} || {}",
                self.cond_side(a, false),
                self.cond_side(b, false)
            ),
            Cond::Not(a) => match **a {
                Cond::Cmp(..) if !explicit => format!("!({})", self.cond(a, true)),
                _ => format!("!{}", self.cond_side(a, false)),
            },
        };
        if explicit && !top {
            format!("({s})")
        } else {
            s
        }
    }

    /// An operand of `&&` (`in_and`) or `||`: an `||` inside `&&` (or the reverse) is
    /// parenthesised.
    fn cond_side(&self, c: &Cond, in_and: bool) -> String {
        let inner = self.cond(c, false);
        let needs = !self.backend.explicit_precedence()
            && match c {
                Cond::Or(..) => in_and,
                Cond::And(..) => !in_and,
                _ => false,
            };
        if needs { format!("({inner})") } else { inner }
    }

    fn call(&self, f: &Func, a: &Expr) -> String {
        let b = self.backend;
        match f {
            Func::Sign => b.sign(self.precision, &self.wrap(a, prec(a) < 4)),
            Func::Clamp(lo, hi) => {
                b.clamp(self.prefix, &self.expr(a), &self.lit(*lo), &self.lit(*hi))
            }
            Func::Tanh => b.tanh(self.precision, &self.expr(a)),
            Func::Abs => b.abs(self.precision, &self.wrap(a, prec(a) < 4)),
        }
    }

    /// The type name of a real.
    pub fn real(&self) -> &'static str {
        self.backend.real(self.precision)
    }

    /// One statement, without indentation or a newline.
    pub fn stmt(&self, a: &Assign) -> String {
        let real = self.real();
        // A whole right-hand side that is a constant needs no parentheses (Rust lints them).
        let rhs = |e: &Expr| match e {
            Expr::Op(Operand::Const(c)) => self.lit(*c),
            e => self.expr(e),
        };
        match a.dst {
            Place::Local(l) => self.backend.declare(real, &l.name(), &rhs(&a.expr)),
            Place::Reassign(l) => self.backend.reassign(real, &l.name(), &rhs(&a.expr)),
            Place::Rho(j) => {
                let place = self.operand(&Operand::Rho(j));
                // rho[j] = rho[j] - t  is printed  rho[j] -= t  (the same evaluation).
                match &a.expr {
                    Expr::Bin(op @ (BinOp::Sub | BinOp::Add), l, r)
                        if **l == Expr::Op(Operand::Rho(j)) =>
                    {
                        self.backend.store(&place, Some(*op), &self.expr(r))
                    }
                    e => self.backend.store(&place, None, &self.expr(e)),
                }
            }
            Place::State(v) => {
                let place = self.backend.state(&v.field());
                // Likewise v = v - t  is printed  v -= t (and v = v * t, v *= t).
                match &a.expr {
                    Expr::Bin(op @ (BinOp::Sub | BinOp::Add | BinOp::Mul), l, r)
                        if **l == Expr::Op(Operand::State(v)) =>
                    {
                        self.backend.store(&place, Some(*op), &self.expr(r))
                    }
                    e => self.backend.store(&place, None, &rhs(e)),
                }
            }
        }
    }
}
