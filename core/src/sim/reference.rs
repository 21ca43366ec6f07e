//! References w(t) with their time derivatives.

use super::error::{SimError, check_finite, check_nonneg};
use crate::control::reference_filter::ReferenceFilter;
use std::fmt;

/// A reference signal w(t) with derivatives.
pub trait Reference {
    /// Fills `out` with w(t), w'(t), ..., w^(len-1)(t), `len = out.len()`.
    fn eval(&self, t: f64, out: &mut [f64]);

    /// How many leading entries (w, w', ...) [`eval`](Reference::eval) can fill; `None` (the
    /// default) means any number. The simulator checks that n + 1 are available.
    fn max_len(&self) -> Option<usize> {
        None
    }
}

/// w(t) = amplitude sin(frequency t), frequency in rad/s, with exact derivatives
/// w^(k) = amplitude frequency^k sin(frequency t + k pi/2).
///
/// ```
/// use gearforge_core::sim::{Reference, Sine};
/// let r = Sine { amplitude: 2.0, frequency: 0.5 };
/// let mut w = [0.0; 3];
/// r.eval(0.0, &mut w);
/// assert_eq!(w, [0.0, 1.0, 0.0]);
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sine {
    /// Amplitude.
    pub amplitude: f64,
    /// Angular frequency in rad/s.
    pub frequency: f64,
}

impl Reference for Sine {
    fn eval(&self, t: f64, out: &mut [f64]) {
        let (s, c) = (self.frequency * t).sin_cos();
        let mut scale = self.amplitude;
        for (k, o) in out.iter_mut().enumerate() {
            *o = scale
                * match k % 4 {
                    0 => s,
                    1 => c,
                    2 => -s,
                    _ => -c,
                };
            scale *= self.frequency;
        }
    }
}

/// A smooth polynomial step from 0 to `amplitude` over [start, start + rise_time].
///
/// With tau = (t - start) / rise_time and N = `order`, w(t) = amplitude S_N(tau) where
/// S_N(tau) = sum_{k=0..N} (-1)^k C(N+k, k) C(2N+1, N-k) tau^(N+1+k) is the unique polynomial of
/// degree 2N+1 with S_N(0) = 0, S_N(1) = 1 and derivatives 1..N vanishing at both ends
/// (N = 1: 3 tau^2 - 2 tau^3). Before `start` w = 0, after `start + rise_time` w = amplitude,
/// and all derivatives are 0 outside the rise. Derivatives are computed exactly from the
/// polynomial (w^(m) = amplitude S_N^(m)(tau) / rise_time^m); so w is N times continuously
/// differentiable, and derivative N+1 jumps at the knots. Choose N >= n for a plant of order n
/// so that w..w^(n-1) are continuous.
///
/// A `rise_time` that is zero, negative or not finite gives an ideal step (w = amplitude for
/// t >= start); an `order` above [`SmoothStep::MAX_ORDER`] gives NaN (see [`SmoothStep::new`]).
///
/// ```
/// use gearforge_core::sim::{Reference, SmoothStep};
/// let r = SmoothStep::new(1.0, 0.0, 2.0, 1).unwrap();
/// let mut w = [0.0; 2];
/// r.eval(1.0, &mut w);
/// assert_eq!(w, [0.5, 0.75]); // 3/4 = amplitude * 6 tau (1 - tau) / rise_time at tau = 1/2
/// r.eval(3.0, &mut w);
/// assert_eq!(w, [1.0, 0.0]);
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SmoothStep {
    /// Final value.
    pub amplitude: f64,
    /// Start of the rise.
    pub start: f64,
    /// Duration of the rise.
    pub rise_time: f64,
    /// N: derivatives 1..N vanish at both ends; the polynomial has degree 2N+1.
    pub order: usize,
}

impl SmoothStep {
    /// The largest supported `order` (higher orders lose all precision in f64).
    pub const MAX_ORDER: usize = 32;

    /// A validated smooth step: finite `amplitude` and `start`, `rise_time` > 0 and finite,
    /// `order` <= [`MAX_ORDER`](SmoothStep::MAX_ORDER).
    pub fn new(amplitude: f64, start: f64, rise_time: f64, order: usize) -> Result<Self, SimError> {
        check_finite("amplitude", amplitude)?;
        check_finite("start", start)?;
        check_nonneg("rise_time", rise_time)?;
        if rise_time == 0.0 {
            return Err(SimError::invalid("rise_time", "0.0 is not positive"));
        }
        if order > Self::MAX_ORDER {
            return Err(SimError::invalid(
                "order",
                format!("{order} exceeds the maximum {}", Self::MAX_ORDER),
            ));
        }
        Ok(SmoothStep {
            amplitude,
            start,
            rise_time,
            order,
        })
    }
}

/// The binomial coefficient C(n, k) in f64 (exact for the sizes used here).
fn binomial(n: usize, k: usize) -> f64 {
    if k > n {
        return 0.0;
    }
    let k = k.min(n - k);
    let mut c = 1.0;
    for i in 0..k {
        c = c * (n - i) as f64 / (i + 1) as f64;
    }
    c.round()
}

/// Coefficient of tau^j in S_N (nonzero for N+1 <= j <= 2N+1).
fn smooth_coef(n: usize, j: usize) -> f64 {
    if j < n + 1 || j > 2 * n + 1 {
        return 0.0;
    }
    let k = j - n - 1;
    let sign = if k.is_multiple_of(2) { 1.0 } else { -1.0 };
    sign * binomial(n + k, k) * binomial(2 * n + 1, n - k)
}

/// j (j-1) ... (j-m+1).
fn falling(j: usize, m: usize) -> f64 {
    (0..m).map(|i| (j - i) as f64).product()
}

