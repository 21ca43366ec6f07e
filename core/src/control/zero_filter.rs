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

/// One stage of the reading's filter 1 / q(s), sampled at T_s, run on its deviation from its
/// input (see the module's text).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ReadingStage {
    /// A real zero's first-order lag 1 / (1 + s tau): d += phi_m1 d - beta din.
    Lag {
        /// phi - 1 = exp(-T_s / tau) - 1 (computed without cancellation).
        phi_m1: f64,
        /// beta = tau (1 - phi) / T_s, the weight of the input's increment.
        beta: f64,
    },
    /// A complex pair's (1 + c1 s / wn) / (1 + 2 zeta_f s / wn + s^2 / wn^2), on the state
    /// d = (v - in, v' / wn) of the lag v: d += phi_m1 d + g din, x = in + d_0 + c1 d_1.
    Pair {
        /// Phi - I, Phi = exp(A T_s) (computed as A times the integral of exp(A t)).
        phi_m1: [[f64; 2]; 2],
        /// The weights of the input's increment, -W (1, 0) / T_s.
        g: [f64; 2],
        /// The weight of the lag's rate in the output, 2 (zeta_f - zeta).
        c1: f64,
    },
}

/// The least damping of a complex pair's stage of the reading's filter
/// ([`ReadingStage::pair`]). Measured on the paper's train read at its motor (docs/method.md,
/// 3.6): of 0.01, 0.03, 0.05, 0.1, 0.2 and 0.3, 0.1 keeps the loop with the filters stable over
/// the widest stiffness range with the least raised sensor noise; less leaves the resonance
/// that off-nominal zeros do not cancel, more the derivative the inverse's numerator adds.
pub const PAIR_DAMPING: f64 = 0.1;

impl ReadingStage {
    /// The lag of the real zero `z` (< 0) at the sample time `ts`.
    pub fn new(z: f64, ts: f64) -> ReadingStage {
        let x = -z * ts;
        let phi_m1 = (-x).exp_m1();
        ReadingStage::Lag {
            phi_m1,
            beta: -phi_m1 / x,
        }
    }

    /// The stage of the complex pair of zeros with natural frequency `wn` (> 0) and damping
    /// `zeta` (> 0, the zeros in the left half-plane), at the sample time `ts`.
    ///
    /// Its exact inverse 1 / (1 + 2 zeta s / wn + s^2 / wn^2) would resonate where the train
    /// has an anti-resonance (zeta is the damping of the part beyond the output, often below
    /// 1e-3): off nominal, where the train's zeros are not the filter's poles, the reading's
    /// content near wn would be amplified by about 1 / (2 zeta), and the loop with the filters
    /// is lost a few per cent off the nominal stiffness. The stage instead is
    /// (1 + c1 s / wn) / (1 + 2 zeta_f s / wn + s^2 / wn^2) with zeta_f = max(zeta,
    /// [`PAIR_DAMPING`]) and c1 = 2 (zeta_f - zeta): the inverse's series to first order, and to
    /// second order but for 4 zeta (zeta_f - zeta) s^2 / wn^2 (below 3e-3 s^2 / wn^2 for zeta
    /// below 1e-3), with poles damped by zeta_f.
    ///
    /// Discretised exactly for an input that moves linearly over the sample: in d = (v - in,
    /// v' / wn) the lag v is d' = A d - (in', 0) with A = wn [[0, 1], [-1, -2 zeta_f]]; over a
    /// sample with in' = din / T_s constant, d_k+1 = Phi d_k - W (1, 0) din / T_s, with Phi =
    /// exp(A T_s) and W = int_0^T_s exp(A t) dt (so Phi - I = A W, without cancellation).
    pub fn pair(wn: f64, zeta: f64, ts: f64) -> ReadingStage {
        ReadingStage::pair_damped(wn, zeta, zeta.max(PAIR_DAMPING), ts)
    }

