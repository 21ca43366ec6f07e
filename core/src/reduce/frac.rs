//! Exact rational functions `num / den` of Laurent polynomials.

use super::ReduceError;
use super::poly::{AtomId, Atoms, Mono, Poly};
use crate::expr::{Expr, Interval, Number};

/// `num / den`, normalised: the monomial content of `den` is moved into `num` (Laurent), a
/// constant `den` is divided out, so `den` is 1 or a polynomial with at least two terms.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Frac {
    /// Numerator.
    pub num: Poly,
    /// Denominator (1, or not a monomial).
    pub den: Poly,
}

impl Frac {
    /// A polynomial.
    pub fn poly(p: Poly) -> Frac {
        Frac {
            num: p,
            den: Poly::one(),
        }
    }

    /// `num / den`, normalised. `den` must not be zero.
    pub fn new(num: Poly, den: Poly) -> Result<Frac, ReduceError> {
        if den.is_zero() {
            return Err(ReduceError::Arithmetic(
                "division by an expression that is identically zero".into(),
            ));
        }
        let content = den.monomial_content();
        let (mut num, mut den) = if content == Mono::one() {
            (num, den)
        } else {
            let inv = content.inv();
            (
                num.mul_monomial(&inv, &Number::one())?,
                den.mul_monomial(&inv, &Number::one())?,
            )
        };
        if let Some((m, c)) = den.as_monomial() {
            // A monomial left over is a constant (the content took every atom).
            let (m, c) = (m.clone(), *c);
            let ic = Number::one()
                .checked_div(&c)
                .ok_or_else(|| ReduceError::Arithmetic("coefficient overflow".into()))?;
            num = num.mul_monomial(&m.inv(), &ic)?;
            den = Poly::one();
        } else if let Some((_, c)) = den.0.iter().next() {
            // Make the first term of the denominator positive, for a canonical sign.
            if c.is_negative() {
                num = num.neg()?;
                den = den.neg()?;
            }
        }
        Ok(Frac { num, den })
    }

    /// Whether it is identically zero.
    pub fn is_zero(&self) -> bool {
        self.num.is_zero()
    }

    /// Whether `self == o` as rational functions (cross-multiplication).
    pub fn same_as(&self, o: &Frac) -> Result<bool, ReduceError> {
        Ok(self.num.mul(&o.den)? == o.num.mul(&self.den)?)
    }

    /// `self * o`.
    pub fn mul(&self, o: &Frac) -> Result<Frac, ReduceError> {
        Frac::new(self.num.mul(&o.num)?, self.den.mul(&o.den)?)
    }

    /// The value, given each atom's value.
    pub fn eval(&self, value: &dyn Fn(AtomId) -> f64) -> f64 {
        self.num.eval(value) / self.den.eval(value)
    }

    /// An enclosure, given each atom's interval.
    pub fn eval_interval(&self, value: &dyn Fn(AtomId) -> Interval) -> Interval {
        if self.den == Poly::one() {
            self.num.eval_interval(value)
        } else {
            self.num.eval_interval(value) / self.den.eval_interval(value)
        }
    }

    /// The atoms used.
    pub fn atoms(&self) -> std::collections::BTreeSet<AtomId> {
        let mut a = self.num.atoms();
        a.extend(self.den.atoms());
        a
    }

    /// The expanded expression `num` or `(num)/(den)`, with the numerator's monomial content
    /// and sign factored out: `-c*cos(delta)^2*(b1*r2^2 + b2*r1^2)/(J1*J2)`.
    pub fn to_expr(&self, atoms: &Atoms) -> Expr {
        let content = self.num.monomial_content();
        let lead = self.num.0.values().next().copied().unwrap_or(Number::one());
        let negate = lead.is_negative() && self.num.0.values().all(Number::is_negative);
        let rest = (self.num.0.len() > 1 && content != Mono::one()).then(|| {
            self.num
                .mul_monomial(&content.inv(), &Number::int(if negate { -1 } else { 1 }))
        });
        let mut b = crate::expr::Builder::default();
        let num = match rest {
            Some(Ok(rest)) => {
                let c = Poly::monomial(content, Number::one()).write(&mut b, atoms);
                let r = rest.write(&mut b, atoms);
                let e = b.push(crate::expr::Math::Mul([c, r]));
                if negate {
                    b.push(crate::expr::Math::Neg([e]))
                } else {
                    e
                }
            }
            _ => self.num.write(&mut b, atoms),
        };
        if self.den != Poly::one() {
            let d = self.den.write(&mut b, atoms);
            b.push(crate::expr::Math::Div([num, d]));
        }
        b.finish()
    }
}
