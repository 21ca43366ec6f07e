//! A second encoder on another body of the train (docs/method.md, section 3.6, "A second
//! encoder"): a motor encoder beside the load encoder the law tracks.
//!
//! The second body's angle is a linear map of the law's state, y_2 = m . (y, y', .., y^(n-1)),
//! through the train's linear part ([`map_at`]). With the estimates held the estimator is one
//! linear filter, and with both readings it is the steady-state Kalman filter of the nominal
//! train (`SecondReading::joint`), realised exactly in the held filter's form
//! ([`super::kfilter::Held`]): the update with y, then
//!
//! ```text
//! e_2 = (y_2 - offset) - (h_0 y + sum_i h_i r_i),  h_i = m_i omega^i;   r += K_b e_2
//! ```
//!
//! The second reading is trusted no closer than its map is known ([`mismatch`],
//! [`disturbance_twist`] and the sensor's declared `backlash`), and the loop check forms the
//! loop with its true map at every point of the box.

use super::kfilter::{self, FilterState, chain_sum};
use crate::model::Model;
use crate::reduce::NormalForm;
use nalgebra::DMatrix;
use std::collections::BTreeMap;

/// How far the disturbance the estimator with both readings models drifts: by this share of
/// its bound delta_d over the disturbance pole's time constant 1 / p_d (a random walk). With
/// the whole bound the filter's other poles speed up to follow it, and on three_body read at
/// load and motor (its shaft's stiffness unknown, so that the motor reading barely counts) the
/// sine tracked 28 x worse than from the load alone (8.1e-4 rad against 2.9e-5); at a tenth,
/// 3.4e-5.
pub const DRIFT_SHARE: f64 = 0.1;

/// A second sensor of a K-filter design: what the filter needs to correct its estimate by it.
#[derive(Clone, Debug, PartialEq)]
pub struct SecondReading {
    /// The body it reads.
    pub body: String,
    /// Its angle in the law's state at the nominal parameters: y_2 = sum_i `map[i]` y^(i).
    pub map: Vec<f64>,
    /// Its quantisation step (rad), 0 for an ideal angle sensor.
    pub resolution: f64,
    /// The first sensor's step (rad): its rounding enters the innovation through `map[0]` y.
    pub first_resolution: f64,
    /// The variance per sample of the input torque noise the filters are designed for,
    /// (delta_d / theta_g)^2.
    pub process: f64,
    /// How far the map is off over the box (rad): the largest amplitude of (m(p) - m) . x at
    /// the box's points p while the nominal train follows a sine at the bandwidth
    /// ([`mismatch`]). The innovation is weighed as noise of this size besides the steps.
    pub mismatch: f64,
    /// The sample time (s).
    pub sample_time: f64,
}

/// The second reading's correction of the held filter ([`super::kfilter::Held`]).
#[derive(Clone, Debug, PartialEq)]
pub struct HeldSecond {
    /// h_0 .. h_(n-1): the predicted reading is h_0 y + sum_i h_i r_i (r_n, the disturbance
    /// part, does not enter).
    pub read: Vec<f64>,
    /// L_2 (n + 1): the correction r += L_2 e_2.
    pub gain: Vec<f64>,
}

/// The angle of `body` as a map of the law's state at a parameter point: y_2 = sum_i m_i y^(i)
/// through the linear part of the train (no backlash or Coulomb friction). `Err` with the
/// reason where it does not exist: not a train, the body not in it, y / u with zeros (the
/// state then is not the train's), or the numbers singular.
pub fn map_at(
    model: &Model,
    nf: &NormalForm,
    body: &str,
    point: &BTreeMap<String, f64>,
) -> Result<Vec<f64>, String> {
    let train = nf
        .train
        .as_ref()
        .ok_or("a second sensor reads a body of a `train:`; this model gives its equations")?;
    let (coordinate, gain) = train
        .body(body)
        .ok_or_else(|| format!("`{body}` is not a body of the train"))?;
    let value = super::physical::value_at(model, point);
    let gain = gain
        .eval(&value)
        .map_err(|e| format!("cannot evaluate the gear ratio of `{body}`: {e}"))?;
    let params = crate::scenario::train_params(train, &value)?;
    map_of(nf, params, (coordinate, gain), point)
}

