//! Kreisselmeier filters (K-filters) on the disturbance-absorbing model: the state the law
//! needs, from y and the applied u only (docs/method.md, section 3.6).
//!
//! The normal form y^(n) = theta_f.(y .. y^(n-1)) + theta_g u + d is the transfer function
//! theta_g / a(s), a(s) = s^n - theta_f[n-1] s^(n-1) - .. - theta_f[0]. A constant d is absorbed
//! by writing it as s a(s) y = s b(s) u: order n_a = n + 1, in observer form
//!
//! ```text
//! z' = A z - abar y + bbar u,  y = z_1,  (A z)_i = z_(i+1),
//! abar = coefficients of s a(s) (abar_0 = 0),  bbar = theta_g e_n
//! ```
//!
//! With a fixed Hurwitz A0 = A - k e_1^T (characteristic polynomial s^n_a + k_1 s^(n_a-1) + ..),
//! the filters `eta' = A0 eta + e_(n_a) y` and `lambda' = A0 lambda + e_(n_a) u` give
//!
//! ```text
//! zhat = theta_g A0 lambda - abar(A0) eta = theta_g A0 lambda - A0^(n_a) eta + sum_i theta_f[i-1] A0^i eta
//! ```
//!
//! whose error obeys eps' = A0 eps for every theta: the filters do not depend on the unknown
//! coefficients, and the estimate is affine in them, so the adapted estimates enter it exactly.
//! From zhat: y^(0) = zhat_1, y^(i) = zhat_(i+1) + sum_(j=1..i) theta_f[n-j] y^(i-j), and the
//! disturbance estimate (normal-form units) is zhat_(n+1).
//!
//! A0's poles are those of the steady-state Kalman filter of the nominal n-th order model
//! (white torque at the input, of intensity the disturbance bound, against the sensor's
//! quantisation noise q^2 / 12), plus one real pole for the absorbed disturbance.

use super::second_reading::{HeldSecond, SecondReading};
use nalgebra::DMatrix;

/// The least number of f32 steps at one revolution (ulp(2 pi) = 2^-21 = 4.8e-7 rad) in the sensor's
/// step for the filters to be generated in f32: a finer sensor's reading is not resolved.
pub const MIN_F32_STEPS_PER_COUNT: f64 = 8.0;

/// Why the K-filter `kf` is not generated in f32, or `None` when it is: the reading must be
/// resolved by f32 within one revolution, or within the sensor's `travel` where it gives one
/// ([`MIN_F32_STEPS_PER_COUNT`]). Beyond that, the f32 code is judged by `verify` against the
/// sensor's own noise and the scenarios' acceptance.
pub fn f32_limit(kf: &KFilter) -> Option<String> {
    let ulp = f32_step(kf.travel);
    if !f32_resolves(kf.resolution, ulp) {
        let within = if kf.travel == std::f64::consts::TAU {
            "a reading within the default travel, 2 pi (one revolution; a linear scale gives \
             its `travel`)"
                .to_owned()
        } else {
            format!("a reading at the sensor's travel, {}", kf.travel)
        };
        let sensor = if kf.resolution > 0.0 {
            format!(
                "the sensor's step, {:.3e}, is {:.2} f32 steps of {within} ({ulp:.3e})",
                kf.resolution,
                kf.resolution / ulp
            )
        } else {
            "the sensor is ideal (no step)".to_owned()
        };
        return Some(format!(
            "the estimator needs f64: {sensor}, and an f32 reading needs at least \
             {MIN_F32_STEPS_PER_COUNT} to resolve it"
        ));
    }
    None
}

/// The step between an f32 angle of about `angle` rad (rounded to f32) and the next: ulp(2 pi)
/// = 2^-21 rad.
pub fn f32_step(angle: f64) -> f64 {
    let at = (angle.abs() as f32).min(f32::MAX);
    f64::from(f32::from_bits(at.to_bits() + 1) - at)
}

/// Whether a sensor of step `resolution` rad is resolved where f32 steps are `step` rad: at
/// least [`MIN_F32_STEPS_PER_COUNT`] of them in a count (the rule [`f32_limit`] applies within
/// one revolution, and `verify` at the angles a run reaches).
pub fn f32_resolves(resolution: f64, step: f64) -> bool {
    resolution >= MIN_F32_STEPS_PER_COUNT * step
}

/// The disturbance pole, as a multiple of the tracking bandwidth, when
/// `controller.estimator.disturbance_bandwidth` does not give it.
pub const DISTURBANCE_POLE_BANDWIDTHS: f64 = 5.0;

/// The disturbance poles the design tries, as multiples of the tracking bandwidth, when the
/// default leaves the sampled loop with the filters unstable somewhere in the box: the first
/// that keeps it stable at every point is taken (a faster pole follows a friction reversal
/// sooner, but passes more of the sensor's steps to the law: the default stays where it holds).
pub const DISTURBANCE_POLE_CANDIDATES: [f64; 6] = [5.0, 7.0, 10.0, 14.0, 20.0, 28.0];

/// The factors on the sensor's measurement noise q^2 / 12 that the design tries, in turn, when
/// at the sensor's own no disturbance pole keeps the sampled loop with the filters stable
/// everywhere in the box: trusting the reading less slows the Kalman poles, and the filters'
/// estimate then leans more on the model and less on the reading's steps (on a SCARA joint the
/// loop at 20 rad/s was unstable at a light, stiff corner with the sensor's own noise and
/// stable from 4 x on).
pub const NOISE_SCALES: [f64; 6] = [1.0, 4.0, 16.0, 64.0, 256.0, 1024.0];

/// The least relative distance between a given disturbance pole and a real Kalman pole: the
/// filter's modal realisation needs distinct modes.
pub const DISTINCT_POLE_MARGIN: f64 = 0.05;

