//! Derivatives by truncated Taylor series (Taylor-mode automatic differentiation).
//!
//! An expression of one variable t is evaluated in the arithmetic of truncated series
//! a_0 + a_1 h + ... + a_N h^N about t, where a_k = f^(k)(t)/k!. Each operation maps the
//! operands' coefficients to the result's by the usual recurrences (the Cauchy product, the
//! quotient, and the linear recurrences of exp, log, sin/cos and powers), so the N-th
//! derivative costs O(N^2) per node of the expression, however the symbolic derivative would
//! swell (`sin(2*t)/(1+t)` differentiated 16 times symbolically takes seconds and gigabytes).

use super::eval::{EvalError, Value, fold};
use super::language::{Expr, Math};
use super::number::Number;

/// A truncated Taylor series; a shorter one is padded with zeros (a constant has length 1).
#[derive(Clone, Debug)]
struct Series(Vec<f64>);

impl Series {
    fn at(&self, k: usize) -> f64 {
        self.0.get(k).copied().unwrap_or(0.0)
    }
    fn len2(&self, o: &Series) -> usize {
        self.0.len().max(o.0.len())
    }
    fn constant(c: f64) -> Series {
        Series(vec![c])
    }
    /// `exp(self)`.
    fn exp(&self) -> Series {
        let a = &self.0;
        let mut e = vec![a[0].exp(); a.len()];
        for k in 1..a.len() {
            let s: f64 = (1..=k).map(|j| j as f64 * a[j] * e[k - j]).sum();
            e[k] = s / k as f64;
        }
        Series(e)
    }
    /// `log(self)`.
    fn ln(&self) -> Series {
        let a = &self.0;
        let mut l = vec![a[0].ln(); a.len()];
        for k in 1..a.len() {
            let s: f64 = (1..k).map(|j| j as f64 * l[j] * a[k - j]).sum();
            l[k] = (a[k] - s / k as f64) / a[0];
        }
        Series(l)
    }
    /// `(sin(self), cos(self))`.
    fn sin_cos(&self) -> (Series, Series) {
        let a = &self.0;
        let mut s = vec![a[0].sin(); a.len()];
        let mut c = vec![a[0].cos(); a.len()];
        for k in 1..a.len() {
            let (mut ds, mut dc) = (0.0, 0.0);
            for j in 1..=k {
                ds += j as f64 * a[j] * c[k - j];
                dc += j as f64 * a[j] * s[k - j];
            }
            s[k] = ds / k as f64;
            c[k] = -dc / k as f64;
        }
        (Series(s), Series(c))
    }
    /// `sqrt(self)`.
    fn sqrt(&self) -> Series {
        let a = &self.0;
        let mut r = vec![a[0].sqrt(); a.len()];
        for k in 1..a.len() {
            let s: f64 = (1..k).map(|j| r[j] * r[k - j]).sum();
            r[k] = (a[k] - s) / (2.0 * r[0]);
        }
        Series(r)
    }
    /// `self^b` for a constant real b, where self's value is not 0.
    fn powf(&self, b: f64) -> Series {
        let a = &self.0;
        let mut p = vec![a[0].powf(b); a.len()];
        for k in 1..a.len() {
            let s: f64 = (1..=k)
                .map(|j| ((b + 1.0) * j as f64 - k as f64) * a[j] * p[k - j])
                .sum();
            p[k] = s / (k as f64 * a[0]);
        }
        Series(p)
    }
    /// `self^k` for an integer k, by squaring (exact at a zero value, unlike `powf`).
    fn powi(&self, k: i64) -> Series {
        let mut base = self.clone();
        let mut acc = Series::constant(1.0);
        let mut e = k.unsigned_abs();
        while e > 0 {
            if e & 1 == 1 {
                acc = acc.mul(&base);
            }
            e >>= 1;
            if e > 0 {
                base = base.mul(&base);
            }
        }
        if k < 0 {
            Series::constant(1.0).div(&acc)
        } else {
            acc
        }
    }
}

impl Value for Series {
    fn number(n: &Number) -> Self {
        Series::constant(n.to_f64())
    }
    fn add(&self, o: &Self) -> Self {
        Series((0..self.len2(o)).map(|k| self.at(k) + o.at(k)).collect())
    }
    fn sub(&self, o: &Self) -> Self {
        Series((0..self.len2(o)).map(|k| self.at(k) - o.at(k)).collect())
    }
    fn mul(&self, o: &Self) -> Self {
        Series(
            (0..self.len2(o))
                .map(|k| (0..=k).map(|j| self.at(j) * o.at(k - j)).sum())
                .collect(),
        )
    }
    fn div(&self, o: &Self) -> Self {
        let n = self.len2(o);
        let mut q = Vec::with_capacity(n);
        for k in 0..n {
            let s: f64 = (1..=k).map(|j| o.at(j) * q[k - j]).sum();
            q.push((self.at(k) - s) / o.at(0));
        }
        Series(q)
    }
    fn pow(&self, o: &Self, exponent: Option<&Number>) -> Self {
        match exponent.and_then(Number::to_integer) {
            Some(k) if k.unsigned_abs() <= 64 => self.powi(k as i64),
            _ if o.0.len() == 1 => self.powf(o.0[0]),
            // A varying exponent: a^b = exp(b log a).
            _ => o.mul(&self.ln()).exp(),
        }
    }
    fn neg(&self) -> Self {
        Series(self.0.iter().map(|x| -x).collect())
    }
    fn apply(&self, f: &Math) -> Self {
        match f {
            Math::Sin(_) => self.sin_cos().0,
            Math::Cos(_) => self.sin_cos().1,
            Math::Tan(_) => {
                let (s, c) = self.sin_cos();
                s.div(&c)
            }
            Math::Exp(_) => self.exp(),
            Math::Log(_) => self.ln(),
            Math::Sqrt(_) => self.sqrt(),
            _ => Series(vec![f64::NAN; self.0.len()]),
        }
    }
}

impl Expr {
    /// The value and the first `order` derivatives with respect to the symbol `var` at
    /// `var = at`, other symbols taking the constant values `env` gives: `[f, f', .., f^(order)]`.
    ///
    /// ```
    /// use gearforge_core::expr::Expr;
    /// let e = Expr::parse("t^3 + sin(t)").unwrap();
    /// let d = e.derivatives("t", 0.5, 4, &|_| None).unwrap();
    /// let exact = [0.125 + 0.5f64.sin(), 0.75 + 0.5f64.cos(), 3.0 - 0.5f64.sin(), 6.0 - 0.5f64.cos(), 0.5f64.sin()];
    /// for (a, b) in d.iter().zip(exact) {
    ///     assert!((a - b).abs() < 1e-14, "{a} {b}");
    /// }
    /// ```
    pub fn derivatives(
        &self,
        var: &str,
        at: f64,
        order: usize,
        env: &dyn Fn(&str) -> Option<f64>,
    ) -> Result<Vec<f64>, EvalError> {
        let mut t = vec![0.0; order + 1];
        t[0] = at;
        if order > 0 {
            t[1] = 1.0;
        }
        let t = Series(t);
        let s = fold(self, &|name: &str| {
            if name == var {
                Some(t.clone())
            } else {
                env(name).map(Series::constant)
            }
        })?;
        // Coefficient k is f^(k)/k!; a constant result is padded to the order asked.
        let mut factorial = 1.0;
        Ok((0..=order)
            .map(|k| {
                if k > 0 {
                    factorial *= k as f64;
                }
                s.at(k) * factorial
            })
            .collect())
    }
}