/// [`map_at`] of the coordinate `coordinate` times `gain` on the train `params` (the linear
/// part at `point`, or one of its couplings softened: [`super::backlash`]).
pub(super) fn map_of(
    nf: &NormalForm,
    params: crate::sim::TrainParams,
    (coordinate, gain): (usize, f64),
    point: &BTreeMap<String, f64>,
) -> Result<Vec<f64>, String> {
    let m = params.inertia.len();
    let plant = crate::sim::PhysicalTrain::new(params).map_err(|e| e.to_string())?;
    let n = nf.order;
    let dim = 2 * m;
    if dim != n || plant.relative_degree() != Some(n) {
        return Err(
            "y / u has zeros (or the train's order is not the normal form's): the law's state \
             is not the train's, and another body's angle is not a map of it"
                .to_owned(),
        );
    }
    // T x-rows C A^k (k < n) in the scaled state xs_k = y^(k) / omega^k and z = (q, q' / omega):
    // the angle is gain q[coordinate] = m . x with m = T^-T (gain e_coordinate), computed as
    // D_x^-1 Ts^-T c (the q part is unscaled).
    let (f, _) = super::physical::coefficients_at(nf, point)
        .ok_or("the normal form's coefficients do not evaluate there")?;
    let omega = kfilter::mode_scale(&f).max(f64::MIN_POSITIVE);
    let mut t = DMatrix::<f64>::zeros(n, n);
    for k in 0..n {
        let row = plant.normal_row(k).ok_or("the train's rows are missing")?;
        for j in 0..n {
            let col_scale = if j < m { 1.0 } else { omega };
            t[(k, j)] = row[j] * col_scale / omega.powi(k as i32);
        }
    }
    let mut c = nalgebra::DVector::<f64>::zeros(n);
    c[coordinate] = gain;
    let ms = t
        .transpose()
        .lu()
        .solve(&c)
        .ok_or("the train's state is not a map of y .. y^(n-1) (singular)")?;
    let map: Vec<f64> = (0..n).map(|i| ms[i] / omega.powi(i as i32)).collect();
    if map.iter().all(|v| v.is_finite()) {
        Ok(map)
    } else {
        Err("the map of the second body's angle overflows f64".to_owned())
    }
}

/// [`map_at`] at each of `points`, in order.
pub fn maps_over(
    model: &Model,
    nf: &NormalForm,
    body: &str,
    points: &[BTreeMap<String, f64>],
) -> Result<Vec<Vec<f64>>, String> {
    points.iter().map(|p| map_at(model, nf, body, p)).collect()
}