    /// The stage of [`ReadingStage::pair`] with its poles damped to `zeta_f` (>= `zeta`;
    /// `zeta` itself: the exact inverse).
    pub fn pair_damped(wn: f64, zeta: f64, zeta_f: f64, ts: f64) -> ReadingStage {
        use nalgebra::{Matrix2, Matrix4};
        let a = Matrix2::new(0.0, wn, -wn, -2.0 * zeta_f * wn);
        // exp([[A, I], [0, 0]] T_s) holds W top right.
        let mut m = Matrix4::zeros();
        m.fixed_view_mut::<2, 2>(0, 0).copy_from(&(a * ts));
        m.fixed_view_mut::<2, 2>(0, 2)
            .copy_from(&(Matrix2::identity() * ts));
        let w = m.exp().fixed_view::<2, 2>(0, 2).into_owned();
        let phi_m1 = a * w;
        ReadingStage::Pair {
            phi_m1: [
                [phi_m1[(0, 0)], phi_m1[(0, 1)]],
                [phi_m1[(1, 0)], phi_m1[(1, 1)]],
            ],
            g: [-w[(0, 0)] / ts, -w[(1, 0)] / ts],
            c1: 2.0 * (zeta_f - zeta),
        }
    }

    /// The number of its states (the zeros it divides out): 1 or 2.
    pub fn states(&self) -> usize {
        match self {
            ReadingStage::Lag { .. } => 1,
            ReadingStage::Pair { .. } => 2,
        }
    }
}

/// The state of the reading's filter: each stage's deviation from its input, the last reading.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReadingState {
    /// d_k, one per state of each stage in turn (one per zero).
    pub deviation: Vec<f64>,
    /// The last reading.
    pub last: f64,
    started: bool,
}