/// The largest |p| T_s of a filter pole: faster poles make the first-order hold of y a poor
/// interpolation (the estimate then carries the hold error amplified by p^i).
pub const MAX_FILTER_POLE_SAMPLE_PRODUCT: f64 = 0.3;

/// The largest |p| T_s the Kalman part may have: the measurement noise is raised until it is
/// met (a sensor finer than the sample time can use is treated as coarser).
pub const KALMAN_POLE_SAMPLE_PRODUCT: f64 = 0.2;

/// The largest modulus of a list of poles.
fn fastest_of(poles: &[(f64, f64)]) -> f64 {
    poles.iter().fold(0.0f64, |m, p| m.max(p.0.hypot(p.1)))
}

/// A designed K-filter, realised in time-scaled, modal, deviation coordinates, in delta form.
///
/// - *Scaled.* With the scale omega (the fastest filter pole, or the bandwidth when faster) and
///   D = diag(1, omega, .., omega^(n_a-1)), A0 = omega D A0s D^-1 where A0s is the companion
///   matrix of the scaled coefficients ks_i = k_i / omega^i, every one of order 1, and
///   etas = omega^(n_a) D^-1 eta is of the order of y. The estimate is formed as
///   zs = D^-1 zhat from the scaled coefficients f[m] omega^(m-n) and g omega^-n; the law's
///   state is y^(i) = omega^i xs_i, the disturbance omega^n zs_n. Unscaled, the sums cancel
///   terms up to k_(n_a) ~ omega^(n_a) (3e12 for two_wheel).
/// - *Modal.* The filters run in the coordinates w of etas = V w where A0s = V M V^-1, M block
///   diagonal (`modes`, `basis`): each mode is updated alone, so rounding of a slow, large
///   mode does not feed a lightly damped one (three_body's filter has a pole pair at damping
///   5e-4, which integrates whatever enters it for 2.5 s). A0s^i etas is V M^i w; the estimate
///   is formed in modal coordinates and mapped back by V once per sample.
/// - *Deviation.* The filter of y runs on its deviation from rest at the last reading,
///   etad = etas - r y (r the rest state of a unit reading, A0s r = -e_(n_a)), driven by the
///   reading's increment; the filter of u on its deviation from rest at the last applied u,
///   shifted when u is applied. Both hold the motion's recent history, not the absolute
///   position and torque; their rest parts contribute exactly y to xs_0, and -fs[0] y and
///   -gs u_prev to zs_n, and nothing else, so they are added there.
/// - *Delta form.* The update is x + (Phi - I) x: the poles near z = 1 of a fast sample rate
///   are kept in the digits of 1 - z.
#[derive(Clone, Debug, PartialEq)]
pub struct KFilter {
    /// The filter's poles (re, im), rad/s.
    pub poles: Vec<(f64, f64)>,
    /// The time scale omega (rad/s).
    pub scale: f64,
    /// exp(M omega T_s) - I, n_a x n_a, row-major, block diagonal: the modal filters'
    /// transition less the identity (computed per block without cancellation).
    pub phi: Vec<Vec<f64>>,
    /// The weight of the reading's increment y_k - y_(k-1) in the update of the modal deviation
    /// filter of y: V^-1 (the first-order hold's weight of y_k less the rest state r).
    pub g_dy: Vec<f64>,
    /// The scaled filter of u's rest state for a unit u, in modal coordinates: the filter of u
    /// runs on its deviation from rest at the last applied u, which the update leaves to decay
    /// (`lambdad += phi lambdad`) and the applied u shifts (`lambdad += u_rest (u_prev - u)`).
    pub u_rest: Vec<f64>,
    /// omega^(m-n) for m = 0 .. n-1: theta_f[m] in scaled coordinates is theta_f[m] times it.
    pub f_scale: Vec<f64>,
    /// omega^-n: theta_g in scaled coordinates is theta_g times it.
    pub g_scale: f64,
    /// omega^i for i = 0 .. n: y^(i) = xs_i times it, the disturbance zs_n times the last.
    pub x_scale: Vec<f64>,
    /// The sensor's quantisation step (rad), 0 for an ideal angle sensor.
    pub resolution: f64,
    /// The largest |reading| (the sensor's `travel`; one revolution, 2 pi, by default): the
    /// f32 rule ([`f32_limit`]) resolves the step there.
    pub travel: f64,
    /// The factor on the measurement noise q^2 / 12 the Kalman poles were designed with (1:
    /// the sensor's own; one of [`NOISE_SCALES`]).
    pub noise_scale: f64,
    /// The tracking bandwidth the filter was designed for (rad/s).
    pub bandwidth: f64,
    /// The magnitude of the absorbed disturbance's pole (rad/s), one of `poles`.
    pub disturbance_pole: f64,
    /// A0s in modal coordinates, n_a x n_a, row-major: block diagonal, a real pole mu on the
    /// diagonal, a pair a +- ib as [[a, b], [-b, a]] (exact zeros elsewhere).
    pub modes: Vec<Vec<f64>>,
    /// The modal basis: the filter states are the coordinates w of etas = V w; the estimate is
    /// formed in them and mapped back by V once per sample.
    pub basis: Vec<Vec<f64>>,
    /// The realisation at held estimates ([`KFilter::hold`]), when the design holds them.
    pub held: Option<Box<Held>>,
    /// A second sensor on another body: the held filter is then the Kalman filter of both
    /// readings ([`super::second_reading`]); the modal realisation does not use it.
    pub second: Option<Box<SecondReading>>,
    /// u's jitter from the sensors' counts over the box with these filters, where the design
    /// forecast it ([`super::jitter`]).
    pub jitter: Option<Box<super::jitter::Forecast>>,
}

