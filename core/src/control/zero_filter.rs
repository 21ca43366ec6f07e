//! The zero compensation of `controller.zeros: compensate` (docs/method.md, 2.4): w = (w, w',
//! .., w^(n)) in, wz = (wz, wz', .., wz^(n)) out, with wz = w / q(s) and q(s) = N(s) / N(0) the
//! nominal zero polynomial of y / u (q(0) = 1, degree m < n).
//!
//! The law then makes the reduced output (N(0) / N(s)) y track wz, so that y tracks
//! q(s) wz = w itself, exactly at the nominal zeros (the neglecting design tracks w with the
//! reduced output, leaving y off by (q(s) - 1) w).
//!
//! The law is given w as its first n + 1 derivatives, that is as the Taylor polynomial of
//! degree n at the sample. For such a reference the stable filter 1 / q(s) is, in steady
//! state, the series 1 / q(s) = sum_j a_j s^j (a_0 = 1, a_j = -sum_(i=1..min(j,m)) q_i
//! a_(j-i)) applied to it, which ends at w^(n):
//!
//! ```text
//! wz^(k) = sum_(j=0..n-k) a_j w^(k+j)
//! ```
//!
//! exact for a polynomial reference of degree n, otherwise off by the series' next term,
//! a_(n-k+1) w^(n+1) (the a_j fall as the zeros' time constant to the power j). There is no
//! state: the filter's own transient, which a running filter would carry, is the one the
//! series leaves out, and evaluating it as a recursion wz^(m+j) = (w^(j) - sum q_i wz^(i+j)) /
//! q_m cancels terms |z|^j larger than the result (in f32 the loop was lost that way). The
//! series has no such cancellation.

use super::err;
use super::kfilter::chain_sum;
use crate::model::{ControllerSpec, Model, ModelError};
use crate::reduce::NormalForm;

/// A designed zero compensation.
#[derive(Clone, Debug, PartialEq)]
pub struct ZeroFilterDesign {
    /// q_0 = 1, q_1 .. q_m: the nominal N(s) / N(0), lowest degree first.
    pub q: Vec<f64>,
    /// a_0 = 1, a_1 .. a_n: the series of 1 / q(s).
    pub series: Vec<f64>,
}

impl ZeroFilterDesign {
    /// The number of zeros m.
    pub fn zeros(&self) -> usize {
        self.q.len() - 1
    }

    /// wz .. wz^(n) into `out` (n + 1) from w .. w^(n) (n + 1), in the generated code's order
    /// of evaluation: each a chain over j = 0 .. n - k of a_j w^(k+j), a zero a_j skipped.
    pub fn apply(&self, w: &[f64], out: &mut [f64]) {
        let n1 = out.len().min(w.len());
        for k in 0..n1 {
            out[k] = chain_sum((0..n1 - k).map(|j| (self.series[j], w[k + j])));
        }
    }
}

/// The compensation for a normal form of order `n` from the nominal zero polynomial `q` (q_0 =
/// 1, its degree m in 1 .. n-1, the leading coefficient non-zero); `Err` with the reason.
pub fn design(n: usize, q: &[f64]) -> Result<ZeroFilterDesign, String> {
    let m = q.len().saturating_sub(1);
    if m == 0 || m >= n || q[0] != 1.0 || q[m] == 0.0 || !q.iter().all(|v| v.is_finite()) {
        return Err(format!(
            "the zero polynomial must have degree 1 .. {} with q(0) = 1 and a non-zero leading coefficient, not {q:?}",
            n.saturating_sub(1)
        ));
    }
    let mut series = vec![1.0];
    for j in 1..=n {
        let a: f64 = (1..=j.min(m)).map(|i| -q[i] * series[j - i]).sum();
        series.push(a);
    }
    if series.iter().all(|v| v.is_finite()) {
        Ok(ZeroFilterDesign {
            q: q.to_vec(),
            series,
        })
    } else {
        Err("the series of 1 / q(s) overflows f64".to_owned())
    }
}

/// The compensation of `controller.zeros: compensate` (`None` otherwise, or for a train
/// without zeros), the error at the key when it cannot be designed.
pub(super) fn from_spec(
    model: &Model,
    nf: &NormalForm,
    spec: &ControllerSpec,
    errors: &mut Vec<ModelError>,
) -> Option<ZeroFilterDesign> {
    let n = nf.order;
    match &spec.zeros {
        Some(z) if z.value == crate::model::ZeroHandling::Compensate && nf.zero_count() > 0 => {
            match design(n, &zero_polynomial(nf)) {
                Ok(f) => Some(f),
                Err(reason) => {
                    errors.push(err(model, z.loc, "controller.zeros", reason));
                    None
                }
            }
        }
        _ => None,
    }
}