impl ReadingState {
    /// At rest, not started, for `states` states of the stages (one per zero).
    pub fn new(states: usize) -> ReadingState {
        ReadingState {
            deviation: vec![0.0; states],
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
    pub fn read(&self, st: &mut ReadingState, y: f64) -> (f64, f64) {
        read(&self.reading, st, y)
    }
}

/// The reading `y` through the `stages` ([`ZeroFilterDesign::read`]): the filtered reading and
/// its increment since the last sample, summed from the stages' increments. The estimator is
/// driven by that increment rather than by the difference of two filtered readings: in f32 a
/// filtered position of 10 rad has steps of 1e-6 rad, and its rounding would enter the filters
/// as noise; the increments carry no such rounding.
pub fn read(stages: &[ReadingStage], st: &mut ReadingState, y: f64) -> (f64, f64) {
    if !st.started {
        st.deviation.fill(0.0);
        st.last = y;
        st.started = true;
    }
    // The increment of each stage's input: the reading's, then the previous stage's output.
    let mut din = y - st.last;
    let mut out = y;
    let mut at = 0;
    for stage in stages {
        match *stage {
            ReadingStage::Lag { phi_m1, beta } => {
                let d = st.deviation[at];
                let next = d + chain_sum([(phi_m1, d), (-beta, din)]);
                din += next - d;
                st.deviation[at] = next;
                out += next;
            }
            ReadingStage::Pair { phi_m1, g, c1 } => {
                let (d0, d1) = (st.deviation[at], st.deviation[at + 1]);
                let next0 = d0 + chain_sum([(phi_m1[0][0], d0), (phi_m1[0][1], d1), (g[0], din)]);
                let next1 = d1 + chain_sum([(phi_m1[1][0], d0), (phi_m1[1][1], d1), (g[1], din)]);
                // The output x = in + d0 + c1 d1 moves by din and by the deviation's change
                // (summed left to right, as the generated code does).
                din += next0 - d0;
                if c1 != 0.0 {
                    din += c1 * (next1 - d1);
                }
                st.deviation[at] = next0;
                st.deviation[at + 1] = next1;
                out += next0;
                if c1 != 0.0 {
                    out += c1 * next1;
                }
            }
        }
        at += stage.states();
    }
    st.last = y;
    (out, din)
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
                        match compensated_zeros(nf, spec) {
                            Ok(factors) => f.reading = reading_stages(&factors, ts),
                            Err(reason) => {
                                errors.push(err(model, z.loc, "controller.zeros", reason));
                                return None;
                            }
                        }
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

/// A factor of the nominal q(s) that the reading's filter divides out.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ZeroFactor {
    /// 1 - s / z, a real zero z < 0 (a damper's).
    Real(f64),
    /// 1 + 2 zeta s / wn + s^2 / wn^2, a complex pair in the left half-plane (an
    /// anti-resonance of the part beyond an inner output).
    Pair {
        /// Natural frequency, rad/s.
        wn: f64,
        /// Damping ratio, in (0, 1).
        zeta: f64,
    },
}

impl ZeroFactor {
    /// Its stage of the reading's filter at the sample time `ts`.
    pub fn stage(&self, ts: f64) -> ReadingStage {
        match *self {
            ZeroFactor::Real(z) => ReadingStage::new(z, ts),
            ZeroFactor::Pair { wn, zeta } => ReadingStage::pair(wn, zeta, ts),
        }
    }
}

/// The factors of the nominal q(s) whose 1 / q(s) filters the reading with
/// `controller.zeros: compensate` (none otherwise): the dampers' real zeros, then the roots of
/// the part beyond an inner output, real or in complex pairs. `Err` with the reason where a
/// root is not in the open left half-plane: 1 / q(s) would then grow or ring without end (an
/// undamped part beyond the output has its anti-resonances on the imaginary axis).
pub(super) fn compensated_zeros(
    nf: &NormalForm,
    spec: &ControllerSpec,
) -> Result<Vec<ZeroFactor>, String> {
    let compensate = spec
        .zeros
        .as_ref()
        .is_some_and(|z| z.value == crate::model::ZeroHandling::Compensate);
    if !compensate {
        return Ok(Vec::new());
    }
    let mut out: Vec<ZeroFactor> = nf
        .zeros
        .iter()
        .map(|z| ZeroFactor::Real(z.nominal))
        .collect();
    let Some(internal) = &nf.internal else {
        return Ok(out);
    };
    let c: Vec<f64> = internal.coefficients.iter().map(|c| c.1).collect();
    let m = c.len().saturating_sub(1);
    if m == 0 {
        return Ok(out);
    }
    // The monic polynomial's lower coefficients: c_i / c_m.
    let monic: Vec<f64> = c[..m].iter().map(|v| v / c[m]).collect();
    let mut roots = super::roots(&monic);
    roots.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.total_cmp(&b.0)));
    // Conjugates pair up: the roots with im > 0 stand for their pair.
    let scale = roots
        .iter()
        .map(|(re, im)| re.hypot(*im))
        .fold(0.0, f64::max);
    for (re, im) in roots {
        if re >= 0.0 || re.is_nan() {
            return Err(format!(
                "the part beyond the output ({}) has a zero at {re:.6e}{:+.6e}i, not in the left \
                 half-plane: its 1 / q(s) on the reading would {} (give the bodies beyond some \
                 damping)",
                internal.bodies.join(", "),
                im,
                if re == 0.0 {
                    "ring without decay"
                } else {
                    "grow"
                }
            ));
        }
        if im.abs() <= 1e-9 * scale {
            out.push(ZeroFactor::Real(re));
        } else if im > 0.0 {
            let wn = re.hypot(im);
            out.push(ZeroFactor::Pair { wn, zeta: -re / wn });
        }
    }
    Ok(out)
}