/// The filters at held estimates: one filter whose state is the estimate itself.
///
/// With theta fixed, zs = V (gs M lambdad + sum fs[i-1] M^i etad - M^n_a etad) is a linear
/// filter of the readings' increments and of u, and so is r = (xs_0 .. xs_(n-1), zs_n), the
/// law's scaled state and the disturbance part (`xs = R zs`, R the chain of
/// [`KFilter::chain`]). Its transition is P (I + phi) P^-1 with P = R V: the filters' own, in
/// the coordinates of the estimate. The two realisations are the same filter; they differ in
/// what rounding does. In the modal one the estimate is formed from the filter states by sums
/// that cancel: on a four-body conveyor (order 6) the modal estimate is 1e5 times smaller than
/// the states it is formed from, and f32's rounding of the modes and of V (a relative 6e-8)
/// moved the replayed u by 11 times max |u|. Here the state is the estimate, the sums do not
/// cancel, and the same replay moves by 5e-3 of max |u| (docs/method.md, section 3.6).
#[derive(Clone, Debug, PartialEq)]
pub struct Held {
    /// P phi P^-1, (n_a x n_a), row-major: the transition of r less the identity.
    pub phi: Vec<Vec<f64>>,
    /// The weight of the reading's increment in the update of r: P L_eta g_dy.
    pub g_dy: Vec<f64>,
    /// The weight of u_prev - u when u is applied: P gs M u_rest.
    pub g_du: Vec<f64>,
    /// The coefficients (theta_f, theta_g, unscaled) it holds the estimate at.
    pub at: (Vec<f64>, f64),
    /// With [`KFilter::second`]: the second reading's update. The fields above are then the
    /// Kalman filter's of both readings, not the K-filters' (`SecondReading::joint`).
    pub second: Option<HeldSecond>,
}

impl KFilter {
    /// The filter order n_a = n + 1.
    pub fn order(&self) -> usize {
        self.modes.len()
    }
}

/// The scaled filter's state at rest for a unit reading (etas' = 0): A0s r = -e_(n_a), so
/// r_0 = 1 / ks_(n_a) and r_(i+1) = ks_i r_0.
fn rest_state(ks: &[f64]) -> Vec<f64> {
    let na = ks.len();
    let r0 = 1.0 / ks[na - 1];
    std::iter::once(r0)
        .chain(ks[..na - 1].iter().map(|k| k * r0))
        .collect()
}

/// A dense row-major matrix.
type Matrix = Vec<Vec<f64>>;

/// The real modal form of A0s (the companion matrix of `ks`) from its roots, the filter poles
/// over `omega`: (the block-diagonal modes, the basis V with A0s V = V modes). A real root mu
/// has the eigenvector v_0 = 1, v_(i+1) = mu v_i + ks_i (A0s v = mu v row by row); a pair
/// a + ib contributes the real and imaginary parts of its eigenvector.
fn modal_basis(poles: &[(f64, f64)], ks: &[f64], omega: f64) -> Result<(Matrix, Matrix), String> {
    let na = ks.len();
    let mut modes = vec![vec![0.0; na]; na];
    let mut cols: Vec<Vec<f64>> = Vec::new();
    for &(re, im) in poles {
        if im < 0.0 {
            continue;
        }
        let (a, b) = (re / omega, im / omega);
        let (mut vr, mut vi) = (vec![1.0; na], vec![0.0; na]);
        for i in 0..na - 1 {
            vr[i + 1] = a * vr[i] - b * vi[i] + ks[i];
            vi[i + 1] = a * vi[i] + b * vr[i];
        }
        let c = cols.len();
        if im > 0.0 {
            if c + 2 > na {
                return Err("the estimator's poles do not match its order".to_owned());
            }
            modes[c][c] = a;
            modes[c][c + 1] = b;
            modes[c + 1][c] = -b;
            modes[c + 1][c + 1] = a;
            cols.push(vr);
            cols.push(vi);
        } else {
            if c + 1 > na {
                return Err("the estimator's poles do not match its order".to_owned());
            }
            modes[c][c] = a;
            cols.push(vr);
        }
    }
    if cols.len() != na {
        return Err("the estimator's poles do not match its order".to_owned());
    }
    let basis = (0..na)
        .map(|i| (0..na).map(|j| cols[j][i]).collect())
        .collect();
    Ok((modes, basis))
}