impl SecondReading {
    /// The held filter with both readings ([`super::kfilter::Held`]): the steady-state Kalman
    /// filter of the nominal train at the held coefficients `f`, `g` with both readings,
    /// realised in the held filter's coordinates (`kf` gives the time scale omega, the noise
    /// factor and the disturbance pole). `Err` when its Riccati equation does not converge.
    ///
    /// The model is the normal form in zeta = (xs_0 .. xs_(n-1), delta), xs_i = y^(i) / omega^i
    /// and d = omega^n delta an input disturbance, u held over the sample (exact
    /// discretisation Phi, Gamma); process noise a white input torque of variance
    /// (delta_d / theta_g)^2 per sample (as the K-filters') and a random walk of d that moves it
    /// by delta_d in 1 / p_d (p_d the disturbance pole); measurement noise each encoder's
    /// step^2 / 12 times the noise factor, and the second's map mismatch^2 besides. With the
    /// joint filter's gain applied as two sequential updates (K_a for y, then K_b for y_2), and
    /// r = zeta - a y - b u_prev (a = e_0 - fs_0 e_n and b = -gs e_n, the rest states of a unit
    /// reading and a unit u), the filter is exactly the held form: phi = (I - K_a e_0^T) Phi - I,
    /// g_dy = K_a - a, g_du = b, and the second update r += K_b (y_2 - h_0 y - h . r) with
    /// h = (m_i omega^i).
    pub(super) fn joint(
        &self,
        kf: &kfilter::KFilter,
        (f, g): (&[f64], f64),
    ) -> Result<kfilter::Held, String> {
        let n = f.len();
        let na = n + 1;
        let omega = kf.scale;
        let sc = |i: usize| omega.powi(i as i32);
        // The extended model, continuous, [A Gamma; 0 0] in (zeta, u).
        let mut m = DMatrix::<f64>::zeros(na + 1, na + 1);
        for i in 0..n - 1 {
            m[(i, i + 1)] = omega;
        }
        for (j, fj) in f.iter().enumerate() {
            m[(n - 1, j)] = fj * sc(j) / sc(n - 1);
        }
        m[(n - 1, n)] = omega;
        m[(n - 1, na)] = g / sc(n - 1);
        let e = (m * self.sample_time).exp();
        let phi = e.view((0, 0), (na, na)).into_owned();
        let gamma = e.view((0, na), (na, 1)).into_owned();
        let delta = g.abs() * self.process.sqrt();
        let drift =
            (DRIFT_SHARE * delta).powi(2) * kf.disturbance_pole * self.sample_time / sc(n).powi(2);
        let mut q = &gamma * gamma.transpose() * self.process.max(f64::MIN_POSITIVE);
        q[(n, n)] += drift.max(f64::MIN_POSITIVE);
        let read: Vec<f64> = (0..n).map(|i| self.map[i] * sc(i)).collect();
        let mut c = DMatrix::<f64>::zeros(2, na);
        c[(0, 0)] = 1.0;
        for (j, h) in read.iter().enumerate() {
            c[(1, j)] = *h;
        }
        let floor = 1e-24;
        let r1 = (self.first_resolution.powi(2) / 12.0).max(floor) * kf.noise_scale;
        let r2 =
            (self.resolution.powi(2) / 12.0).max(floor) * kf.noise_scale + self.mismatch.powi(2);
        let p = kfilter::dare(&phi, &c, &q, &[r1, r2]).ok_or_else(|| {
            format!(
                "the Riccati equation of the estimator with both readings did not converge (is \
                 the train observable from `{}` and the output?)",
                self.body
            )
        })?;
        // Sequential updates: y first (K_a), then y_2 (K_b) with the covariance after the first.
        let c1 = c.row(0).into_owned();
        let c2 = c.row(1).into_owned();
        let k_a = &p * c1.transpose() / ((&c1 * &p * c1.transpose())[(0, 0)] + r1);
        let eye = DMatrix::<f64>::identity(na, na);
        let p1 = (&eye - &k_a * &c1) * &p;
        let k_b = &p1 * c2.transpose() / ((&c2 * &p1 * c2.transpose())[(0, 0)] + r2);
        let fs0 = f[0] * kf.f_scale[0];
        let gs = g * kf.g_scale;
        let mut a = DMatrix::<f64>::zeros(na, 1);
        a[(0, 0)] = 1.0;
        a[(n, 0)] = -fs0;
        let phi_m1 = (&eye - &k_a * &c1) * &phi - &eye;
        let g_dy = &k_a - &a;
        let mut g_du = vec![0.0; na];
        g_du[n] = -gs;
        let held = kfilter::Held {
            phi: (0..na)
                .map(|i| (0..na).map(|j| phi_m1[(i, j)]).collect())
                .collect(),
            g_dy: g_dy.iter().copied().collect(),
            g_du,
            at: (f.to_vec(), g),
            second: Some(HeldSecond {
                read,
                gain: k_b.iter().copied().collect(),
            }),
        };
        let finite = held
            .phi
            .iter()
            .flatten()
            .chain(&held.g_dy)
            .chain(
                held.second
                    .iter()
                    .flat_map(|s| s.read.iter().chain(&s.gain)),
            )
            .all(|v| v.is_finite());
        if finite {
            Ok(held)
        } else {
            Err("the estimator with both readings overflows f64".to_owned())
        }
    }
}

