//! What the sensors' counts do to u: inside the boundary layer the sampled loop with the
//! K-filters is linear ([`super::estimated_loop`]), and an encoder's rounding enters it as an
//! error on the reading. Taken as white, of variance step^2 / 12 (the rounding of a reading
//! that moves by many counts between samples), it reaches u through a fixed filter of the loop,
//! whose output's variance is the jitter a drive engineer sees on the torque. A lightly damped
//! mode of the loop concentrates that jitter at its frequency: where it carries most of it and
//! is loud enough to matter, the drive hums (the verdict's limit cycle, `scenario::acceptance`),
//! however well the error is held.

use nalgebra::{Complex, DMatrix, DVector};

/// Modes damped less than this are looked at for a hum; better damped ones spread their share
/// of the jitter over a band too wide to be heard as a tone.
pub const HUM_DAMPING: f64 = 0.1;

/// The least share of u's jitter a mode's band must carry to be a hum.
pub const HUM_SHARE: f64 = 0.5;

/// The least amplitude of a hum, relative to the actuator's limit (the verdict's
/// `CYCLE_FLOOR`, there relative to a run's max |u|).
pub const HUM_FLOOR: f64 = 1.0e-3;

/// The RMS of u's jitter, relative to the actuator's limit, above which the design warns:
/// its peaks are then several per cent of the limit, heard and felt on the drive.
pub const LOUD: f64 = 0.01;

/// A mode's band: its frequency plus or minus this many times its decay rate (per sample).
/// A resonance's own response puts (2 / pi) atan(5) = 87 % of its variance there.
pub const BAND_DECAYS: f64 = 5.0;

/// Points per band in its integral.
const BAND_POINTS: usize = 256;

/// u's jitter from the counts over the parameter box with the design's filters.
#[derive(Clone, Debug, PartialEq)]
pub struct Forecast {
    /// Each point's place (the nominal train first, then the corners of the box) and its
    /// jitter (`None` where the loop is not stable there).
    pub points: Vec<(String, Option<Jitter>)>,
    /// The loudest hum ([`Jitter::hum`]) at a point (its index), if any.
    pub hum: Option<(usize, Mode)>,
    /// The hum of the filters the design chose first, at a point, where it chose others to
    /// avoid it.
    pub avoided: Option<(usize, Mode)>,
}

impl Forecast {
    /// The jitter at the nominal parameters.
    pub fn nominal(&self) -> Option<&Jitter> {
        self.points.first().and_then(|(_, j)| j.as_ref())
    }
}

/// The jitter of u at one point of the parameter box.
#[derive(Clone, Debug, PartialEq)]
pub struct Jitter {
    /// The RMS of u from the readings' rounding (N m at the input, or the input's unit).
    pub rms: f64,
    /// The lightly damped mode ([`HUM_DAMPING`]) whose band carries the largest share of it.
    pub mode: Option<Mode>,
    /// The largest |u| after one reading moves by one step (sqrt(12 variance)) and stays,
    /// over [`STEP_SAMPLES`]: the kick a change of count gives the torque at rest, where the
    /// rounding is no longer white.
    pub count_step: f64,
    /// Each reading's share of u's variance, in the order of the readings (their roundings
    /// are independent, so the shares add up to 1; all 0 where the RMS is).
    pub shares: Vec<f64>,
}

/// The factor by which one reading's step must shrink to bring u's RMS from `rms` to
/// `target`, that reading carrying `share` of its variance and the filters kept: the variance
/// from a reading scales with its step squared, so the factor f solves
/// share / f^2 + (1 - share) = (target / rms)^2. `None` where refining that reading alone
/// cannot (the others' part alone is above the target), `Some(1)` where the RMS is already
/// at most the target.
pub fn finer_by(rms: f64, share: f64, target: f64) -> Option<f64> {
    if rms <= target {
        return Some(1.0);
    }
    let room = (target / rms).powi(2) - (1.0 - share);
    (room > 0.0 && share > 0.0).then(|| (share / room).sqrt())
}

/// The samples over which [`Jitter::count_step`] looks for the largest |u|.
pub const STEP_SAMPLES: usize = 5000;