/// Designs the K-filter of an n-th order normal form: `f`, `g` the nominal theta_f, theta_g,
/// `disturbance` the disturbance bound (normal-form units), `resolution` the sensor's step (rad,
/// 0 for an ideal sensor) and `noise_scale` a factor on its noise q^2 / 12 (1: as it is; see
/// [`NOISE_SCALES`]), `bandwidth` the tracking bandwidth (rad/s), `disturbance_pole` the
/// disturbance pole's magnitude (rad/s; `None`: [`DISTURBANCE_POLE_BANDWIDTHS`] x bandwidth).
/// `Err` with the reason.
pub fn design(
    f: &[f64],
    g: f64,
    disturbance: f64,
    (resolution, noise_scale): (f64, f64),
    bandwidth: f64,
    disturbance_pole: Option<f64>,
    ts: f64,
) -> Result<KFilter, String> {
    let n = f.len();
    // The measurement noise: the quantisation's q^2 / 12 (times the scale), raised (by factors
    // of 4) until the Kalman poles are slow enough for the sample time; an ideal sensor starts
    // from 1e-24 rad^2.
    let mut r = (resolution * resolution / 12.0).max(1e-24) * noise_scale;
    let mut slowest_seen = f64::INFINITY;
    let mut poles = loop {
        // A Riccati solution that is inaccurate (an unstable filter) or poles too fast for the
        // sample time both mean: less trust in the sensor.
        match kalman_poles(f, g, disturbance, r, bandwidth, ts) {
            Ok(p) if fastest_of(&p) * ts <= KALMAN_POLE_SAMPLE_PRODUCT => break p,
            Ok(p) if r < 1.0 => {
                slowest_seen = slowest_seen.min(fastest_of(&p));
                r *= 4.0;
            }
            Err(_) if r < 1.0 => r *= 4.0,
            Ok(p) => {
                let fastest = slowest_seen.min(fastest_of(&p));
                return Err(format!(
                    "the estimator's poles cannot be slower than the train's own mode, about \
                     {fastest:.4e} rad/s, and a pole times the sample time must stay below \
                     {KALMAN_POLE_SAMPLE_PRODUCT}: sample at {:.2e} s or faster",
                    KALMAN_POLE_SAMPLE_PRODUCT / fastest
                ));
            }
            Err(e) => return Err(e),
        }
    };
    let d = disturbance_pole.unwrap_or(DISTURBANCE_POLE_BANDWIDTHS * bandwidth);
    // A given pole on a real Kalman pole is refused (the default keeps its old behaviour: the
    // modal basis itself refuses a repeated mode).
    if let Some(&(re, _)) = poles.iter().find(|(re, im)| {
        disturbance_pole.is_some() && *im == 0.0 && (re.abs() - d).abs() < DISTINCT_POLE_MARGIN * d
    }) {
        return Err(format!(
            "the disturbance pole, {d:.4e} rad/s, is within {} % of the Kalman pole at \
             {:.4e} rad/s: the filter's modes must be distinct; move \
             `controller.estimator.disturbance_bandwidth` away from it",
            DISTINCT_POLE_MARGIN * 100.0,
            re.abs()
        ));
    }
    poles.push((-d, 0.0));
    poles.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.total_cmp(&y.1)));
    let fastest = fastest_of(&poles);
    if fastest * ts > MAX_FILTER_POLE_SAMPLE_PRODUCT {
        return Err(format!(
            "the estimator's fastest pole, {fastest:.4e} rad/s, times the sample time is {:.3}, \
             above {MAX_FILTER_POLE_SAMPLE_PRODUCT}: sample faster{}",
            fastest * ts,
            if disturbance_pole.is_some() && d >= fastest {
                format!(
                    ", or give `controller.estimator.disturbance_bandwidth` below {:.4e} rad/s",
                    MAX_FILTER_POLE_SAMPLE_PRODUCT / ts
                )
            } else {
                String::new()
            }
        ));
    }
    let na = n + 1;
    let k = real_polynomial(&poles);
    // Scaled coordinates: zs_i = z_i / omega^(i-1), so that every entry of A0 is of the order
    // of omega (the exponential is then accurate).
    let omega = fastest.max(bandwidth);
    let sc = |i: usize| omega.powi(i as i32);
    let mut m = DMatrix::<f64>::zeros(na + 2, na + 2);
    for i in 0..na {
        if i + 1 < na {
            m[(i, i + 1)] = omega * ts;
        }
        m[(i, 0)] = -k[i] / sc(i) * ts;
    }
    // Input at e_na, scaled: 1 / omega^(na-1).
    m[(na - 1, na)] = ts / sc(na - 1);
    m[(na, na + 1)] = 1.0;
    let e = m.exp();
    // The hold's weights in these coordinates, normalised by omega^(n_a) (entries of the order
    // of their input): etas = omega^(n_a) D^-1 eta.
    let top = sc(na);
    let gamma2: Vec<f64> = (0..na).map(|i| e[(i, na + 1)] * top).collect();
    let ks: Vec<f64> = (0..na).map(|i| k[i] / sc(i + 1)).collect();
    let rest = rest_state(&ks);
    let g_dy: Vec<f64> = gamma2.iter().zip(&rest).map(|(g, r)| g - r).collect();
    let (modes, basis) = modal_basis(&poles, &ks, omega)?;
    let vm = DMatrix::from_fn(na, na, |i, j| basis[i][j]);
    let inv = vm
        .clone()
        .try_inverse()
        .ok_or_else(|| "the estimator's modal basis is singular".to_owned())?;
    // In modal coordinates the transition is block diagonal: exactly, per block.
    let tau = omega * ts;
    let mut phi_m = vec![vec![0.0; na]; na];
    let mut i = 0;
    while i < na {
        let a = modes[i][i];
        if i + 1 < na && modes[i][i + 1] != 0.0 {
            let b = modes[i][i + 1];
            let (sn, cs) = (b * tau).sin_cos();
            let ex = (a * tau).exp();
            let em1 = (a * tau).exp_m1();
            let half = (b * tau / 2.0).sin();
            // e^(a tau) cos(b tau) - 1 without cancellation.
            let d = em1 * cs - 2.0 * half * half;
            phi_m[i][i] = d;
            phi_m[i + 1][i + 1] = d;
            phi_m[i][i + 1] = ex * sn;
            phi_m[i + 1][i] = -ex * sn;
            i += 2;
        } else {
            phi_m[i][i] = (a * tau).exp_m1();
            i += 1;
        }
    }
    let to_modal = |g: &[f64]| -> Vec<f64> {
        (0..na)
            .map(|r| (0..na).map(|c| inv[(r, c)] * g[c]).sum())
            .collect()
    };
    let kf = KFilter {
        poles,
        scale: omega,
        phi: phi_m,
        g_dy: to_modal(&g_dy),
        u_rest: to_modal(&rest),
        f_scale: (0..n).map(|m| omega.powi(m as i32 - n as i32)).collect(),
        g_scale: omega.powi(-(n as i32)),
        x_scale: (0..=n).map(sc).collect(),
        resolution,
        travel: std::f64::consts::TAU,
        noise_scale,
        bandwidth,
        disturbance_pole: d,
        modes,
        basis,
        held: None,
        second: None,
        jitter: None,
    };
    let finite = kf
        .phi
        .iter()
        .flatten()
        .chain(&kf.g_dy)
        .chain(&kf.u_rest)
        .chain(&kf.f_scale)
        .chain(&kf.x_scale)
        .chain([&kf.g_scale])
        .chain(kf.basis.iter().flatten())
        .all(|v| v.is_finite())
        && kf
            .f_scale
            .iter()
            .chain(&kf.x_scale)
            .chain([&kf.g_scale])
            .all(|v| *v > 0.0);
    if finite {
        Ok(kf)
    } else {
        Err("the estimator's numbers overflow f64".to_owned())
    }
}