/// The stages of 1 / q(s) on the reading at the sample time `ts`, one per
/// [`compensated_zeros`] factor.
pub(super) fn reading_stages(factors: &[ZeroFactor], ts: f64) -> Vec<ReadingStage> {
    factors.iter().map(|f| f.stage(ts)).collect()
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

/// y in the reduced form's state at a parameter point: y = sum_i q_i y~^(i) with q(s) =
/// N(s) / N(0) there, the dampers' factors 1 - s / z_k times the polynomial of the part beyond
/// an inner output over its value at 0 (`[1]` without zeros; `None` if a zero or a
/// coefficient does not evaluate).
pub fn reading_map_at(nf: &NormalForm, point: &BTreeMap<String, f64>) -> Option<Vec<f64>> {
    let point = super::physical::point_symbols(point);
    let zeros: Option<Vec<f64>> = nf
        .zeros
        .iter()
        .map(|z| z.expr.eval_at(&point).ok())
        .collect();
    let mut q = factors(zeros?);
    if let Some(internal) = &nf.internal {
        let c: Option<Vec<f64>> = internal
            .coefficients
            .iter()
            .map(|c| c.0.eval_at(&point).ok())
            .collect();
        let c = c?;
        let c0 = c
            .first()
            .copied()
            .filter(|c0| *c0 != 0.0 && c0.is_finite())?;
        q = mul(&q, &c.iter().map(|v| v / c0).collect::<Vec<f64>>());
    }
    Some(q)
}

/// [`reading_map_at`] at each of `points`, in order (`[1]`, y = x1, where one does not
/// evaluate).
pub fn reading_maps(nf: &NormalForm, points: &[BTreeMap<String, f64>]) -> Vec<Vec<f64>> {
    points
        .iter()
        .map(|p| reading_map_at(nf, p).unwrap_or_else(|| vec![1.0]))
        .collect()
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
            let x = read(&stages, &mut st, t).0;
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
            let x = read(&stages, &mut st, (w * t).sin()).0;
            if t > 0.05 {
                worst = worst.max((x - gain * (w * t - lag).sin()).abs());
            }
        }
        assert!(worst < (w * ts).powi(2) / 4.0, "{worst}");
    }

    #[test]
    fn a_pair_stage_is_the_exact_response_to_a_sampled_ramp() {
        // 1 / (1 + 2 zeta s / wn + s^2 / wn^2), zeta above PAIR_DAMPING (the exact inverse,
        // c1 = 0), wn T_s = 0.4: on a ramp from rest, x(t) = t - 2 zeta / wn + exp(-zeta wn t)
        // (2 zeta / wn cos(wd t) + (2 zeta^2 - 1) / wd sin(wd t)), exactly at every sample.
        let (wn, zeta, ts) = (400.0f64, 0.5f64, 1.0e-3);
        let stage = ReadingStage::pair(wn, zeta, ts);
        assert!(matches!(stage, ReadingStage::Pair { c1, .. } if c1 == 0.0));
        let wd = wn * (1.0 - zeta * zeta).sqrt();
        let mut st = ReadingState::new(2);
        for k in 0..60 {
            let t = f64::from(k) * ts;
            let x = read(&[stage], &mut st, t).0;
            let want = t - 2.0 * zeta / wn
                + (-zeta * wn * t).exp()
                    * (2.0 * zeta / wn * (wd * t).cos()
                        + (2.0 * zeta * zeta - 1.0) / wd * (wd * t).sin());
            assert!((x - want).abs() <= 1e-15, "{k}: {x} vs {want}");
        }
    }

    #[test]
    fn a_lightly_damped_pair_is_inverted_with_damped_poles() {
        // zeta = 5e-4, below PAIR_DAMPING: the stage is (1 + c1 s / wn) / (1 + 2 zeta_f s / wn
        // + s^2 / wn^2). In steady state on a sine it has that gain and phase (to the
        // first-order hold's error, as in the lags' test, times the gain), and at wn it
        // amplifies about 1 / (2 zeta_f) = 5 times, where the exact inverse would amplify
        // 1 / (2 zeta) = 1000 times; behind a lag stage its input is the lag's output.
        let (wn, zeta, ts) = (430.0f64, 5.0e-4f64, 1.0e-4);
        let zf = PAIR_DAMPING;
        let stages = [
            ReadingStage::new(-3000.0, ts),
            ReadingStage::pair(wn, zeta, ts),
        ];
        for w in [40.0f64, 430.0] {
            let h = |s: nalgebra::Complex<f64>| {
                let one = nalgebra::Complex::new(1.0, 0.0);
                (one + s * (2.0 * (zf - zeta) / wn))
                    / (one + s * (2.0 * zf / wn) + s * s / (wn * wn))
                    / (one + s / 3000.0)
            };
            let r = h(nalgebra::Complex::new(0.0, w));
            let (gain, phase) = (r.norm(), r.arg());
            let mut st = ReadingState::new(3);
            let mut worst = 0.0f64;
            for k in 0..20000 {
                let t = f64::from(k) * ts;
                let x = read(&stages, &mut st, (w * t).sin()).0;
                if t > 1.0 {
                    worst = worst.max((x - gain * (w * t + phase).sin()).abs());
                }
            }
            assert!(worst < gain * (w * ts).powi(2) / 4.0, "{w} rad/s: {worst}");
            assert!(gain < 1.1 / (2.0 * zf), "{w} rad/s: gain {gain}");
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