/// The poles (rad/s, re and im) of the held filter `h` with its second reading: the
/// eigenvalues z of its transition (I - L_2 h^T)(I + phi) over a sample as ln(z) / `ts`.
pub fn poles(h: &kfilter::Held, ts: f64) -> Option<Vec<(f64, f64)>> {
    let s = h.second.as_ref()?;
    let na = h.phi.len();
    let a = DMatrix::from_fn(na, na, |i, j| h.phi[i][j] + f64::from(u8::from(i == j)));
    let mut correct = DMatrix::<f64>::identity(na, na);
    for i in 0..na {
        for (j, r) in s.read.iter().enumerate() {
            correct[(i, j)] -= s.gain[i] * r;
        }
    }
    let z = super::eigenvalues(correct * a)?;
    let mut p: Vec<(f64, f64)> = z
        .iter()
        .map(|(re, im)| (re.hypot(*im).ln() / ts, im.atan2(*re) / ts))
        .collect();
    p.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.total_cmp(&y.1)));
    Some(p)
}

impl HeldSecond {
    /// The innovation e_2 = (y_2 - offset) - (h_0 y + sum_i h_i r_i) of the second reading
    /// `y2`, with `y` this sample's first reading and `r` the filter's state after its update:
    /// the generated code's order of evaluation.
    pub fn innovation(&self, y2: f64, offset: f64, y: f64, r: &[f64]) -> f64 {
        let terms = std::iter::once((self.read[0], y))
            .chain(self.read.iter().copied().zip(r.iter().copied()));
        y2 - offset - chain_sum(terms)
    }

    /// Corrects the filter's state by the second reading (r += L_2 e_2, a zero gain skipped).
    pub fn correct(&self, st: &mut FilterState, y2: f64) {
        let e = self.innovation(y2, st.y2_offset, st.y_prev, &st.r);
        for (r, l) in st.r.iter_mut().zip(&self.gain) {
            if *l != 0.0 {
                *r += l * e;
            }
        }
    }
}