/// The monic real polynomial with the given roots (conjugate pairs listed once, with im > 0,
/// or both: entries with im < 0 are skipped): k_1 .. k_m of s^m + k_1 s^(m-1) + .. + k_m.
fn real_polynomial(poles: &[(f64, f64)]) -> Vec<f64> {
    // c: lowest degree first.
    let mut c = vec![1.0];
    let mul = |c: &Vec<f64>, q: &[f64]| {
        let mut out = vec![0.0; c.len() + q.len() - 1];
        for (i, a) in c.iter().enumerate() {
            for (j, b) in q.iter().enumerate() {
                out[i + j] += a * b;
            }
        }
        out
    };
    for &(re, im) in poles {
        if im < 0.0 {
            continue;
        }
        c = if im > 0.0 {
            mul(&c, &[re * re + im * im, -2.0 * re, 1.0])
        } else {
            mul(&c, &[-re, 1.0])
        };
    }
    c.pop();
    c.reverse();
    c
}

/// The poles of the steady-state Kalman filter of the nominal n-th order model in observer form
/// with y measured every T_s: process noise a white input of standard deviation
/// `disturbance / g` per sample (`disturbance` in normal-form units), measurement noise
/// variance `r` (rad^2). The discrete Riccati
/// equation is solved by doubling in time-scaled coordinates; the continuous poles are
/// ln(z) / T_s of the discrete filter's eigenvalues z. Conjugate pairs are both listed.
fn kalman_poles(
    f: &[f64],
    g: f64,
    disturbance: f64,
    r: f64,
    bandwidth: f64,
    ts: f64,
) -> Result<Vec<(f64, f64)>, String> {
    let n = f.len();
    // The state scaled by powers of omega (y itself unscaled).
    let omega = mode_scale(f).max(bandwidth);
    let e = (super::physical::scaled_companion(f, g, omega) * ts).exp();
    let phi = e.view((0, 0), (n, n)).into_owned();
    let b = e.view((0, n), (n, 1)).into_owned();
    // The process noise: a white input of standard deviation delta_d / theta_g per sample
    // (intensity (delta_d / theta_g)^2 T_s), entering as u does: Q = b b^T (delta_d / theta_g)^2
    // with b the input's discretised column (a similarity of the unscaled one: y is unscaled).
    let sigma2 = (disturbance / g).powi(2).max(f64::MIN_POSITIVE);
    let q = &b * b.transpose() * sigma2;
    let mut c = DMatrix::<f64>::zeros(1, n);
    c[(0, 0)] = 1.0;
    let p = dare(&phi, &c, &q, &[r]).ok_or_else(|| {
        "the estimator's Riccati equation did not converge (is the train observable from \
         its output?)"
            .to_owned()
    })?;
    // Predictor gain and the filter's eigenvalues.
    let s = (&c * &p * c.transpose())[(0, 0)] + r;
    let l = &phi * &p * c.transpose() / s;
    let closed = &phi - &l * &c;
    let z = super::eigenvalues(closed).ok_or("the estimator's poles could not be computed")?;
    let mut poles = Vec::with_capacity(n);
    for (re, im) in z {
        let modulus = re.hypot(im);
        if !(modulus > 0.0 && modulus < 1.0) {
            return Err(format!(
                "the estimator is not stable (an eigenvalue of modulus {modulus:.6})"
            ));
        }
        poles.push((modulus.ln() / ts, im.atan2(re) / ts));
    }
    Ok(poles)
}

/// The time scale of a companion polynomial: max over k of |f_k|^(1 / (n - k)), the size of its
/// roots to within a factor of n.
pub(super) fn mode_scale(f: &[f64]) -> f64 {
    let n = f.len();
    f.iter()
        .enumerate()
        .map(|(k, c)| c.abs().powf(1.0 / (n - k) as f64))
        .fold(0.0, f64::max)
}

/// The stabilising solution P of the filter Riccati equation
/// P = Phi P Phi^T + Q - Phi P C^T (C P C^T + R)^-1 C P Phi^T for a measurement noise
/// covariance R (p x p, positive definite: `r` its diagonal), by the structured doubling
/// algorithm (quadratic convergence); `None` if it does not converge in 100 doublings.
pub(super) fn dare(
    phi: &DMatrix<f64>,
    c: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &[f64],
) -> Option<DMatrix<f64>> {
    let n = phi.nrows();
    let eye = DMatrix::<f64>::identity(n, n);
    let mut ak = phi.transpose();
    // (one measurement: C^T C / r, as the K-filters' design has always computed it)
    let mut gk = match r {
        [r] => c.transpose() * c / *r,
        _ => {
            let r_inv = DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
                r.len(),
                r.iter().map(|v| 1.0 / v),
            ));
            c.transpose() * r_inv * c
        }
    };
    let mut hk = q.clone();
    for _ in 0..100 {
        let w = (&eye + &gk * &hk).try_inverse()?;
        let a_next = &ak * &w * &ak;
        let g_next = &gk + &ak * &w * &gk * ak.transpose();
        let h_next = &hk + ak.transpose() * &hk * &w * &ak;
        let change = (&h_next - &hk).norm() / h_next.norm().max(f64::MIN_POSITIVE);
        ak = a_next;
        gk = g_next;
        hk = h_next;
        if !hk.iter().all(|v| v.is_finite()) {
            return None;
        }
        if change < 1e-13 {
            return Some((&hk + hk.transpose()) / 2.0);
        }
    }
    None
}