/// A lightly damped mode of the loop and its share of u's jitter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mode {
    /// Hz.
    pub frequency: f64,
    /// Its damping ratio.
    pub damping: f64,
    /// The share of u's variance in its band ([`BAND_DECAYS`]).
    pub share: f64,
    /// The amplitude of the tone that share makes: sqrt(2 share) times the RMS.
    pub amplitude: f64,
}

impl Jitter {
    /// The hum, if any: the mode carries [`HUM_SHARE`] of the jitter and its tone reaches
    /// [`HUM_FLOOR`] of the actuator's `limit`.
    pub fn hum(&self, limit: f64) -> Option<Mode> {
        self.mode
            .filter(|m| m.share >= HUM_SHARE && m.amplitude >= HUM_FLOOR * limit)
    }
}

/// The jitter of u in the sampled loop x' = `closed` x + sum_j b_j n_j, u = x'[`u`], with
/// `readings` the pairs (b_j, variance of n_j), at the sample time `ts`. `None` where the loop
/// is not stable (its variance does not converge) or its eigenvalues are not found.
pub fn forecast(
    closed: &DMatrix<f64>,
    readings: &[(DVector<f64>, f64)],
    u: usize,
    ts: f64,
) -> Option<Jitter> {
    let dim = closed.nrows();
    let mut noise = DMatrix::<f64>::zeros(dim, dim);
    for (b, var) in readings {
        noise += b * b.transpose() * *var;
    }
    let variance = stationary(closed, noise)?[(u, u)];
    if !(variance.is_finite() && variance >= 0.0) {
        return None;
    }
    let rms = variance.sqrt();
    // Each reading's part of the variance; the last one's is what the others leave.
    let mut shares: Vec<f64> = readings
        .iter()
        .take(readings.len().saturating_sub(1))
        .map(|(b, var)| {
            let part = stationary(closed, b * b.transpose() * *var).map_or(0.0, |p| p[(u, u)]);
            if variance > 0.0 { part / variance } else { 0.0 }
        })
        .collect();
    if !readings.is_empty() {
        let rest = if variance > 0.0 {
            (1.0 - shares.iter().sum::<f64>()).max(0.0)
        } else {
            0.0
        };
        shares.push(rest);
    }
    let count_step = readings
        .iter()
        .map(|(b, var)| step_peak(closed, b, u) * (12.0 * var).sqrt())
        .fold(0.0, f64::max);
    if rms == 0.0 {
        return Some(Jitter {
            rms,
            mode: None,
            count_step,
            shares,
        });
    }
    let eigen = super::eigenvalues(closed.clone())?;
    let mut best: Option<Mode> = None;
    for (re, im) in eigen {
        let theta = im.atan2(re);
        let decay = -re.hypot(im).ln();
        if theta <= 1e-12 || theta >= std::f64::consts::PI || decay <= 0.0 {
            continue;
        }
        let damping = decay / decay.hypot(theta);
        if damping >= HUM_DAMPING {
            continue;
        }
        let lo = (theta - BAND_DECAYS * decay).max(0.0);
        let hi = (theta + BAND_DECAYS * decay).min(std::f64::consts::PI);
        let step = (hi - lo) / BAND_POINTS as f64;
        let band: f64 = (0..BAND_POINTS)
            .map(|k| spectrum(closed, readings, u, lo + (k as f64 + 0.5) * step))
            .sum::<f64>()
            * step
            / std::f64::consts::PI;
        let share = (band / variance).min(1.0);
        if best.is_none_or(|b| share > b.share) {
            best = Some(Mode {
                frequency: theta / (std::f64::consts::TAU * ts),
                damping,
                share,
                amplitude: (2.0 * share).sqrt() * rms,
            });
        }
    }
    Some(Jitter {
        rms,
        mode: best,
        count_step,
        shares,
    })
}