/// Why the design cannot use a second sensor: the key to blame and the message.
pub(super) type Refusal = (&'static str, String);

/// A second sensor and its true map at each of the design's points.
pub(super) type WithMaps = (SecondReading, Vec<Vec<f64>>);

/// The largest amplitude of (m(p) - `nominal`) . x over the `maps` m(p) when y follows
/// A sin(`omega` t) on the nominal train (x_i = y^(i), so the amplitude is
/// A |sum_i (m_i(p) - nominal_i) (j omega)^i|): A is 1 rad, or less where following it would
/// take more than `limit` of u (the nominal u per rad is |(j omega)^n - sum_i f_i (j omega)^i|
/// / |theta_g|). What the second reading's map leaves unknown, in the reading's own units.
pub fn mismatch(
    nf: &NormalForm,
    nominal: &[f64],
    maps: &[Vec<f64>],
    omega: f64,
    limit: Option<f64>,
) -> f64 {
    use nalgebra::Complex;
    let jw = Complex::new(0.0, omega);
    let n = nf.order;
    let drift: Complex<f64> = nf
        .theta_f
        .iter()
        .enumerate()
        .map(|(i, c)| jw.powu(i as u32) * c.nominal)
        .sum();
    let per_rad = ((jw.powu(n as u32) - drift) / nf.theta_g.nominal).norm();
    let amplitude = limit.map_or(1.0, |l| (l / per_rad).min(1.0));
    maps.iter()
        .map(|m| {
            let off: Complex<f64> = m
                .iter()
                .zip(nominal)
                .enumerate()
                .map(|(i, (a, b))| jw.powu(i as u32) * (a - b))
                .sum();
            off.norm() * amplitude
        })
        .fold(0.0, f64::max)
}

/// What the declared disturbance torques away from the input make the second reading differ
/// from its map at standstill (rad): the map holds for torques at the input (the filters'
/// disturbance enters as u does), and a torque tau on another body twists the couplings
/// between it and the input. With the input held, K_rr q_r = tau (the other coordinates, K
/// the couplings' stiffness) gives the twist ratio_2 q_2 - m_0 q_out, summed in magnitude over
/// the torques at the nominal parameters. 0 for a `bound:` disturbance (no body is known).
pub fn disturbance_twist(model: &Model, nf: &NormalForm, body: &str, map0: f64) -> f64 {
    let (Some(train), Some(crate::model::Disturbance::Torques(torques))) =
        (nf.train.as_ref(), model.disturbance.as_ref())
    else {
        return 0.0;
    };
    let value = |s: &str| model.parameters.get(s).map(|p| p.nominal());
    let Ok(params) = crate::scenario::train_params(train, &value) else {
        return 0.0;
    };
    let find = |b: &str| {
        train
            .body(b)
            .and_then(|(k, g)| g.eval(&value).ok().map(|g| (k, g)))
    };
    let Some((c2, ratio2)) = find(body) else {
        return 0.0;
    };
    let m = params.inertia.len();
    let free: Vec<usize> = (0..m).filter(|k| *k != params.input).collect();
    let mut k = DMatrix::<f64>::zeros(m, m);
    for l in &params.links {
        k[(l.a, l.a)] += l.stiffness * l.ga * l.ga;
        k[(l.b, l.b)] += l.stiffness * l.gb * l.gb;
        k[(l.a, l.b)] -= l.stiffness * l.ga * l.gb;
        k[(l.b, l.a)] -= l.stiffness * l.ga * l.gb;
    }
    let krr = DMatrix::from_fn(free.len(), free.len(), |i, j| k[(free[i], free[j])]);
    let Some(lu) = Some(krr.lu()).filter(|lu| lu.is_invertible()) else {
        return 0.0;
    };
    let mut twist = 0.0;
    for t in torques {
        let Some((cj, gj)) = t.at.as_ref().and_then(|a| find(&a.value)) else {
            continue;
        };
        let Some(row) = free.iter().position(|c| *c == cj) else {
            continue;
        };
        let mut rhs = nalgebra::DVector::<f64>::zeros(free.len());
        rhs[row] = gj * t.torque.value;
        let Some(q) = lu.solve(&rhs) else {
            continue;
        };
        let at = |c: usize| free.iter().position(|f| *f == c).map_or(0.0, |i| q[i]);
        twist += (ratio2 * at(c2) - map0 * at(params.output)).abs();
    }
    if twist.is_finite() { twist } else { 0.0 }
}

/// The model's second sensor for the design (`sensors[1]`), with its true map at each of
/// `points` (the nominal point first, as [`super::parameter_points`] gives them): `Ok(None)`
/// without one, `Err((key, message))` where the design cannot use it. `delta` is the disturbance bound (normal-form units) the filters are designed for.
pub(super) fn from_model(
    model: &Model,
    nf: &NormalForm,
    points: &[BTreeMap<String, f64>],
    (delta, bandwidth): (f64, f64),
) -> Result<Option<WithMaps>, Refusal> {
    let (Some(first), Some(second), Some(spec)) = (
        model.sensors.first(),
        model.sensors.get(1),
        model.controller.as_ref(),
    ) else {
        return Ok(None);
    };
    let body = &second.body.value;
    if spec.estimator.kind != crate::model::EstimatorKind::KFilter {
        return Err((
            "controller.estimator.kind",
            format!(
                "the second sensor (`{body}`) is read by the Kalman filter of both readings, in \
                 place of the K-filters; the nominal observer reads one sensor: use \
                 `kind: kfilter` or list one sensor"
            ),
        ));
    }
    if !spec.adaptation.hold.as_ref().is_some_and(|h| h.value) {
        return Err((
            "controller.adaptation.hold",
            format!(
                "the second sensor (`{body}`) is read by the Kalman filter of both readings, which \
                 needs the estimates held: set `controller.adaptation.hold: true` \
                 (from encoders the estimates do not identify the train; the loop is checked \
                 over the box at the held values)"
            ),
        ));
    }
    let maps = maps_over(model, nf, body, points).map_err(|e| ("sensors", e))?;
    // The nominal point is the first of the points.
    let map = maps
        .first()
        .cloned()
        .ok_or(("sensors", "the box has no points".to_owned()))?;
    let g = nf.theta_g.nominal;
    let limit = spec.actuator_limit.as_ref().map(|l| l.value);
    // The lost motion between the sensor and the output, as the sensor reads it.
    let play = second
        .backlash
        .as_ref()
        .map_or(0.0, |b| (b.value * map[0]).abs());
    let mismatch = mismatch(nf, &map, &maps, bandwidth, limit)
        + disturbance_twist(model, nf, body, map[0])
        + play;
    Ok(Some((
        SecondReading {
            body: body.clone(),
            mismatch,
            map,
            resolution: second.resolution(),
            first_resolution: first.resolution(),
            process: (delta / g).powi(2),
            sample_time: spec.sample_time.value,
        },
        maps,
    )))
}