/// The filters' state and scratch: what a controller keeps between samples.
#[derive(Clone, Debug, Default)]
pub struct FilterState {
    /// The filter of y (n_a), modal, as its deviation from rest at the last reading.
    pub eta: Vec<f64>,
    /// The filter of u (n_a), modal, as its deviation from rest at the last applied u.
    pub lambda: Vec<f64>,
    /// The estimate zhat (n_a) of the last [`KFilter::estimate`].
    pub zhat: Vec<f64>,
    /// The last reading.
    pub y_prev: f64,
    /// The last applied u.
    pub u_prev: f64,
    /// Whether the filters have seen a reading (the first one starts them at rest).
    pub started: bool,
    pow: Vec<f64>,
    next: Vec<f64>,
    /// theta_f in scaled coordinates, from the last [`KFilter::estimate`].
    f: Vec<f64>,
    /// The scaled state xs of the last [`KFilter::chain`].
    xs: Vec<f64>,
    /// The estimate in modal coordinates, zs = V w.
    w: Vec<f64>,
    /// theta_g in scaled coordinates, from the last [`KFilter::estimate`].
    g: f64,
    /// Held ([`Held`]): the estimate r = (xs_0 .. xs_(n-1), zs_n), the filter's state.
    pub r: Vec<f64>,
    /// With a second sensor: its reading less the first's image at the first sample (the two
    /// encoders' zeros need not agree; the filter starts at rest there).
    pub y2_offset: f64,
    /// Whether the second sensor has been read.
    pub second_started: bool,
}

impl FilterState {
    /// At rest, for a filter of order `na`.
    pub fn new(na: usize) -> Self {
        FilterState {
            eta: vec![0.0; na],
            lambda: vec![0.0; na],
            zhat: vec![0.0; na],
            pow: vec![0.0; na],
            next: vec![0.0; na],
            f: vec![0.0; na.saturating_sub(1)],
            xs: vec![0.0; na.saturating_sub(1)],
            w: vec![0.0; na],
            r: vec![0.0; na],
            ..Default::default()
        }
    }
}

impl KFilter {
    /// The filters' update over one sample with this sample's reading `y` and its increment
    /// `dy` since the last (`None`: y - y_prev): `etad += phi etad + g_dy dy`,
    /// `lambdad += phi lambdad`; held, `r += phi r + g_dy dy`. The first reading starts the
    /// filter of y at rest there (etad = 0, r = 0, dy = 0).
    pub fn advance(&self, st: &mut FilterState, y: f64, dy: Option<f64>) {
        let dy = if st.started {
            dy.unwrap_or(y - st.y_prev)
        } else {
            st.eta.fill(0.0);
            st.r.fill(0.0);
            st.started = true;
            0.0
        };
        if let Some(h) = &self.held {
            for (i, row) in h.phi.iter().enumerate() {
                let r = row.iter().zip(&st.r).map(|(p, x)| (*p, *x));
                st.next[i] = st.r[i] + chain_sum(r.chain([(h.g_dy[i], dy)]));
            }
            std::mem::swap(&mut st.r, &mut st.next);
            st.y_prev = y;
            return;
        }
        for (i, row) in self.phi.iter().enumerate() {
            let eta = row.iter().zip(&st.eta).map(|(p, x)| (*p, *x));
            st.pow[i] = st.eta[i] + chain_sum(eta.chain([(self.g_dy[i], dy)]));
            let lambda = row.iter().zip(&st.lambda).map(|(p, x)| (*p, *x));
            st.next[i] = st.lambda[i] + chain_sum(lambda);
        }
        std::mem::swap(&mut st.eta, &mut st.pow);
        std::mem::swap(&mut st.lambda, &mut st.next);
        st.y_prev = y;
    }

    /// Corrects the held filter by the second sensor's reading `y2`, after [`KFilter::advance`]
    /// with this sample's first reading (nothing without a second sensor or held estimates).
    /// The first call takes the two readings' offset, where the filter starts at rest.
    pub fn second_reading(&self, st: &mut FilterState, y2: f64) {
        if let Some(s) = self.held.as_ref().and_then(|h| h.second.as_ref()) {
            if !st.second_started {
                st.y2_offset = y2 - s.read[0] * st.y_prev;
                st.second_started = true;
            }
            s.correct(st, y2);
        }
    }

    /// Records the u applied after this sample (the filter of u takes the applied u, clamped
    /// or faulted as it was).
    pub fn applied(&self, st: &mut FilterState, u: f64) {
        // The filter of u at rest at u instead of u_prev.
        let du = st.u_prev - u;
        let (state, weight) = match &self.held {
            Some(h) => (&mut st.r, &h.g_du),
            None => (&mut st.lambda, &self.u_rest),
        };
        for (l, r) in state.iter_mut().zip(weight) {
            if *r != 0.0 {
                *l += r * du;
            }
        }
        st.u_prev = u;
    }