impl Reference for SmoothStep {
    fn eval(&self, t: f64, out: &mut [f64]) {
        out.fill(0.0);
        let Some(first) = out.first_mut() else { return };
        if self.order > Self::MAX_ORDER {
            out.fill(f64::NAN);
            return;
        }
        if !(self.rise_time > 0.0 && self.rise_time.is_finite()) {
            if t >= self.start {
                *first = self.amplitude;
            }
            return;
        }
        let tau = (t - self.start) / self.rise_time;
        if tau <= 0.0 || tau.is_nan() {
            return;
        }
        if tau >= 1.0 {
            *first = self.amplitude;
            return;
        }
        // Evaluate near the nearer knot for accuracy: S(tau) = 1 - S(1 - tau), hence
        // S^(m)(tau) = (-1)^(m+1) S^(m)(1 - tau) for m >= 1.
        let mirrored = tau > 0.5;
        let sigma = if mirrored {
            (self.start + self.rise_time - t) / self.rise_time
        } else {
            tau
        };
        let n = self.order;
        let degree = 2 * n + 1;
        let mut scale = self.amplitude;
        for (m, o) in out.iter_mut().enumerate() {
            if m > degree {
                break;
            }
            let value = smooth_derivative(n, m, sigma);
            *o = if !mirrored {
                scale * value
            } else if m == 0 {
                scale * (1.0 - value)
            } else if m.is_multiple_of(2) {
                -scale * value
            } else {
                scale * value
            };
            scale /= self.rise_time;
        }
    }
}

/// S_N^(m)(tau), m <= 2N+1: Horner over j = 2N+1 down to j0 = max(N+1, m), times tau^(j0-m).
fn smooth_derivative(n: usize, m: usize, tau: f64) -> f64 {
    let degree = 2 * n + 1;
    let j0 = (n + 1).max(m);
    let mut acc = 0.0;
    for j in (j0..=degree).rev() {
        acc = acc * tau + smooth_coef(n, j) * falling(j, m);
    }
    let mut p = 1.0;
    for _ in m..j0 {
        p *= tau;
    }
    acc * p
}

/// A reference given by one closure per derivative order: `derivatives[k]` is w^(k)(t).
/// Entries beyond the closures given are filled with NaN (and the simulator refuses to run
/// with too few, see [`Reference::max_len`]).
///
/// ```
/// use gearforge_core::sim::{FnReference, Reference};
/// let r = FnReference::new(vec![Box::new(|t: f64| t * t), Box::new(|t: f64| 2.0 * t)]);
/// let mut w = [0.0; 2];
/// r.eval(3.0, &mut w);
/// assert_eq!(w, [9.0, 6.0]);
/// ```
pub struct FnReference {
    /// w, w', w'', ... as closures of time.
    pub derivatives: Vec<Box<dyn Fn(f64) -> f64 + Send + Sync>>,
}

impl FnReference {
    /// Wraps the closures w, w', w'', ...
    pub fn new(derivatives: Vec<Box<dyn Fn(f64) -> f64 + Send + Sync>>) -> Self {
        FnReference { derivatives }
    }
}

impl fmt::Debug for FnReference {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("FnReference")
            .field("derivatives", &self.derivatives.len())
            .finish()
    }
}

impl Reference for FnReference {
    fn eval(&self, t: f64, out: &mut [f64]) {
        for (k, o) in out.iter_mut().enumerate() {
            *o = self.derivatives.get(k).map_or(f64::NAN, |f| f(t));
        }
    }

    fn max_len(&self) -> Option<usize> {
        Some(self.derivatives.len())
    }
}

/// A piecewise-constant set-point: `steps` are `(time, value)` pairs with increasing times;
/// r(t) is the value of the last step at or before t, 0 before the first. It has no
/// derivatives ([`Reference::max_len`] is 1): it is meant for a reference filter
/// ([`Simulation::reference_filter`](super::Simulation::reference_filter)).
///
/// ```
/// use gearforge_core::sim::{Reference, Steps};
/// let r = Steps::new(vec![(0.5, 1.0), (2.0, -0.25)]);
/// let mut w = [0.0; 1];
/// r.eval(0.4, &mut w);
/// assert_eq!(w, [0.0]);
/// r.eval(0.5, &mut w);
/// assert_eq!(w, [1.0]);
/// r.eval(7.0, &mut w);
/// assert_eq!(w, [-0.25]);
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct Steps {
    steps: Vec<(f64, f64)>,
}

impl Steps {
    /// The set-point given by `steps` (sorted by time here if they are not).
    pub fn new(mut steps: Vec<(f64, f64)>) -> Self {
        steps.sort_by(|a, b| a.0.total_cmp(&b.0));
        Steps { steps }
    }
}

impl Reference for Steps {
    fn eval(&self, t: f64, out: &mut [f64]) {
        let after = self.steps.partition_point(|(at, _)| *at <= t);
        let value = after.checked_sub(1).map_or(0.0, |i| self.steps[i].1);
        for (k, o) in out.iter_mut().enumerate() {
            *o = if k == 0 { value } else { f64::NAN };
        }
    }

    fn max_len(&self) -> Option<usize> {
        Some(1)
    }
}

/// What the controller is given at time t: `reference`'s w .. w^(n) (`w.len()` entries), or,
/// with a reference filter, the filter's output, after which the filter takes the set-point
/// r(t) (the reference's value).
pub(crate) fn sample(
    reference: &(impl Reference + ?Sized),
    filter: Option<&mut ReferenceFilter>,
    t: f64,
    w: &mut [f64],
) {
    match filter {
        Some(f) => {
            let Some(first) = w.first_mut() else { return };
            reference.eval(t, std::slice::from_mut(first));
            let r = *first;
            f.step(r, w);
        }
        None => reference.eval(t, w),
    }
}