/// The largest |u| over [`STEP_SAMPLES`] after a unit step on the reading whose response is
/// `b`: the running sum of the impulse response (A^k b)[u].
fn step_peak(a: &DMatrix<f64>, b: &DVector<f64>, u: usize) -> f64 {
    let mut x = b.clone();
    let (mut sum, mut peak) = (0.0f64, 0.0f64);
    for _ in 0..STEP_SAMPLES {
        sum += x[u];
        peak = peak.max(sum.abs());
        x = a * &x;
    }
    peak
}

/// The stationary covariance P = A P A^T + Q, by doubling: P = sum_k A^k Q A^k^T summed
/// 2^j terms at a time. `None` where it does not converge in 64 doublings (A not stable).
fn stationary(a: &DMatrix<f64>, q: DMatrix<f64>) -> Option<DMatrix<f64>> {
    let mut p = q;
    let mut power = a.clone();
    for _ in 0..64 {
        let added = &power * &p * power.transpose();
        p += &added;
        power = &power * &power;
        if !p.iter().all(|v| v.is_finite()) {
            return None;
        }
        if power.norm() < 1e-12 && added.norm() <= 1e-15 * p.norm() {
            return Some(p);
        }
    }
    None
}

/// The spectral density of u at the angle `theta` (rad per sample): sum_j var_j
/// |(e^(i theta) I - A)^(-1) b_j|_u^2 (u's variance is its integral over (0, pi) divided by pi).
fn spectrum(a: &DMatrix<f64>, readings: &[(DVector<f64>, f64)], u: usize, theta: f64) -> f64 {
    let dim = a.nrows();
    let z = Complex::new(theta.cos(), theta.sin());
    let m = DMatrix::<Complex<f64>>::from_fn(dim, dim, |r, c| {
        let v = Complex::new(-a[(r, c)], 0.0);
        if r == c { v + z } else { v }
    });
    let lu = m.lu();
    readings
        .iter()
        .map(|(b, var)| {
            let rhs = DVector::<Complex<f64>>::from_fn(dim, |r, _| Complex::new(b[r], 0.0));
            lu.solve(&rhs)
                .map_or(f64::INFINITY, |x| x[u].norm_sqr() * var)
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_first_order_loop_has_the_closed_form_variance_and_no_mode() {
        // x' = a x + b n, u = x': var = b^2 var_n / (1 - a^2).
        let (a, b, var) = (0.9, 0.3, 2.0);
        let j = forecast(
            &DMatrix::from_element(1, 1, a),
            &[(DVector::from_element(1, b), var)],
            0,
            1e-3,
        )
        .expect("stable");
        let exact = (b * b * var / (1.0 - a * a)).sqrt();
        assert!((j.rms - exact).abs() < 1e-12 * exact, "{} {exact}", j.rms);
        assert_eq!(j.mode, None);
        // A step of sqrt(12 var) on the reading: u climbs to b / (1 - a) of it.
        let step = b / (1.0 - a) * (12.0 * var).sqrt();
        assert!(
            (j.count_step - step).abs() < 1e-9 * step,
            "{} {step}",
            j.count_step
        );
    }

    #[test]
    fn two_readings_share_the_variance_as_their_closed_forms_do_and_one_refined_is_sized() {
        // x' = a x + b1 n1 + b2 n2 (u = x'): each reading's part b_j^2 var_j / (1 - a^2).
        let (a, b1, b2, v1, v2) = (0.8, 0.5, 0.2, 1.0, 3.0);
        let j = forecast(
            &DMatrix::from_element(1, 1, a),
            &[
                (DVector::from_element(1, b1), v1),
                (DVector::from_element(1, b2), v2),
            ],
            0,
            1e-3,
        )
        .expect("stable");
        let (p1, p2) = (b1 * b1 * v1, b2 * b2 * v2);
        for (share, part) in j.shares.iter().zip([p1, p2]) {
            assert!((share - part / (p1 + p2)).abs() < 1e-12, "{:?}", j.shares);
        }
        // Refining the first reading by f leaves p1 / f^2 + p2: at the f finer_by gives, the
        // RMS is the target.
        let target = 0.8 * j.rms;
        let f = finer_by(j.rms, j.shares[0], target).expect("the first reading can do it");
        let rms = ((p1 / (f * f) + p2) / (1.0 - a * a)).sqrt();
        assert!((rms - target).abs() < 1e-12 * target, "{rms} {target}");
        // The second's part alone is above a tenth of the RMS: refining the first cannot.
        assert_eq!(finer_by(j.rms, j.shares[0], 0.1 * j.rms), None);
        assert_eq!(finer_by(j.rms, j.shares[0], 2.0 * j.rms), Some(1.0));
    }

    /// A resonator at `f` Hz damped `zeta`, sampled at `ts`, driven by white noise, plus a
    /// first-order path that adds broadband noise of the variance `broad`.
    fn resonator(
        f: f64,
        zeta: f64,
        ts: f64,
        broad: f64,
    ) -> (DMatrix<f64>, Vec<(DVector<f64>, f64)>) {
        let w = std::f64::consts::TAU * f / (1.0 - zeta * zeta).sqrt();
        let r = (-zeta * w * ts).exp();
        let th = w * (1.0 - zeta * zeta).sqrt() * ts;
        // States: the resonator's two (a rotation scaled by r) and u = resonator's first + white.
        let mut a = DMatrix::<f64>::zeros(3, 3);
        a[(0, 0)] = r * th.cos();
        a[(0, 1)] = -r * th.sin();
        a[(1, 0)] = r * th.sin();
        a[(1, 1)] = r * th.cos();
        a[(2, 0)] = 1.0;
        let b1 = DVector::from_vec(vec![1.0, 0.0, 0.0]);
        let b2 = DVector::from_vec(vec![0.0, 0.0, 1.0]);
        (a, vec![(b1, 1.0), (b2, broad)])
    }

    #[test]
    fn a_lightly_damped_resonator_carries_its_share_at_its_frequency() {
        let ts = 1e-4;
        // Alone: the band holds about (2 / pi) atan(5) of its variance.
        let (a, r) = resonator(58.0, 0.004, ts, 0.0);
        let j = forecast(&a, &r, 2, ts).expect("stable");
        let m = j.mode.expect("a light mode");
        assert!((m.frequency - 58.0).abs() < 0.01, "{m:?}");
        assert!((m.damping - 0.004).abs() < 1e-6, "{m:?}");
        let atan = 2.0 / std::f64::consts::PI * 5f64.atan();
        assert!((m.share - atan).abs() < 0.02, "{m:?} against {atan}");
        assert!(j.hum(1.0).is_some());
        // Its variance, u = x0 (one sample late): sum_k r^(2k) cos^2(k theta)
        // = (1 / (1 - r^2) + Re 1 / (1 - r^2 e^(2 i theta))) / 2.
        let w = std::f64::consts::TAU * 58.0 / (1.0f64 - 1.6e-5).sqrt();
        let (rr, th) = ((-0.004 * w * ts).exp(), w * (1.0f64 - 1.6e-5).sqrt() * ts);
        let c = Complex::new(1.0, 0.0) - Complex::from_polar(rr * rr, 2.0 * th);
        let exact = (0.5 * (1.0 / (1.0 - rr * rr) + (1.0 / c).re)).sqrt();
        assert!((j.rms - exact).abs() < 1e-6 * exact, "{} {exact}", j.rms);
        // Drowned in broadband noise twenty times its variance: still found, no longer a hum.
        let (a, r) = resonator(58.0, 0.004, ts, 20.0 / (1.0 - rr * rr));
        let j = forecast(&a, &r, 2, ts).expect("stable");
        let m = j.mode.expect("a light mode");
        assert!(m.share < 0.1, "{m:?}");
        assert_eq!(j.hum(1.0), None);
        // Loud enough only against a small actuator.
        let (a, r) = resonator(58.0, 0.004, ts, 0.0);
        let j = forecast(&a, &r, 2, ts).expect("stable");
        assert_eq!(j.hum(1e4 * j.rms), None);
    }

    #[test]
    fn an_unstable_loop_has_no_forecast() {
        let a = DMatrix::from_element(1, 1, 1.01);
        assert_eq!(
            forecast(&a, &[(DVector::from_element(1, 1.0), 1.0)], 0, 1e-3),
            None
        );
    }
}