    /// The scaled estimate of the deviation, zs = V w with w = gs M lambdad - M^n_a etad +
    /// sum_(i=1..n) fs[i-1] M^i etad (into `st.zhat`), from the coefficient estimates `f`, `g`
    /// scaled (fs[m] = f[m] omega^(m-n), gs = g omega^-n) as the generated code scales them;
    /// the rest parts are added by [`KFilter::chain`]. Held, the estimate is the filter's
    /// state, and only the coefficients are scaled.
    pub fn estimate(&self, st: &mut FilterState, f: &[f64], g: f64) {
        let na = self.order();
        for ((s, v), c) in st.f.iter_mut().zip(f).zip(&self.f_scale) {
            *s = v * c;
        }
        let g = g * self.g_scale;
        st.g = g;
        if self.held.is_some() {
            return;
        }
        // In modal coordinates: w = gs modes lambda + sum fs[i-1] modes^i eta - modes^n_a eta.
        self.apply_modes(&st.lambda, &mut st.next);
        for (z, v) in st.w.iter_mut().zip(&st.next) {
            *z = g * v;
        }
        st.pow.copy_from_slice(&st.eta);
        for i in 1..=na {
            self.apply_modes(&st.pow, &mut st.next);
            std::mem::swap(&mut st.pow, &mut st.next);
            let c = if i == na { -1.0 } else { st.f[i - 1] };
            for (z, p) in st.w.iter_mut().zip(&st.pow) {
                *z += c * p;
            }
        }
        // zs = V w.
        for (z, row) in st.zhat.iter_mut().zip(&self.basis) {
            *z = chain_sum(row.iter().zip(&st.w).map(|(b, w)| (*b, *w)));
        }
    }

    /// `out = modes v`, each row's sum left to right, a zero entry skipped (the generated
    /// code's order of evaluation).
    pub fn apply_modes(&self, v: &[f64], out: &mut [f64]) {
        for (o, row) in out.iter_mut().zip(&self.modes) {
            *o = chain_sum(row.iter().zip(v).map(|(m, x)| (*m, *x)));
        }
    }

    /// The law's state y .. y^(n-1) (into `x`) from the last [`KFilter::estimate`] and the
    /// last reading y: in scaled coordinates xs_i = zs_i + sum_(j=1..i) fs[n-j] xs_(i-j) of the
    /// deviation's estimate (held: xs_i = r_i), then y^(0) = y + xs_0 and y^(i) = omega^i xs_i.
    /// Returns the disturbance estimate omega^n (zs_n - fs[0] y - gs u_prev) (normal-form
    /// units; held, r_n for zs_n): the filters' rest parts, y's and u's, enter zs_n alone and
    /// are added there exactly.
    pub fn chain(&self, st: &mut FilterState, x: &mut [f64]) -> f64 {
        let n = st.f.len();
        let y = st.y_prev;
        let held = self.held.is_some();
        for (i, xi) in x.iter_mut().enumerate().take(n) {
            let v = if held {
                st.r[i]
            } else {
                let mut v = st.zhat[i];
                for j in 1..=i {
                    v += st.f[n - j] * st.xs[i - j];
                }
                v
            };
            st.xs[i] = v;
            *xi = if i == 0 { y + v } else { v * self.x_scale[i] };
        }
        let zn = if held { st.r[n] } else { st.zhat[n] };
        (zn - st.f[0] * y - st.g * st.u_prev) * self.x_scale[n]
    }

    /// Holds the estimates at the coefficients `f`, `g` (unscaled): the filters are then
    /// realised as one filter whose state is the estimate ([`Held`]); with a second sensor that
    /// filter is the Kalman filter of both readings. `Err` when that realisation is singular (it
    /// is not for distinct filter poles) or its Riccati equation does not converge.
    pub fn hold(&mut self, f: &[f64], g: f64) -> Result<(), String> {
        // With a second sensor the held filter is the Kalman filter of both readings.
        if let Some(s) = &self.second {
            self.held = Some(Box::new(s.joint(self, (f, g))?));
            return Ok(());
        }
        let na = self.order();
        let n = na - 1;
        let fs: Vec<f64> = f.iter().zip(&self.f_scale).map(|(v, c)| v * c).collect();
        let gs = g * self.g_scale;
        let modes = DMatrix::from_fn(na, na, |i, j| self.modes[i][j]);
        let basis = DMatrix::from_fn(na, na, |i, j| self.basis[i][j]);
        let phi = DMatrix::from_fn(na, na, |i, j| self.phi[i][j]);
        // L_eta = sum_(i=1..n) fs[i-1] M^i - M^n_a (Horner), L_lambda = gs M.
        let mut l_eta = -DMatrix::<f64>::identity(na, na);
        for c in fs.iter().rev() {
            l_eta = &l_eta * &modes + DMatrix::identity(na, na) * *c;
        }
        let l_eta = l_eta * &modes;
        let l_lambda = &modes * gs;
        // R: xs_i = zs_i + sum_(j=1..i) fs[n-j] xs_(i-j) for i < n, r_n = zs_n.
        let mut chain = DMatrix::<f64>::identity(na, na);
        for i in 1..n {
            for j in 1..=i {
                let row = chain.row(i - j) * fs[n - j];
                let mut target = chain.row_mut(i);
                target += row;
            }
        }
        let p = chain * basis;
        let inv = p
            .clone()
            .try_inverse()
            .ok_or_else(|| "the estimator's held realisation is singular".to_owned())?;
        let f_m1 = &p * phi * inv;
        let g_dy = &p * (l_eta * DMatrix::from_column_slice(na, 1, &self.g_dy));
        let g_du = &p * (l_lambda * DMatrix::from_column_slice(na, 1, &self.u_rest));
        let phi: Matrix = (0..na)
            .map(|i| (0..na).map(|j| f_m1[(i, j)]).collect())
            .collect();
        let held = Held {
            phi,
            g_dy: g_dy.iter().copied().collect(),
            g_du: g_du.iter().copied().collect(),
            at: (f.to_vec(), g),
            second: None,
        };
        if held
            .phi
            .iter()
            .flatten()
            .chain(&held.g_dy)
            .chain(&held.g_du)
            .all(|v| v.is_finite())
        {
            self.held = Some(Box::new(held));
            Ok(())
        } else {
            Err("the estimator's held realisation overflows f64".to_owned())
        }
    }
}

