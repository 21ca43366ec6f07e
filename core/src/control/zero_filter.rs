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
//!
//! With an estimator the law's state is the reduced output's, (N(0) / N(s)) y = y / q(s), and
//! the sensor reads y: the estimator is fed the reading through the same nominal 1 / q(s), as a
//! running filter this time (a reading has no derivatives to take a series of). The zeros of
//! the damped couplings are real, so 1 / q(s) is a cascade of first-order lags
//! 1 / (1 + s tau_k), tau_k = -1 / z_k, each discretised exactly for a reading that moves
//! linearly over the sample (the first-order hold the K-filters assume) and run on its
//! deviation from its input: d = x - in,
//!
//! ```text
//! d_k+1 = d_k + (phi - 1) d_k - beta (in_k+1 - in_k),  phi = exp(-T_s / tau),
//! beta = tau (1 - phi) / T_s,  x = in + d
//! ```
//!
//! started at rest at the first reading (d = 0). The output is the reading plus the stages'
//! deviations, of the order of tau times the output's velocity: no cancellation.

use super::err;
use super::kfilter::chain_sum;
use crate::model::{ControllerSpec, Model, ModelError};
use crate::reduce::NormalForm;
use std::collections::BTreeMap;

/// A designed zero compensation.
#[derive(Clone, Debug, PartialEq)]
pub struct ZeroFilterDesign {
    /// q_0 = 1, q_1 .. q_m: the nominal N(s) / N(0), lowest degree first.
    pub q: Vec<f64>,
    /// a_0 = 1, a_1 .. a_n: the series of 1 / q(s).
    pub series: Vec<f64>,
    /// With an estimator: 1 / q(s) on the sensor's reading, one first-order stage per zero
    /// (empty when the law is given the state).
    pub reading: Vec<ReadingStage>,
}

/// One first-order lag 1 / (1 + s tau) of the reading's filter, sampled at T_s.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReadingStage {
    /// phi - 1 = exp(-T_s / tau) - 1 (computed without cancellation).
    pub phi_m1: f64,
    /// beta = tau (1 - phi) / T_s, the weight of the input's increment.
    pub beta: f64,
}

impl ReadingStage {
    /// The stage of the real zero `z` (< 0) at the sample time `ts`.
    pub fn new(z: f64, ts: f64) -> ReadingStage {
        let x = -z * ts;
        let phi_m1 = (-x).exp_m1();
        ReadingStage {
            phi_m1,
            beta: -phi_m1 / x,
        }
    }
}

/// The state of the reading's filter: each stage's deviation from its input, the last reading.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReadingState {
    /// d_k per stage.
    pub deviation: Vec<f64>,
    /// The last reading.
    pub last: f64,
    started: bool,
}

impl ReadingState {
    /// At rest, not started, for `stages` stages.
    pub fn new(stages: usize) -> ReadingState {
        ReadingState {
            deviation: vec![0.0; stages],
            last: 0.0,
            started: false,
        }
    }

    /// Started, with the stages' deviations and the last reading given (the loop checks form
    /// the filter's update column by column).
    pub fn started(deviation: Vec<f64>, last: f64) -> ReadingState {
        ReadingState {
            deviation,
            last,
            started: true,
        }
    }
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

    /// The reading y through 1 / q(s) ([`ZeroFilterDesign::reading`]): the reduced output the
    /// estimator is fed, in the generated code's order of evaluation. The first reading starts
    /// the stages at rest (the output is then y itself).
    pub fn read(&self, st: &mut ReadingState, y: f64) -> f64 {
        read(&self.reading, st, y)
    }
}

/// The reading `y` through the `stages` ([`ZeroFilterDesign::read`]).
pub fn read(stages: &[ReadingStage], st: &mut ReadingState, y: f64) -> f64 {
    if !st.started {
        st.deviation.fill(0.0);
        st.last = y;
        st.started = true;
    }
    // The increment of each stage's input: the reading's, then the previous stage's output.
    let mut din = y - st.last;
    let mut out = y;
    for (stage, d) in stages.iter().zip(st.deviation.iter_mut()) {
        let next = *d + chain_sum([(stage.phi_m1, *d), (-stage.beta, din)]);
        din += next - *d;
        *d = next;
        out += next;
    }
    st.last = y;
    out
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
            reading: Vec::new(),
        })
    } else {
        Err("the series of 1 / q(s) overflows f64".to_owned())
    }
}

/// The compensation of `controller.zeros: compensate` (`None` otherwise, or for a train
/// without zeros), the error at the key when it cannot be designed. With an estimator
/// (`estimated`) it also filters the reading, at the sample time `ts`.
pub(super) fn from_spec(
    model: &Model,
    nf: &NormalForm,
    spec: &ControllerSpec,
    (estimated, ts): (bool, f64),
    errors: &mut Vec<ModelError>,
) -> Option<ZeroFilterDesign> {
    let n = nf.order;
    match &spec.zeros {
        Some(z) if z.value == crate::model::ZeroHandling::Compensate && nf.zero_count() > 0 => {
            match design(n, &zero_polynomial(nf)) {
                Ok(mut f) => {
                    if estimated {
                        f.reading = reading_stages(nf, spec, ts);
                    }
                    Some(f)
                }
                Err(reason) => {
                    errors.push(err(model, z.loc, "controller.zeros", reason));
                    None
                }
            }
        }
        _ => None,
    }
}