/// q(s) = N(s) / N(0) at the nominal parameters, lowest degree first (q_0 = 1): the factors
/// 1 - s / z of the damped couplings' zeros times the polynomial of the part beyond an inner
/// output, divided by its value at 0.
fn zero_polynomial(nf: &NormalForm) -> Vec<f64> {
    let mul = |a: &[f64], b: &[f64]| {
        let mut out = vec![0.0; a.len() + b.len() - 1];
        for (i, x) in a.iter().enumerate() {
            for (j, y) in b.iter().enumerate() {
                out[i + j] += x * y;
            }
        }
        out
    };
    let mut q = vec![1.0];
    for z in &nf.zeros {
        q = mul(&q, &[1.0, -1.0 / z.nominal]);
    }
    if let Some(internal) = &nf.internal {
        let c: Vec<f64> = internal.coefficients.iter().map(|c| c.1).collect();
        if let Some(c0) = c.first().copied().filter(|c0| *c0 != 0.0) {
            let normalised: Vec<f64> = c.iter().map(|v| v / c0).collect();
            q = mul(&q, &normalised);
        }
    }
    q[0] = 1.0;
    q
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_zero_gives_the_geometric_series() {
        // q(s) = 1 + s / 100: 1 / q = 1 - s / 100 + s^2 / 1e4 - ...
        let d = design(3, &[1.0, 0.01]).unwrap();
        for (a, b) in d.series.iter().zip([1.0, -0.01, 1e-4, -1e-6]) {
            assert!((a - b).abs() <= 1e-15 * b.abs(), "{:?}", d.series);
        }
    }

    #[test]
    fn a_sine_is_the_closed_form_steady_state_within_the_series_next_term() {
        // q(s) = 1 + s / 100, w = sin(2t): the steady state of 1 / q is |1 / q(2j)| sin(2t -
        // atan(0.02)), and the series ending at w^(3) leaves out a_(4-k) w^(4), at most
        // 1e-2^(4-k) 2^4 for wz^(k).
        let n = 3;
        let d = design(n, &[1.0, 0.01]).unwrap();
        let gain = 1.0 / (1.0f64 + 0.0004).sqrt();
        let lag = 0.02f64.atan();
        let mut out = vec![0.0; n + 1];
        for k in 0..200 {
            let t = k as f64 * 0.013;
            let w: Vec<f64> = (0..=n)
                .map(|i| {
                    2f64.powi(i as i32) * (2.0 * t + i as f64 * std::f64::consts::FRAC_PI_2).sin()
                })
                .collect();
            d.apply(&w, &mut out);
            for (i, o) in out.iter().enumerate() {
                let want = gain
                    * 2f64.powi(i as i32)
                    * (2.0 * t - lag + i as f64 * std::f64::consts::FRAC_PI_2).sin();
                // The omitted tail a_(4-i) w^(4) + a_(5-i) w^(5) + ..., a geometric series.
                let tail = 0.01f64.powi(4 - i as i32) * 16.0 / (1.0 - 0.02);
                assert!(
                    (o - want).abs() <= tail * (1.0 + 1e-9) + 1e-15,
                    "wz^({i}) at {t}"
                );
            }
        }
    }

    #[test]
    fn a_complex_pair_of_zeros_is_inverted_exactly_on_a_polynomial_reference() {
        // q(s) = 1 + 2 zeta s / wn + s^2 / wn^2 (wn = 400, zeta = 0.05), w = t^3 (degree 3 <=
        // n): q(s) wz = w for wz = t^3 - 3 c1 t^2 + 6 (c1^2 - c2) t - 6 (c1^3 - 2 c1 c2).
        let n = 4;
        let (wn, zeta) = (400.0f64, 0.05);
        let (c1, c2) = (2.0 * zeta / wn, 1.0 / (wn * wn));
        let d = design(n, &[1.0, c1, c2]).unwrap();
        let mut out = vec![0.0; n + 1];
        for k in 0..50 {
            let t = k as f64 * 0.1;
            d.apply(&[t.powi(3), 3.0 * t * t, 6.0 * t, 6.0, 0.0], &mut out);
            let want = [
                t.powi(3) - 3.0 * c1 * t * t + 6.0 * (c1 * c1 - c2) * t
                    - 6.0 * (c1.powi(3) - 2.0 * c1 * c2),
                3.0 * t * t - 6.0 * c1 * t + 6.0 * (c1 * c1 - c2),
                6.0 * t - 6.0 * c1,
                6.0,
                0.0,
            ];
            for i in 0..=n {
                assert!(
                    (out[i] - want[i]).abs() <= 1e-12 * (1.0 + want[i].abs()),
                    "{i}: {} vs {}",
                    out[i],
                    want[i]
                );
            }
            // And q(s) wz = w: wz + c1 wz' + c2 wz'' is t^3.
            let back = out[0] + c1 * out[1] + c2 * out[2];
            assert!((back - t.powi(3)).abs() <= 1e-12 * (1.0 + t.powi(3)));
        }
    }

    #[test]
    fn bad_polynomials_are_refused() {
        assert!(design(3, &[1.0]).is_err());
        assert!(design(3, &[1.0, 0.1, 0.1, 0.1]).is_err());
        assert!(design(3, &[2.0, 0.1]).is_err());
        assert!(design(3, &[1.0, 0.0]).is_err());
    }
}