/// The sum of `c x` over the terms, left to right, a zero `c` skipped, 0 for none: the order
/// of evaluation of the generated code, so that both agree bit for bit.
pub fn chain_sum(terms: impl IntoIterator<Item = (f64, f64)>) -> f64 {
    let mut acc: Option<f64> = None;
    for (c, x) in terms {
        if c != 0.0 {
            let t = c * x;
            acc = Some(acc.map_or(t, |a| a + t));
        }
    }
    acc.unwrap_or(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polynomial_from_conjugate_pairs() {
        // (s + 1)(s^2 + 2 s + 5) = s^3 + 3 s^2 + 7 s + 5.
        let k = real_polynomial(&[(-1.0, 0.0), (-1.0, 2.0), (-1.0, -2.0)]);
        assert_eq!(k, vec![3.0, 7.0, 5.0]);
    }

    #[test]
    fn the_estimate_is_exact_for_the_true_coefficients_after_the_transient() {
        // y'' = -4 y - 0.4 y' + 2 u + d with d = 0.3, u = sin t: the filters' estimate of
        // (y, y') and of d converges to the truth (error decaying with A0's poles).
        let f = [-4.0, -0.4];
        let g = 2.0;
        let ts = 1e-4;
        let kf = design(&f, g, 0.3, (0.0, 1.0), 10.0, None, ts).unwrap();
        let mut st = FilterState::new(kf.order());
        let mut x = [0.1, 0.0];
        let d = 0.3;
        let mut err = (0.0f64, 0.0f64, 0.0f64);
        let steps = 200_000;
        for k in 0..steps {
            let t = k as f64 * ts;
            kf.advance(&mut st, x[0], None);
            kf.estimate(&mut st, &f, g);
            let mut xh = [0.0; 2];
            let dh = kf.chain(&mut st, &mut xh);
            if k > steps / 2 {
                err.0 = err.0.max((xh[0] - x[0]).abs());
                err.1 = err.1.max((xh[1] - x[1]).abs());
                err.2 = err.2.max((dh - d).abs());
            }
            let u = t.sin();
            kf.applied(&mut st, u);
            // The plant over the sample, u held (RK4 with 10 substeps).
            let rhs = |x: [f64; 2]| [x[1], f[0] * x[0] + f[1] * x[1] + g * u + d];
            let h = ts / 10.0;
            for _ in 0..10 {
                let k1 = rhs(x);
                let k2 = rhs([x[0] + h / 2.0 * k1[0], x[1] + h / 2.0 * k1[1]]);
                let k3 = rhs([x[0] + h / 2.0 * k2[0], x[1] + h / 2.0 * k2[1]]);
                let k4 = rhs([x[0] + h * k3[0], x[1] + h * k3[1]]);
                for i in 0..2 {
                    x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
                }
            }
        }
        assert!(err.0 < 1e-8 && err.1 < 1e-6 && err.2 < 1e-5, "{err:?}");
    }

    #[test]
    fn the_held_realisation_is_the_same_filter_as_the_modal_one() {
        // A third-order train, a 2^17-count encoder: both realisations fed the same readings
        // and inputs give the same state and disturbance estimates, to rounding.
        let (f, g, ts) = ([-3.0e3, -8.0e2, -4.0], 5.0e2, 1e-4);
        let modal = design(
            &f,
            g,
            1e2,
            (std::f64::consts::TAU / 131_072.0, 1.0),
            40.0,
            None,
            ts,
        )
        .unwrap();
        let mut held = modal.clone();
        held.hold(&f, g).unwrap();
        let (mut a, mut b) = (FilterState::new(4), FilterState::new(4));
        let (mut xa, mut xb) = ([0.0; 3], [0.0; 3]);
        let mut worst = [0.0f64; 4];
        let mut scale = [0.0f64; 4];
        for k in 0..20_000 {
            let t = k as f64 * ts;
            let y = 0.3 * (7.0 * t).sin() + 0.05 * (61.0 * t).cos() + 0.1;
            let u = 0.2 * (13.0 * t).sin() + 0.05 * (-(t * 3.0)).exp();
            modal.advance(&mut a, y, None);
            held.advance(&mut b, y, None);
            modal.estimate(&mut a, &f, g);
            held.estimate(&mut b, &f, g);
            let (da, db) = (modal.chain(&mut a, &mut xa), held.chain(&mut b, &mut xb));
            for i in 0..3 {
                worst[i] = worst[i].max((xa[i] - xb[i]).abs());
                scale[i] = scale[i].max(xa[i].abs());
            }
            worst[3] = worst[3].max((da - db).abs());
            scale[3] = scale[3].max(da.abs());
            modal.applied(&mut a, u);
            held.applied(&mut b, u);
        }
        for i in 0..4 {
            assert!(
                scale[i] > 0.0 && worst[i] <= 1e-9 * scale[i],
                "entry {i}: {:e} of {:e}",
                worst[i],
                scale[i]
            );
        }
    }

    #[test]
    fn a_given_disturbance_pole_on_a_real_kalman_pole_is_refused() {
        // First order: the Kalman pole is real. Away from it the pole given is used as it is.
        let (f, g, ts) = ([-2.0], 1.0, 1e-4);
        let kf = design(&f, g, 0.3, (1e-4, 1.0), 10.0, None, ts).unwrap();
        let kalman = kf
            .poles
            .iter()
            .map(|p| -p.0)
            .find(|p| (*p - 50.0).abs() > 1e-9)
            .expect("the Kalman pole");
        let e = design(&f, g, 0.3, (1e-4, 1.0), 10.0, Some(kalman * 1.01), ts).unwrap_err();
        assert!(e.contains("within 5 % of the Kalman pole"), "{e}");
        let away = design(&f, g, 0.3, (1e-4, 1.0), 10.0, Some(kalman * 1.2), ts).unwrap();
        assert!(
            away.poles.contains(&(-kalman * 1.2, 0.0)),
            "{:?}",
            away.poles
        );
    }
}