/// The nominal zeros whose 1 / q(s) filters the reading with `controller.zeros: compensate`
/// (none otherwise): the dampers' zeros. The estimator is refused for a train with internal
/// zeros (an output inside the chain), whose polynomial is not a product of real lags: none are
/// given for it either.
pub(super) fn compensated_zeros(nf: &NormalForm, spec: &ControllerSpec) -> Vec<f64> {
    let compensate = spec
        .zeros
        .as_ref()
        .is_some_and(|z| z.value == crate::model::ZeroHandling::Compensate);
    if !compensate || nf.internal.is_some() {
        return Vec::new();
    }
    nf.zeros.iter().map(|z| z.nominal).collect()
}

/// The stages of 1 / q(s) on the reading at the sample time `ts`, one per
/// [`compensated_zeros`].
fn reading_stages(nf: &NormalForm, spec: &ControllerSpec, ts: f64) -> Vec<ReadingStage> {
    compensated_zeros(nf, spec)
        .into_iter()
        .map(|z| ReadingStage::new(z, ts))
        .collect()
}

/// The product of the factors 1 - s / z, lowest degree first.
fn factors(zeros: impl IntoIterator<Item = f64>) -> Vec<f64> {
    let mut q = vec![1.0];
    for z in zeros {
        q = mul(&q, &[1.0, -1.0 / z]);
    }
    q
}

fn mul(a: &[f64], b: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; a.len() + b.len() - 1];
    for (i, x) in a.iter().enumerate() {
        for (j, y) in b.iter().enumerate() {
            out[i + j] += x * y;
        }
    }
    out
}

/// y in the reduced form's state at a parameter point: y = sum_i q_i y~^(i) with q(s) the
/// dampers' factors 1 - s / z_k there (`[1]` without zeros; `None` if a zero does not
/// evaluate). The part beyond an inner output is left out: the estimator refuses it.
pub fn reading_map_at(nf: &NormalForm, point: &BTreeMap<String, f64>) -> Option<Vec<f64>> {
    let point = super::physical::point_symbols(point);
    let zeros: Option<Vec<f64>> = nf
        .zeros
        .iter()
        .map(|z| z.expr.eval_at(&point).ok())
        .collect();
    Some(factors(zeros?))
}

/// q(s) = N(s) / N(0) at the nominal parameters, lowest degree first (q_0 = 1): the factors
/// 1 - s / z of the damped couplings' zeros times the polynomial of the part beyond an inner
/// output, divided by its value at 0.
fn zero_polynomial(nf: &NormalForm) -> Vec<f64> {
    let mut q = factors(nf.zeros.iter().map(|z| z.nominal));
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
    fn the_reading_filter_is_the_exact_lag_of_a_sampled_ramp_and_a_sine() {
        // 1 / (1 + s tau), tau = 1 / 2000 s, at T_s = 2.5e-4 (T_s / tau = 0.5). On a ramp from
        // rest, x(t) = t - tau (1 - exp(-t / tau)), exactly at every sample (the first-order
        // hold is exact for a ramp).
        let (z, ts) = (-2000.0f64, 2.5e-4);
        let tau = -1.0 / z;
        let stages = [ReadingStage::new(z, ts)];
        let mut st = ReadingState::new(1);
        for k in 0..40 {
            let t = f64::from(k) * ts;
            let x = read(&stages, &mut st, t);
            let want = t - tau * (1.0 - (-t / tau).exp());
            assert!((x - want).abs() <= 1e-15, "{k}: {x} vs {want}");
        }
        // Two stages on sin(200 t): the steady state is the closed-form gain and lag of
        // 1 / ((1 + s tau1)(1 + s tau2)), to the first-order hold's error: the filters see the
        // samples joined by straight lines, which fall short of the sine by (w T_s)^2 / 12 on
        // average over a sample (2.1e-4 here) and by (w T_s)^2 / 8 at most; the bound is twice
        // the larger. A wrong weight or pole is off by about w tau (0.1).
        let (z2, w) = (-3000.0f64, 200.0f64);
        let stages = [ReadingStage::new(z, ts), ReadingStage::new(z2, ts)];
        let mut st = ReadingState::new(2);
        let h = |tau: f64| (1.0f64 + (w * tau).powi(2)).sqrt();
        let gain = 1.0 / (h(tau) * h(-1.0 / z2));
        let lag = (w * tau).atan() + (-w / z2).atan();
        let mut worst = 0.0f64;
        for k in 0..4000 {
            let t = f64::from(k) * ts;
            let x = read(&stages, &mut st, (w * t).sin());
            if t > 0.05 {
                worst = worst.max((x - gain * (w * t - lag).sin()).abs());
            }
        }
        assert!(worst < (w * ts).powi(2) / 4.0, "{worst}");
    }

    #[test]
    fn bad_polynomials_are_refused() {
        assert!(design(3, &[1.0]).is_err());
        assert!(design(3, &[1.0, 0.1, 0.1, 0.1]).is_err());
        assert!(design(3, &[2.0, 0.1]).is_err());
        assert!(design(3, &[1.0, 0.0]).is_err());
    }
}
