use super::eval::Value;
use super::language::Math;
use super::number::Number;
use std::f64::consts::{FRAC_PI_2, PI};

/// A closed interval `[lo, hi]` of reals, rounded outward by one ulp at each operation so that
/// it encloses the exact result. An interval with a NaN bound means "undefined somewhere".
///
/// ```
/// use gearforge_core::expr::Interval;
/// let x = Interval::new(-1.0, 2.0);
/// let sq = x.powi(2);
/// assert!(sq.lo() <= 0.0 && sq.lo() > -1e-300 && sq.hi() >= 4.0);
/// assert_eq!(x.sign(), None);
/// assert_eq!(Interval::new(0.5, 1.0).sign(), Some(1));
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    lo: f64,
    hi: f64,
}

impl Interval {
    /// `[lo, hi]` (swapped if given in the wrong order).
    pub fn new(lo: f64, hi: f64) -> Self {
        if lo <= hi {
            Interval { lo, hi }
        } else {
            Interval { lo: hi, hi: lo }
        }
    }
    /// The single point `x`.
    pub fn point(x: f64) -> Self {
        Interval { lo: x, hi: x }
    }
    /// The whole real line.
    pub fn entire() -> Self {
        Interval {
            lo: f64::NEG_INFINITY,
            hi: f64::INFINITY,
        }
    }
    /// Lower bound.
    pub fn lo(&self) -> f64 {
        self.lo
    }
    /// Upper bound.
    pub fn hi(&self) -> f64 {
        self.hi
    }
    /// Whether `x` lies inside.
    pub fn contains(&self, x: f64) -> bool {
        self.lo <= x && x <= self.hi
    }
    /// `Some(1)` if every value is positive, `Some(-1)` if every value is negative, else `None`.
    pub fn sign(&self) -> Option<i8> {
        if self.lo > 0.0 {
            Some(1)
        } else if self.hi < 0.0 {
            Some(-1)
        } else {
            None
        }
    }
    /// The intersection with `o` (both enclose the same quantity, so it is not empty).
    pub fn intersect(&self, o: &Interval) -> Interval {
        if self.lo.is_nan() || self.hi.is_nan() {
            return *o;
        }
        if o.lo.is_nan() || o.hi.is_nan() {
            return *self;
        }
        Interval::new(self.lo.max(o.lo), self.hi.min(o.hi))
    }
    fn out(lo: f64, hi: f64) -> Self {
        Interval::new(lo.next_down(), hi.next_up())
    }
    fn undefined() -> Self {
        Interval {
            lo: f64::NAN,
            hi: f64::NAN,
        }
    }
    /// `self^k` for an integer `k`.
    pub fn powi(&self, k: i32) -> Interval {
        if k < 0 {
            // |i32::MIN| is no i32: the magnitude is taken unsigned.
            return Interval::point(1.0) / self.powu(k.unsigned_abs());
        }
        self.powu(k.unsigned_abs())
    }
    /// `self^k` for `k >= 0`.
    fn powu(&self, k: u32) -> Interval {
        if k == 0 {
            return Interval::point(1.0);
        }
        if k == 1 {
            return *self;
        }
        let pow = |x: f64| match i32::try_from(k) {
            Ok(k) => x.powi(k),
            Err(_) => x.powf(f64::from(k)),
        };
        let (a, b) = (pow(self.lo), pow(self.hi));
        if k % 2 == 1 || self.lo >= 0.0 {
            Interval::out(a, b)
        } else if self.hi <= 0.0 {
            Interval::out(b, a)
        } else {
            Interval::new(0.0, a.max(b).next_up())
        }
    }
    fn monotone(&self, f: fn(f64) -> f64) -> Interval {
        Interval::out(f(self.lo), f(self.hi))
    }
    fn cos_range(&self) -> Interval {
        if !(self.hi - self.lo).is_finite() || self.hi - self.lo >= 2.0 * PI {
            return Interval::new(-1.0, 1.0);
        }
        let (mut lo, mut hi) = (
            self.lo.cos().min(self.hi.cos()),
            self.lo.cos().max(self.hi.cos()),
        );
        // Extrema of cos at k*pi: +1 for even k, -1 for odd k.
        let k0 = (self.lo / PI).ceil() as i64;
        let k1 = (self.hi / PI).floor() as i64;
        for k in k0..=k1 {
            if k % 2 == 0 {
                hi = 1.0;
            } else {
                lo = -1.0;
            }
        }
        Interval::new(lo.next_down().max(-1.0), hi.next_up().min(1.0))
    }
}

