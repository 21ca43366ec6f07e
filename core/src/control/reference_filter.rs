//! The reference filter: a set-point r in, w = (w, w', .., w^(n)) out, so that firmware supplies
//! a set-point and the generated code the derivatives the law needs (docs/method.md, 3.6).
//!
//! It is the (n+1)-th order filter bandwidth^(n+1) / (s + bandwidth)^(n+1), with the state
//! q = (w, w', .., w^(n)) in companion form, discretised exactly with r held over each sample
//! (a set-point that steps at a sample instant gives exactly the continuous filter's response
//! at the samples). Each sample outputs q, then takes r: w at sample k depends on the set-points
//! before it.

use super::kfilter::chain_sum;
use super::{Choice, MAX_POLE_SAMPLE_PRODUCT, err, sig};
use crate::model::{ControllerSpec, Model, ModelError};
use nalgebra::DMatrix;

/// A designed reference filter.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceFilterDesign {
    /// Its bandwidth (rad/s): every pole at -bandwidth.
    pub bandwidth: f64,
    /// exp(A T_s), (n+1) x (n+1), row-major.
    pub phi: Vec<Vec<f64>>,
    /// The weight of the held set-point (n+1).
    pub gamma: Vec<f64>,
}

impl ReferenceFilterDesign {
    /// The filter order n + 1 (the length of w).
    pub fn order(&self) -> usize {
        self.gamma.len()
    }
}

/// The filter for a normal form of order `n` (so w has n + 1 entries); `Err` with the reason.
pub fn design(n: usize, bandwidth: f64, ts: f64) -> Result<ReferenceFilterDesign, String> {
    let order = n + 1;
    if !(bandwidth > 0.0 && bandwidth.is_finite() && ts > 0.0) {
        return Err(format!("the bandwidth must be positive, not {bandwidth}"));
    }
    // Scaled by the bandwidth (q_k / bandwidth^k, time bandwidth t): the companion matrix of
    // (s + 1)^(n+1), with the set-point entering the last row.
    let binomial =
        |k: usize| -> f64 { (0..k).fold(1.0, |acc, i| acc * (order - i) as f64 / (i + 1) as f64) };
    let h = bandwidth * ts;
    let mut m = DMatrix::<f64>::zeros(order + 1, order + 1);
    for i in 0..order - 1 {
        m[(i, i + 1)] = h;
    }
    for k in 0..order {
        m[(order - 1, k)] = -binomial(k) * h;
    }
    m[(order - 1, order)] = h;
    let e = m.exp();
    let sc = |k: usize| bandwidth.powi(k as i32);
    let phi: Vec<Vec<f64>> = (0..order)
        .map(|i| (0..order).map(|j| e[(i, j)] * sc(i) / sc(j)).collect())
        .collect();
    let gamma: Vec<f64> = (0..order).map(|i| e[(i, order)] * sc(i)).collect();
    if phi.iter().flatten().chain(&gamma).all(|v| v.is_finite()) {
        Ok(ReferenceFilterDesign {
            bandwidth,
            phi,
            gamma,
        })
    } else {
        Err("the reference filter's numbers overflow f64".to_owned())
    }
}

/// The reference filter at run time, in the generated code's order of evaluation.
///
/// ```
/// use gearforge_core::control::reference_filter::{ReferenceFilter, design};
/// let mut f = ReferenceFilter::new(design(2, 50.0, 1e-3).unwrap());
/// let mut w = [0.0; 3];
/// for _ in 0..2000 {
///     f.step(0.5, &mut w);
/// }
/// assert!((w[0] - 0.5).abs() < 1e-9 && w[1].abs() < 1e-6);
/// ```
#[derive(Clone, Debug)]
pub struct ReferenceFilter {
    d: ReferenceFilterDesign,
    q: Vec<f64>,
    next: Vec<f64>,
}

impl ReferenceFilter {
    /// At rest at 0.
    pub fn new(d: ReferenceFilterDesign) -> Self {
        let order = d.order();
        ReferenceFilter {
            d,
            q: vec![0.0; order],
            next: vec![0.0; order],
        }
    }

    /// Back at rest at 0.
    pub fn reset(&mut self) {
        self.q.iter_mut().for_each(|v| *v = 0.0);
    }

    /// Moves the frame of the set-point: from the next sample on it is given less `shift`,
    /// and w comes less `shift` (the filter's angle moves; its rates do not).
    pub fn rebase(&mut self, shift: f64) {
        if let Some(q) = self.q.first_mut() {
            *q -= shift;
        }
    }

    /// One sample: `w` gets this sample's w .. w^(n) (as many as it has room for, n + 1 in
    /// use), then the filter takes the set-point `r`, held until the next sample.
    pub fn step(&mut self, r: f64, w: &mut [f64]) {
        for (out, q) in w.iter_mut().zip(&self.q) {
            *out = *q;
        }
        for (i, row) in self.d.phi.iter().enumerate() {
            let terms = row.iter().zip(&self.q).map(|(p, q)| (*p, *q));
            self.next[i] = chain_sum(terms.chain([(self.d.gamma[i], r)]));
        }
        std::mem::swap(&mut self.q, &mut self.next);
    }
}

/// The filter of `controller.reference_filter` (`None` without it), the error at its key when
/// it is too fast for the sample time, and its line of the rationale.
pub(super) fn from_spec(
    model: &Model,
    spec: &ControllerSpec,
    n: usize,
    errors: &mut Vec<ModelError>,
    rationale: &mut Vec<Choice>,
) -> Option<ReferenceFilterDesign> {
    let ts = spec.sample_time.value;
    match &spec.reference_filter {
        Some(b) if b.value * ts > MAX_POLE_SAMPLE_PRODUCT => {
            errors.push(err(
                model,
                b.loc,
                "controller.reference_filter.bandwidth",
                format!(
                    "a reference filter at {} rad/s is too fast for the sample time {} s: keep \
                     bandwidth x Ts at or below {MAX_POLE_SAMPLE_PRODUCT}",
                    sig(b.value),
                    sig(ts)
                ),
            ));
            None
        }
        Some(b) => match design(n, b.value, ts) {
            Ok(f) => {
                rationale.push(Choice::new(
                    "reference filter",
                    format!("{} poles at -{} rad/s", n + 1, sig(b.value)),
                    "given (controller.reference_filter): the set-point's w .. w^(n)".to_owned(),
                ));
                Some(f)
            }
            Err(reason) => {
                errors.push(err(
                    model,
                    b.loc,
                    "controller.reference_filter.bandwidth",
                    reason,
                ));
                None
            }
        },
        None => None,
    }
}