impl Value for Interval {
    fn number(n: &Number) -> Self {
        let x = n.to_f64();
        if n.to_integer().is_some() && x.abs() < 9e15 {
            Interval::point(x)
        } else {
            Interval::out(x, x)
        }
    }
    fn add(&self, o: &Self) -> Self {
        if *o == Interval::point(0.0) {
            return *self;
        }
        if *self == Interval::point(0.0) {
            return *o;
        }
        Interval::out(self.lo + o.lo, self.hi + o.hi)
    }
    fn sub(&self, o: &Self) -> Self {
        Interval::out(self.lo - o.hi, self.hi - o.lo)
    }
    fn mul(&self, o: &Self) -> Self {
        // Exact cases: multiplying by the point 1 changes nothing.
        if *o == Interval::point(1.0) {
            return *self;
        }
        if *self == Interval::point(1.0) {
            return *o;
        }
        let c = [
            self.lo * o.lo,
            self.lo * o.hi,
            self.hi * o.lo,
            self.hi * o.hi,
        ];
        if c.iter().any(|x| x.is_nan()) {
            // 0 * inf: the product is unbounded but defined.
            return Interval::entire();
        }
        let lo = c.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = c.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        Interval::out(lo, hi)
    }
    fn div(&self, o: &Self) -> Self {
        if o.lo <= 0.0 && o.hi >= 0.0 {
            return Interval::entire();
        }
        self.mul(&Interval::out(1.0 / o.hi, 1.0 / o.lo))
    }
    fn pow(&self, o: &Self, exponent: Option<&Number>) -> Self {
        if let Some(k) = exponent
            .and_then(Number::to_integer)
            .and_then(|k| i32::try_from(k).ok())
        {
            return self.powi(k);
        }
        if self.lo <= 0.0 {
            return Interval::undefined();
        }
        // x^y = exp(y ln x), monotone in each argument on x > 0.
        let c = [
            self.lo.powf(o.lo),
            self.lo.powf(o.hi),
            self.hi.powf(o.lo),
            self.hi.powf(o.hi),
        ];
        let lo = c.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = c.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        Interval::out(lo, hi)
    }
    fn neg(&self) -> Self {
        Interval::new(-self.hi, -self.lo)
    }
    fn apply(&self, f: &Math) -> Self {
        match f {
            Math::Cos(_) => self.cos_range(),
            Math::Sin(_) => Interval::out(self.lo - FRAC_PI_2, self.hi - FRAC_PI_2).cos_range(),
            Math::Tan(_) => {
                // Monotone between consecutive poles at pi/2 + k pi.
                let k0 = ((self.lo - FRAC_PI_2) / PI).floor();
                let k1 = ((self.hi - FRAC_PI_2) / PI).floor();
                if k0 == k1 && self.hi - self.lo < PI {
                    self.monotone(f64::tan)
                } else {
                    Interval::entire()
                }
            }
            Math::Exp(_) => {
                let r = self.monotone(f64::exp);
                Interval::new(r.lo.max(0.0), r.hi)
            }
            Math::Log(_) if self.lo > 0.0 => self.monotone(f64::ln),
            Math::Sqrt(_) if self.lo >= 0.0 => {
                let r = self.monotone(f64::sqrt);
                Interval::new(r.lo.max(0.0), r.hi)
            }
            _ => Interval::undefined(),
        }
    }
}

macro_rules! interval_op {
    ($tr:ident, $f:ident, $via:ident) => {
        impl std::ops::$tr for Interval {
            type Output = Interval;
            fn $f(self, o: Interval) -> Interval {
                Value::$via(&self, &o)
            }
        }
    };
}
interval_op!(Add, add, add);
interval_op!(Sub, sub, sub);
interval_op!(Mul, mul, mul);
interval_op!(Div, div, div);

impl std::ops::Neg for Interval {
    type Output = Interval;
    fn neg(self) -> Interval {
        Value::neg(&self)
    }
}
