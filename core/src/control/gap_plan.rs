//! The gap plan (`controller.backlash: plan`, docs/method.md 3.7): a motor and a load coupled by
//! one backlashed link, read by an encoder each, driven by a law that plans the gap instead of
//! tracking through it.
//!
//! The load's reference w fixes the torque the link must pass to the load, F = J2 w'' + b2 w'.
//! The plan puts the motor, in the load's angle, at
//!
//! ```text
//! w + sigma g + F c
//! ```
//!
//! where g is the gap's half width at the load, c the link's compliance at the load (the middle
//! of its range over the box) and sigma the flank F presses: its sign `crossing / 2` ahead
//! (F + (crossing / 2) F', from w'''), 0 where F vanishes (the load rests free in the gap's
//! middle). A change of flank is a quintic move of sigma over `crossing` seconds, so that the
//! motor crosses the gap with a bounded acceleration and meets the other flank at the load's
//! speed. A collocated loop on the motor follows the plan: the feedforward of the motor's
//! inertia and damping, the link's planned torque F / N and the motor's Coulomb torque (the
//! disturbance declared on it), a PD at `loop_bandwidth` on the motor's state, and the
//! cancellation of the torque that none of these explains. A Kalman filter of the motor alone
//! (angle, velocity and a drifting torque, the planned link torque its known input) gives that
//! state and torque from the motor's encoder.
//!
//! At rest the load coasts free in the gap (its viscous friction alone stops it, after
//! J2 / b2). The rest catch watches it with a filter of the free load, predicts where it stops,
//! and where that is more than [`catch::BAND`] counts from w, moves the motor's flank into the
//! load at the relative velocity whose knock changes the load's velocity by what stops it at w
//! (the knock's gain, measured by each knock for the next), then back to the gap's middle.
//!
//! Only the known part of the train enters: the inertias, dampings and the ratio must be known
//! (the same at every corner of the box); the link's stiffness may be uncertain, and moves the
//! load only by F times the compliance's half span.
//!
//! # Discrete time (the semantics the generated step matches)
//!
//! Once per sample, with the readings y (load) and y2 (motor), and w .. w^(4)
//! ([`GapPlan::read`], [`GapPlan::law`], [`GapPlan::applied`] in that order):
//!
//! 1. on the first sample the motor's filter starts at (y2, 0, 0) and the load's at (y, 0);
//!    then z += L (y2 - z0), and the load's filter takes y (or restarts at y and the motor's
//!    velocity where the last sample pressed a flank firmly);
//! 2. at rest the phase moves (watch once the plan rests in the gap's middle; a knock where
//!    the watched load's stop is off w; watch again after it);
//! 3. outside a knock: F = J2 w'' + b2 w', Fa = F at h = crossing / 2 ahead (its second-order
//!    Taylor series); want = 1, -1 or 0 as Fa > 1e-12, < -1e-12 or neither; with the crossing
//!    finished (k >= K) and want != to: from = sigma, to = want, k = 0; tau = min(k, K) / K,
//!    p = ((6 tau - 15) tau + 10) tau^3 (and its derivatives), sigma = from + (to - from) p,
//!    the motor's reference r = N (w + sigma g + F c) and its two derivatives;
//!    in a knock, r = N (the load's predicted coast + the flank's planned offset);
//! 4. u = (J1 r'' + b1 r' + F / N + fc - z2 + J1 (2 L (r' - z1) + L^2 (r - z0))) / gain, fc
//!    the Coulomb torque with r''s sign (0 below 1e-6 rad/s), clamped to the actuator limit;
//! 5. z = A z + B (gain u - F / N - fc), the free load's filter predicted over the sample
//!    (not while pressed), and the clocks advanced.

use super::{Choice, err, project, short};
use crate::model::{ControllerSpec, Disturbance, Model, ModelError, Plant};
use crate::reduce::NormalForm;
use nalgebra::{DMatrix, Matrix4};
use std::collections::BTreeMap;

/// The time a change of flank takes (s): the quintic that moves the motor across the gap.
pub const CROSSING_TIME: f64 = 0.01;
/// The motor loop's bandwidth as a share of the train's lowest locked-link frequency over the
/// box: the loop must not excite the link's mode.
pub const LOOP_SHARE: f64 = 1.0 / 3.0;
/// The intensity of the drifting torque in the motor's filter ((N m)^2 / s): the error of the
/// planned link torque and of the Coulomb model, which the law cancels. On two_wheel every
/// value from 0.3 to 3 catches the rest within 20 counts with 0 to 7.5 mN m of true Coulomb
/// torque on the motor (1e-2 and 1e2 do not: a slow estimate lags the friction, a fast one
/// puts the encoder's counts into u).
pub const DRIFT_INTENSITY: f64 = 1.0;
/// The finest motor encoder (bits per revolution) the jitter's warning looks at for a remedy.
pub const FINEST_BITS: i32 = 24;
/// |F ahead| (N m) below which the plan presses no flank.
pub const REST_TORQUE: f64 = 1e-12;
/// The motor velocity (rad/s) below which the Coulomb feedforward is 0.
pub const STILL: f64 = 1e-6;

/// Why the plan is generated in f64 only: its filters carry the motor's angle to a fraction of
/// its encoder's count, and its phases decide on comparisons of such values, so that f32
/// rounding changes its decisions (on two_wheel_encoders the f32 replay of the step differs from
/// the first knock on, u off by 3.4 times max |u|).
pub const F32_REFUSAL: &str = "the gap plan's filters carry angles to a fraction of an encoder count \
     and its phases decide on comparisons of them, which f32 rounding changes";

/// The designed plan: numbers only.
#[derive(Clone, Debug, PartialEq)]
pub struct GapPlan {
    /// J1, the motor's inertia (its coordinate's).
    pub motor_inertia: f64,
    /// b1, the motor's viscous damping.
    pub motor_damping: f64,
    /// J2, the load's inertia.
    pub load_inertia: f64,
    /// b2, the load's viscous damping.
    pub load_damping: f64,
    /// The gain of u on the motor's coordinate.
    pub input_gain: f64,
    /// N: the motor's angle per load angle with the link closed.
    pub ratio: f64,
    /// g: the gap's half width in the load's angle (rad).
    pub half_gap: f64,
    /// c: the link's compliance at the load (rad / (N m)), the middle of its range.
    pub compliance: f64,
    /// Half the compliance's range over the box.
    pub compliance_span: f64,
    /// The motor's Coulomb torque the feedforward assumes (N m).
    pub coulomb: f64,
    /// The motor loop's bandwidth (rad/s).
    pub loop_bandwidth: f64,
    /// K: a change of flank's length in samples.
    pub crossing_samples: u32,
    /// h: how far ahead the flank is chosen (s).
    pub lookahead: f64,
    /// The motor filter's transition over a sample (zero-order hold).
    pub transition: [[f64; 3]; 3],
    /// Its input column.
    pub input: [f64; 3],
    /// Its steady-state Kalman gain.
    pub gain: [f64; 3],
    /// The motor encoder's step (rad).
    pub motor_resolution: f64,
    /// The load encoder's step (rad).
    pub load_resolution: f64,
    /// The sample time (s).
    pub sample_time: f64,
    /// exp(-Ts / tau), tau = J2 / b2: the free load's velocity over a sample.
    pub free_decay: f64,
    /// The samples the load's filter watches before it judges the stop.
    pub watch_samples: f64,
}

/// The plan's phases at rest (the state's `phase`).
pub mod phase {
    /// The reference moves (or the plan still crosses): the flank plan.
    pub const MOVE: f64 = 0.0;
    /// At rest in the gap's middle: the load's filter predicts where the coasting load stops.
    pub const WATCH: f64 = 1.0;
    /// A knock under way: the motor's flank meets the load at a planned relative velocity.
    pub const KNOCK: f64 = 2.0;
}

/// The rest catch's constants (docs/method.md 3.7, "The rest catch"), in the load encoder's
/// counts where they are positions.
pub mod catch {
    /// How long the load's filter watches before it judges the load's stop (s).
    pub const WATCH_TIME: f64 = 0.2;
    /// A predicted stop further than this from w (counts) is caught by a knock.
    pub const BAND: f64 = 3.0;
    /// The knock's change of the load's velocity per relative approach velocity (the motor's
    /// flank at a constant velocity into the free load; 1.31 to 1.44 over two_wheel's box in a
    /// trial with the exact motor, 1.7 to 3.3 judged in its step: docs/method.md 3.7).
    pub const KNOCK_GAIN: f64 = 1.36;
    /// The bounds of the knock gain a knock measures.
    pub const KNOCK_GAINS: (f64, f64) = (0.5, 4.0);
    /// The flank waits this far short of the predicted load (counts) ...
    pub const STANDOFF: f64 = 2.0;
    /// ... and approaches until this far past it (counts).
    pub const OVERRUN: f64 = 1.5;
    /// The quintic moves to the standoff and back to the gap's middle (s).
    pub const REPOSITION: f64 = 0.03;
    /// The approach velocity's bounds (rad/s at the load).
    pub const APPROACH: (f64, f64) = (1e-4, 2e-3);
    /// |F| (N m) above which the plan presses a flank firmly: the load moves with the motor.
    pub const FIRM_TORQUE: f64 = 5e-3;
    /// The load filter's velocity deviation when it lets go of a flank (rad/s).
    pub const RELEASE_VELOCITY: f64 = 5e-4;
    /// |w^(k)| below which the reference rests.
    pub const REST: f64 = 1e-12;
}

/// The plan's state between samples (every entry a float, flags 0 or 1, counters whole).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GapState {
    /// The motor filter: angle, velocity, drifting torque.
    pub z: [f64; 3],
    /// sigma of the last sample.
    pub sigma: f64,
    /// The crossing's start flank.
    pub from: f64,
    /// The flank the last crossing goes to.
    pub to: f64,
    /// Samples since the last crossing began (at most K).
    pub count: f64,
    /// Whether the filters have seen a reading.
    pub started: bool,
    /// The free load's filter: angle and velocity.
    pub load: [f64; 2],
    /// Its covariance p00, p01, p11.
    pub cov: [f64; 3],
    /// 1 where the last sample pressed a flank firmly (the load moves with the motor).
    pub firm: f64,
    /// [`phase`].
    pub phase: f64,
    /// Samples watched.
    pub since: f64,
    /// Samples since the knock began.
    pub knock_samples: f64,
    /// exp(-t / tau) since the knock began, tau = J2 / b2.
    pub decay: f64,
    /// The knock: the load's angle and velocity at its start, its side, the approach velocity,
    /// the approach's end and the knock's end (s from its start), the flank's start.
    pub knock: [f64; 7],
    /// The knock's change of the load's velocity per approach velocity, as the last knock
    /// measured it ([`catch::KNOCK_GAIN`] before the first).
    pub kappa: f64,
    /// 1 from a knock's end to the judgement that measures it.
    pub knocked: f64,
}

impl GapState {
    /// At rest, no crossing under way.
    pub fn new(plan: &GapPlan) -> Self {
        GapState {
            count: f64::from(plan.crossing_samples),
            decay: 1.0,
            kappa: catch::KNOCK_GAIN,
            ..GapState::default()
        }
    }
}

/// What one step computed (for the caller's faults and traces).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GapStep {
    /// u before the actuator limit.
    pub u: f64,
    /// The motor's position error r - z0 (rad), the step's "surface".
    pub error: f64,
    /// The motor torque the filter takes besides u: F / N + fc.
    pub known: f64,
}

/// The quintic 10 t^3 - 15 t^4 + 6 t^5 and its first two derivatives at `t` in [0, 1].
pub fn quintic(t: f64) -> (f64, f64, f64) {
    let t2 = t * t;
    let p = ((6.0 * t - 15.0) * t + 10.0) * t2 * t;
    let dp = ((30.0 * t - 60.0) * t + 30.0) * t2;
    let ddp = ((120.0 * t - 180.0) * t + 60.0) * t;
    (p, dp, ddp)
}

/// `t` clamped to at most 1.
fn to_one(t: f64) -> f64 {
    if t > 1.0 { 1.0 } else { t }
}

/// sgn with a dead band: 1, -1 or 0 as `v` > `band`, < -`band` or neither.
pub fn flank(v: f64, band: f64) -> f64 {
    if v > band {
        1.0
    } else if v < -band {
        -1.0
    } else {
        0.0
    }
}

impl GapPlan {
    /// The free load's time constant J2 / b2 (s; infinite without damping).
    pub fn free_time(&self) -> f64 {
        self.load_inertia / self.load_damping
    }

    /// The filters' measurement update: the motor's with its reading `y2`, the load's with `y`
    /// (reset to the motor's image where the last sample pressed a flank firmly).
    pub fn read(&self, st: &mut GapState, y: f64, y2: f64) {
        let q = self.load_resolution;
        let v0 = catch::RELEASE_VELOCITY;
        if !st.started {
            st.z = [y2, 0.0, 0.0];
            st.load = [y, 0.0];
            st.cov = [q * q, 0.0, v0 * v0];
            st.started = true;
        }
        let innovation = y2 - st.z[0];
        for (z, l) in st.z.iter_mut().zip(&self.gain) {
            *z += l * innovation;
        }
        if st.firm == 1.0 {
            st.load = [y, st.z[1] / self.ratio];
            st.cov = [q * q, 0.0, v0 * v0];
        } else {
            let [p00, p01, p11] = st.cov;
            let s = p00 + q * q / 12.0;
            let (g0, g1) = (p00 / s, p01 / s);
            let e = y - st.load[0];
            st.load = [st.load[0] + g0 * e, st.load[1] + g1 * e];
            st.cov = [p00 - g0 * p00, p01 - g0 * p01, p11 - g1 * p01];
        }
    }

    /// The law before the limit, from the load's reference `w` (at least 5 entries) and the
    /// filters after this sample's readings; moves the plan's phase.
    pub fn law(&self, st: &mut GapState, w: &[f64]) -> GapStep {
        let (j2, b2) = (self.load_inertia, self.load_damping);
        let ts = self.sample_time;
        let k = f64::from(self.crossing_samples);
        let q = self.load_resolution;
        let tau_free = self.free_time();
        // The phase at rest.
        let rest = w[1..5].iter().all(|v| v.abs() < catch::REST);
        let crossing = st.count < k;
        if !rest {
            st.phase = phase::MOVE;
        } else if st.phase == phase::MOVE && !crossing && st.sigma == 0.0 {
            st.phase = phase::WATCH;
            st.since = 0.0;
        } else if st.phase == phase::KNOCK && st.knock_samples * ts >= st.knock[5] {
            st.phase = phase::WATCH;
            st.since = 0.0;
            st.knocked = 1.0;
            let v0 = catch::RELEASE_VELOCITY;
            st.cov = [st.cov[0], 0.0, v0 * v0];
        }
        if st.phase == phase::WATCH && st.since >= self.watch_samples {
            if st.knocked == 1.0 {
                // What the last knock gave: the load's velocity less its coast without it.
                let given = st.load[1] - st.knock[1] * st.decay;
                let (lo, hi) = catch::KNOCK_GAINS;
                st.kappa = project(given.abs() / st.knock[3], lo, hi);
                st.knocked = 0.0;
            }
            let stop = st.load[0] + st.load[1] * tau_free;
            let miss = stop - w[0];
            if miss.abs() > catch::BAND * q {
                let dv = (w[0] - stop) / tau_free;
                let (lo, hi) = catch::APPROACH;
                let v_rel = project(dv.abs() / st.kappa, lo, hi);
                let t2 = catch::REPOSITION + (catch::STANDOFF + catch::OVERRUN) * q / v_rel;
                let end = t2 + catch::REPOSITION + 0.01;
                st.knock = [
                    st.load[0],
                    st.load[1],
                    flank(dv, 0.0),
                    v_rel,
                    t2,
                    end,
                    st.sigma * self.half_gap,
                ];
                st.phase = phase::KNOCK;
                st.knock_samples = 0.0;
                st.decay = 1.0;
            } else {
                st.since = 0.0;
            }
        }
        let g = self.half_gap;
        let (f, th, dth, ddth) = if st.phase == phase::KNOCK {
            let [y0, v0, side, v_rel, t2, _, d0] = st.knock;
            let t = st.knock_samples * ts;
            let rep = catch::REPOSITION;
            let yp = y0 + v0 * tau_free * (1.0 - st.decay);
            let vp = v0 * st.decay;
            let stand = side * (g - catch::STANDOFF * q);
            let d_end = stand + side * v_rel * (t2 - rep);
            let (d, dd, ddd) = if t < rep {
                let (p, dp, ddp) = quintic(t / rep);
                let span = stand - d0;
                (d0 + span * p, span * dp / rep, span * ddp / (rep * rep))
            } else if t < t2 {
                (stand + side * v_rel * (t - rep), side * v_rel, 0.0)
            } else {
                let (p, dp, ddp) = quintic(to_one((t - t2) / rep));
                (
                    d_end * (1.0 - p),
                    -(d_end * dp / rep),
                    -(d_end * ddp / (rep * rep)),
                )
            };
            st.sigma = 0.0;
            st.from = 0.0;
            st.to = 0.0;
            st.count = k;
            st.firm = 0.0;
            (0.0, yp + d, vp + dd, ddd - vp / tau_free)
        } else {
            let f = j2 * w[2] + b2 * w[1];
            let h = self.lookahead;
            let hh = 0.5 * h * h;
            let ahead = j2 * (w[2] + h * w[3] + hh * w[4]) + b2 * (w[1] + h * w[2] + hh * w[3]);
            let want = flank(ahead, REST_TORQUE);
            if want != st.to && st.count >= k {
                st.from = st.sigma;
                st.to = want;
                st.count = 0.0;
            }
            let (p, dp, ddp) = quintic(to_one(st.count / k));
            let span = st.to - st.from;
            let t = CROSSING_TIME;
            st.sigma = st.from + span * p;
            let pressed = st.count >= k && f * st.sigma > 0.0 && f.abs() > catch::FIRM_TORQUE;
            st.firm = if pressed { 1.0 } else { 0.0 };
            (
                f,
                w[0] + st.sigma * g + f * self.compliance,
                w[1] + span * dp / t * g,
                w[2] + span * ddp / (t * t) * g,
            )
        };
        let n = self.ratio;
        let (r0, r1, r2) = (n * th, n * dth, n * ddth);
        let fc = flank(r1, STILL) * self.coulomb;
        let known = f / n + fc;
        let l = self.loop_bandwidth;
        let j1 = self.motor_inertia;
        let error = r0 - st.z[0];
        let pd = 2.0 * l * (r1 - st.z[1]) + l * l * error;
        let u = (j1 * r2 + self.motor_damping * r1 + known - st.z[2] + j1 * pd) / self.input_gain;
        GapStep { u, error, known }
    }

    /// The filters' time update with the applied `u` and the step's known torque, and the
    /// clocks.
    pub fn applied(&self, st: &mut GapState, u: f64, known: f64) {
        let torque = self.input_gain * u - known;
        let z = st.z;
        for (i, out) in st.z.iter_mut().enumerate() {
            // The terms of a zero coefficient skipped, as the generated code omits them.
            let terms = self.transition[i]
                .iter()
                .zip(&z)
                .chain(std::iter::once((&self.input[i], &torque)))
                .filter(|(c, _)| **c != 0.0)
                .map(|(c, v)| if *c == 1.0 { *v } else { c * v });
            *out = terms.reduce(|acc, t| acc + t).unwrap_or(0.0);
        }
        if st.firm != 1.0 {
            let (a, c) = (self.free_decay, self.free_time() * (1.0 - self.free_decay));
            let [p00, p01, p11] = st.cov;
            st.load = [st.load[0] + c * st.load[1], a * st.load[1]];
            st.cov = [
                p00 + 2.0 * c * p01 + c * c * p11,
                a * (p01 + c * p11),
                a * a * p11,
            ];
        }
        if st.count < f64::from(self.crossing_samples) {
            st.count += 1.0;
        }
        st.since += 1.0;
        st.knock_samples += 1.0;
        st.decay *= self.free_decay;
    }
}

/// The motor filter's transition, input column and gain.
type MotorFilter = ([[f64; 3]; 3], [f64; 3], [f64; 3]);

/// The motor's filter: x = (angle, velocity, torque), x' = (v, (t + torque - b v) / J, 0) over a
/// sample with t held, and its steady-state Kalman gain for an encoder of step `q` (variance
/// q^2 / 12) and a torque drifting with intensity [`DRIFT_INTENSITY`]; `None` where its Riccati
/// equation does not converge.
fn motor_filter(j: f64, b: f64, ts: f64, q: f64) -> Option<MotorFilter> {
    let mut m = Matrix4::<f64>::zeros();
    m[(0, 1)] = 1.0;
    m[(1, 1)] = -b / j;
    m[(1, 2)] = 1.0 / j;
    m[(1, 3)] = 1.0 / j;
    let e = (m * ts).exp();
    let phi = DMatrix::from_fn(3, 3, |i, j| e[(i, j)]);
    let r = (q * q / 12.0).max(1e-30);
    let mut qn = DMatrix::<f64>::zeros(3, 3);
    qn[(2, 2)] = DRIFT_INTENSITY * ts;
    let mut c = DMatrix::<f64>::zeros(1, 3);
    c[(0, 0)] = 1.0;
    // The a-priori covariance of the steady state; the filter's gain P C^T / (C P C^T + r).
    let p = super::kfilter::dare(&phi, &c, &qn, &[r])?;
    Some((
        std::array::from_fn(|i| std::array::from_fn(|j| phi[(i, j)])),
        std::array::from_fn(|i| e[(i, 3)]),
        std::array::from_fn(|i| p[(i, 0)] / (p[(0, 0)] + r)),
    ))
}

/// The plan of `model` (`controller.backlash: plan`), or `None` with the reasons in `errors`,
/// located at `controller.backlash`.
pub(super) fn design(
    model: &Model,
    nf: &NormalForm,
    spec: &ControllerSpec,
    points: &[BTreeMap<String, f64>],
    errors: &mut Vec<ModelError>,
    (rationale, warnings): (&mut Vec<Choice>, &mut Vec<ModelError>),
) -> Option<GapPlan> {
    let key = "controller.backlash";
    let loc = spec.backlash.as_ref().map_or(spec.loc, |b| b.loc);
    let refuse = |errors: &mut Vec<ModelError>, why: String| {
        errors.push(err(
            model,
            loc,
            key,
            format!("`backlash: plan` {why} (or `backlash: through`: the adaptive law)"),
        ));
        None
    };
    let (Some(train), Plant::Train(declared)) = (nf.train.as_ref(), &model.plant) else {
        return refuse(
            errors,
            "needs a `train:` of a motor and a load (the plan is made from its bodies)".into(),
        );
    };
    let (input, output) = (train.input, train.output);
    if train.coordinates.len() != 2 || train.links.len() != 1 || input == output {
        return refuse(
            errors,
            format!(
                "is made for a motor and a load coupled by one link, the input on one and the \
                 output on the other; this train reduces to {} coordinates and {} links{}",
                train.coordinates.len(),
                train.links.len(),
                if input == output {
                    ", the input on the output's"
                } else {
                    ""
                }
            ),
        );
    }
    let link = &train.links[0];
    let Some(width) = declared
        .couplings
        .get(link.coupling)
        .and_then(|c| c.backlash.as_ref())
        .map(|b| b.value)
    else {
        return refuse(
            errors,
            format!(
                "plans a declared gap: `train.couplings[{}]` has no `backlash`",
                link.coupling
            ),
        );
    };
    let body_at = |coordinate: usize| {
        train
            .body_map
            .iter()
            .find(|(_, c, g)| *c == coordinate && g.to_string() == "1")
            .map(|(b, _, _)| b.clone())
    };
    let (Some(motor), Some(load)) = (body_at(input), body_at(output)) else {
        return refuse(
            errors,
            "needs the input and the output to be the bodies of the train's two coordinates".into(),
        );
    };
    let reads = |i: usize, body: &str| model.sensors.get(i).is_some_and(|s| s.body.value == body);
    if model.sensors.len() != 2 || !reads(0, &load) || !reads(1, &motor) {
        return refuse(
            errors,
            format!(
                "reads two encoders: `sensors` lists the load's (`{load}`) first, then the \
                 motor's (`{motor}`)"
            ),
        );
    }
    // The known part at every point of the box, the link's compliance at the load over it.
    let (ga, gb) = if link.a == input {
        (&link.ga, &link.gb)
    } else {
        (&link.gb, &link.ga)
    };
    let quantities = [
        ("the motor's inertia", &train.inertia[input]),
        ("the motor's damping", &train.damping[input]),
        ("the load's inertia", &train.inertia[output]),
        ("the load's damping", &train.damping[output]),
        ("the link's lever on the motor", ga),
        ("the link's lever on the load", gb),
        ("the input's gain", &train.input_gain),
    ];
    let mut known = [0.0; 7];
    let mut compliance = (f64::INFINITY, f64::NEG_INFINITY);
    // The link's stiffness and damping at each point, for the loop in contact.
    let mut contacts = Vec::new();
    for point in points {
        let value = super::physical::value_at(model, point);
        for (i, (what, e)) in quantities.iter().enumerate() {
            let v = match e.eval(&value) {
                Ok(v) if v.is_finite() => v,
                _ => return refuse(errors, format!("cannot evaluate {what}, `{e}`")),
            };
            if point == &points[0] {
                known[i] = v;
            } else if v != known[i] {
                return refuse(
                    errors,
                    format!(
                        "feeds the known train forward: {what}, `{e}`, must be known, but it \
                         ranges over the box ({} to {v})",
                        short(known[i])
                    ),
                );
            }
        }
        let k = link.stiffness.eval(&value).unwrap_or(f64::NAN);
        let lever = known[5];
        let c = 1.0 / (k * lever * lever);
        if !(k > 0.0 && c.is_finite()) {
            return refuse(
                errors,
                format!(
                    "needs a stiff link: its stiffness `{}` is {k}",
                    link.stiffness
                ),
            );
        }
        compliance = (compliance.0.min(c), compliance.1.max(c));
        let damping = link.damping.eval(&value).unwrap_or(0.0);
        contacts.push((k, damping, point.clone()));
    }
    let [j1, b1, j2, b2, lever_motor, lever_load, input_gain] = known;
    if !(j1 > 0.0 && j2 > 0.0 && lever_motor > 0.0 && lever_load > 0.0 && input_gain != 0.0) {
        return refuse(
            errors,
            "needs positive inertias and levers and an input that acts".into(),
        );
    }
    let ts = spec.sample_time.value;
    let samples = (CROSSING_TIME / ts).round();
    if !(4.0..=1e6).contains(&samples) {
        return refuse(
            errors,
            format!(
                "crosses the gap in {CROSSING_TIME} s, which takes 4 samples or more; the sample \
                 time is {ts} s"
            ),
        );
    }
    let ratio = lever_load / lever_motor;
    let half_gap = width / lever_load;
    // The lowest locked-link frequency over the box: the stiffest compliance is the highest.
    let locked = (1.0 / compliance.1 * (1.0 / j2 + 1.0 / (j1 * ratio * ratio))).sqrt();
    let loop_bandwidth = LOOP_SHARE * locked;
    let coulomb = match &model.disturbance {
        Some(Disturbance::Torques(ts)) => ts
            .iter()
            .filter(|t| t.at.as_ref().is_none_or(|a| a.value == motor))
            .map(|t| t.torque.value)
            .sum(),
        _ => 0.0,
    };
    let motor_resolution = model.sensors[1].resolution();
    let load_resolution = model.sensors[0].resolution();
    if !(motor_resolution > 0.0 && load_resolution > 0.0) {
        return refuse(
            errors,
            "reads encoders (a step, or counts per revolution) on the motor and the load: their \
             steps set the filters' noise and the rest catch's distances"
                .into(),
        );
    }
    if b2.is_nan() || b2 <= 0.0 {
        return refuse(
            errors,
            "catches the load at rest by its coasting, which needs the load's viscous damping \
             (`damping` on the load's body)"
                .into(),
        );
    }
    if nf.order < 4 {
        return refuse(
            errors,
            format!(
                "chooses the flank from w .. w^(4), and this train's normal form has order {}",
                nf.order
            ),
        );
    }
    let Some((transition, input_col, gain)) = motor_filter(j1, b1, ts, motor_resolution) else {
        return refuse(
            errors,
            "cannot design the motor's filter: its Riccati equation did not converge".into(),
        );
    };
    let plan = GapPlan {
        motor_inertia: j1,
        motor_damping: b1,
        load_inertia: j2,
        load_damping: b2,
        input_gain,
        ratio,
        half_gap,
        compliance: (compliance.0 + compliance.1) / 2.0,
        compliance_span: (compliance.1 - compliance.0) / 2.0,
        coulomb,
        loop_bandwidth,
        crossing_samples: samples as u32,
        lookahead: CROSSING_TIME / 2.0,
        transition,
        input: input_col,
        gain,
        motor_resolution,
        load_resolution,
        sample_time: ts,
        free_decay: (-ts * b2 / j2).exp(),
        watch_samples: (catch::WATCH_TIME / ts).round(),
    };
    rationale.push(Choice::new(
        "gap plan",
        format!(
            "`{motor}` at N (w + sigma g + F c): N = {}, g = {} rad, c = {} rad/(N m) (+- {})",
            short(ratio),
            short(half_gap),
            short(plan.compliance),
            short(plan.compliance_span)
        ),
        format!(
            "controller.backlash: plan; F = {} w'' + {} w' the load's torque, sigma its flank \
             {} s ahead, a change of flank a quintic over {CROSSING_TIME} s; g the backlash \
             over the load's lever, c the link's compliance at the load, the middle of its range \
             over the box (docs/method.md 3.7)",
            short(j2),
            short(b2),
            short(plan.lookahead)
        ),
    ));
    rationale.push(Choice::new(
        "motor loop",
        format!("{} rad/s", short(loop_bandwidth)),
        format!(
            "a third of the train's lowest locked-link frequency over the box ({} rad/s): a PD \
             on the motor's filtered state with the feedforward of its inertia, damping, the \
             planned link torque and {} N m of Coulomb torque (the disturbance declared on \
             `{motor}`), the filter's drifting torque cancelled",
            short(locked),
            short(coulomb)
        ),
    ));
    rationale.push(Choice::new(
        "motor filter gain",
        format!(
            "({}, {}, {})",
            short(gain[0]),
            short(gain[1]),
            short(gain[2])
        ),
        format!(
            "the steady-state Kalman filter of `{motor}` alone (angle, velocity, a drifting \
             torque of intensity {DRIFT_INTENSITY} (N m)^2/s), its encoder's step^2 / 12 the \
             measurement noise, the planned link torque its known input"
        ),
    ));
    // The motor's loop with its filter on the train locked in contact, at every point: the filter
    // models the motor alone, and the link's torque is a disturbance it follows.
    let mut worst: Option<(f64, &BTreeMap<String, f64>)> = None;
    for (k, c, point) in &contacts {
        let r = locked_radius(&plan, (lever_motor, lever_load), (*k, *c));
        if worst.is_none_or(|(w, _)| r > w || r.is_nan()) {
            worst = Some((r, point));
        }
    }
    if let Some((r, point)) = worst {
        let place = if point.is_empty() {
            "at the nominal point".to_owned()
        } else {
            // The unknowns' values (the point holds every parameter).
            let at: Vec<String> = point
                .iter()
                .filter(|(p, _)| {
                    model
                        .parameters
                        .get(*p)
                        .is_some_and(|q| q.range().0 < q.range().1)
                })
                .map(|(p, v)| format!("{p} = {}", short(*v)))
                .collect();
            format!("at {}", at.join(", "))
        };
        if r.is_nan() || r >= 1.0 {
            return refuse(
                errors,
                format!(
                    "leaves the motor's loop unstable with the link in contact {place} (spectral \
                     radius {}): its filter models the motor alone, and the load reflected to \
                     the motor, J2 / N^2 = {}, is {} times the motor's inertia",
                    short(r),
                    short(j2 / (ratio * ratio)),
                    short(j2 / (ratio * ratio) / j1)
                ),
            );
        }
        rationale.push(Choice::new(
            "motor loop in contact",
            format!("spectral radius {}", short(r)),
            format!(
                "the loop with the motor's filter on the train locked in contact, at its worst \
                 point of the box ({place}); at or above 1 the plan is refused"
            ),
        ));
    }
    jitter_notes(
        model,
        spec,
        &plan,
        (lever_motor, lever_load),
        &contacts,
        (rationale, warnings),
    );
    Some(plan)
}

/// The plan's u jitter from the motor encoder's counts, free in the gap and pressed on a flank
/// over the box, as a line of the rationale, and a warning at the motor's sensor where it is
/// loud against the actuator's limit ([`super::jitter::LOUD`]).
fn jitter_notes(
    model: &Model,
    spec: &ControllerSpec,
    plan: &GapPlan,
    levers: (f64, f64),
    contacts: &[(f64, f64, BTreeMap<String, f64>)],
    (rationale, warnings): (&mut Vec<Choice>, &mut Vec<ModelError>),
) {
    use super::jitter::{self, Jitter};
    // The motor free in the gap, then pressed at each point of the box.
    let loops = |plan: &GapPlan| -> Vec<Option<Jitter>> {
        std::iter::once(motor_jitter(plan, None))
            .chain(
                contacts
                    .iter()
                    .map(|(k, c, _)| motor_jitter(plan, Some((levers, (*k, *c))))),
            )
            .collect()
    };
    // The loudest RMS of them, infinite where a loop is not stable.
    let loudest = |js: &[Option<Jitter>]| {
        js.iter()
            .map(|j| j.as_ref().map_or(f64::INFINITY, |j| j.rms))
            .fold(0.0, f64::max)
    };
    let all = loops(plan);
    let (free, pressed) = (&all[0], &all[1..]);
    let rms = |j: &Option<Jitter>| j.as_ref().map_or(f64::NAN, |j| j.rms);
    let top = loudest(&all);
    let kick = all
        .iter()
        .filter_map(|j| j.as_ref().map(|j| j.count_step))
        .fold(0.0, f64::max);
    let unit = "N m";
    let nominal = pressed.first().map_or(f64::NAN, rms);
    let over = pressed.iter().map(rms).fold(0.0, f64::max);
    rationale.push(Choice::new(
        "u jitter from the counts (gap plan)",
        format!(
            "RMS {} {unit} with the motor free in the gap, {} {unit} pressed on a flank at \
             nominal (up to {} over the box); a change of one count moves u by up to {} {unit}",
            super::physical::sig(rms(free)),
            super::physical::sig(nominal),
            super::physical::sig(over),
            super::physical::sig(kick)
        ),
        "the motor encoder's rounding as white noise of step^2 / 12 through the motor's loop \
         around rest (its filter, PD and cancellation of the drifting torque), the motor free \
         or the train locked in contact at each point of the box (docs/method.md 3.7)"
            .to_owned(),
    ));
    let limit = spec.actuator_limit.as_ref().map_or(0.0, |l| l.value);
    if limit > 0.0 && top > jitter::LOUD * limit {
        let loc = model.sensors.get(1).map_or(spec.loc, |s| s.body.loc);
        let bound = jitter::LOUD * limit;
        // A finer motor encoder: its filter, designed again, trusts it more and its gain
        // rises, so the jitter falls much less than the step.
        let bits_now = (std::f64::consts::TAU / plan.motor_resolution).log2();
        let finer = (bits_now.floor() as i32 + 1..=FINEST_BITS).find_map(|bits| {
            let q = std::f64::consts::TAU / 2f64.powi(bits);
            let (transition, input, gain) =
                motor_filter(plan.motor_inertia, plan.motor_damping, plan.sample_time, q)?;
            let finer = GapPlan {
                motor_resolution: q,
                transition,
                input,
                gain,
                ..plan.clone()
            };
            let rms = loudest(&loops(&finer));
            (rms <= bound).then_some((bits, rms))
        });
        let remedy = match finer {
            Some((bits, rms)) => format!(
                "a motor encoder of 2^{bits} counts per revolution brings it to {} {unit} (its \
                 filter then trusts it more: the jitter falls much less than the step)",
                super::physical::sig(rms)
            ),
            None => format!(
                "no motor encoder up to 2^{FINEST_BITS} counts per revolution brings it under {} \
                 % (its filter trusts a finer one more, and its gain rises)",
                super::physical::round3(100.0 * jitter::LOUD)
            ),
        };
        warnings.push(super::err(
            model,
            loc,
            "sensors",
            format!(
                "the gap plan's u jitters by up to {} {unit} RMS from the motor encoder's counts \
                 alone, {} % of the actuator's limit (peaks of several times that): {remedy}",
                super::physical::sig(top),
                super::physical::round3(100.0 * top / limit),
            ),
        ));
    }
}

/// The spectral radius of the motor's loop around rest (w = 0) on the train locked in contact:
/// the train's motor and load coupled by the link of stiffness `k` and damping `c` along the
/// line (levers `levers`), held over a sample, read by the motor's encoder, with the plan's
/// filter and PD.
fn locked_radius(plan: &GapPlan, levers: (f64, f64), link: (f64, f64)) -> f64 {
    let (closed, _) = motor_loop(plan, Some((levers, link)));
    closed
        .complex_eigenvalues()
        .iter()
        .map(|z| z.norm())
        .fold(0.0, f64::max)
}

/// u's jitter from the motor encoder's counts ([`super::jitter::forecast`]) in the motor's
/// loop around rest: the motor free in the gap (`contact` `None`), or the train locked in
/// contact (the levers, then the link's stiffness and damping along the line) as the design's
/// check in contact takes it. `None` where the loop is not stable.
pub fn motor_jitter(
    plan: &GapPlan,
    contact: Option<((f64, f64), (f64, f64))>,
) -> Option<super::jitter::Jitter> {
    let (closed, noise) = motor_loop(plan, contact);
    let u = closed.nrows() - 1;
    let step = plan.motor_resolution;
    super::jitter::forecast(&closed, &[(noise, step * step / 12.0)], u, plan.sample_time)
}

/// The sampled loop of the motor's filter and PD around rest (w = 0, no planned torque), as
/// s' = closed s + noise n with s = (the physical state, the filter's prior, the last u) and n
/// the motor reading's error: the motor alone (`contact` `None`), or the motor and the load
/// coupled by the link (levers, then stiffness and damping along the line) and held over a
/// sample.
fn motor_loop(
    plan: &GapPlan,
    contact: Option<((f64, f64), (f64, f64))>,
) -> (nalgebra::DMatrix<f64>, nalgebra::DVector<f64>) {
    use nalgebra::{DMatrix, DVector};
    let (j1, j2) = (plan.motor_inertia, plan.load_inertia);
    let (b1, b2) = (plan.motor_damping, plan.load_damping);
    // x = (th1, w1) or (th1, w1, th2, w2), then u: delta = ga th1 - gb th2.
    let p = if contact.is_some() { 4 } else { 2 };
    let mut m = DMatrix::<f64>::zeros(p + 1, p + 1);
    m[(0, 1)] = 1.0;
    m[(1, 1)] = -b1 / j1;
    m[(1, p)] = plan.input_gain / j1;
    if let Some(((ga, gb), (k, c))) = contact {
        m[(1, 0)] = -ga * k * ga / j1;
        m[(1, 1)] = (-b1 - ga * c * ga) / j1;
        m[(1, 2)] = ga * k * gb / j1;
        m[(1, 3)] = ga * c * gb / j1;
        m[(2, 3)] = 1.0;
        m[(3, 0)] = gb * k * ga / j2;
        m[(3, 1)] = gb * c * ga / j2;
        m[(3, 2)] = -gb * k * gb / j2;
        m[(3, 3)] = (-b2 - gb * c * gb) / j2;
    }
    let e = (m * plan.sample_time).exp();
    let phi = e.view((0, 0), (p, p)).into_owned();
    let gamma: DVector<f64> = e.view((0, p), (p, 1)).column(0).into_owned();
    let a = DMatrix::from_fn(3, 3, |i, j| plan.transition[i][j]);
    let b = DVector::from_fn(3, |i, _| plan.input[i]);
    let l = DVector::from_fn(3, |i, _| plan.gain[i]);
    let bw = plan.loop_bandwidth;
    // u = -K z (r = 0): the PD and the drifting torque's cancellation.
    let gain = DMatrix::from_row_slice(
        1,
        3,
        &[j1 * bw * bw, 2.0 * j1 * bw, 1.0].map(|v| v / plan.input_gain),
    );
    // The posterior z = M z- + N (x + n), the motor's angle read.
    let mut mm = DMatrix::<f64>::identity(3, 3);
    for i in 0..3 {
        mm[(i, 0)] -= l[i];
    }
    let mut nn = DMatrix::<f64>::zeros(3, p);
    for i in 0..3 {
        nn[(i, 0)] = l[i];
    }
    let kz = &gain * &mm; // u from z-
    let kx = &gain * &nn; // u from x
    let kn = &gain * &l; // u from n
    let closed_z = &a - &b * plan.input_gain * &gain;
    let dim = p + 4;
    let mut cl = DMatrix::<f64>::zeros(dim, dim);
    cl.view_mut((0, 0), (p, p))
        .copy_from(&(&phi - &gamma * &kx));
    cl.view_mut((0, p), (p, 3)).copy_from(&(-(&gamma * &kz)));
    cl.view_mut((p, 0), (3, p)).copy_from(&(&closed_z * &nn));
    cl.view_mut((p, p), (3, 3)).copy_from(&(&closed_z * &mm));
    cl.view_mut((dim - 1, 0), (1, p)).copy_from(&(-&kx));
    cl.view_mut((dim - 1, p), (1, 3)).copy_from(&(-&kz));
    let mut noise = DVector::<f64>::zeros(dim);
    noise.rows_mut(0, p).copy_from(&(-(&gamma * kn[(0, 0)])));
    noise.rows_mut(p, 3).copy_from(&(&closed_z * &l));
    noise[dim - 1] = -kn[(0, 0)];
    (cl, noise)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    #[test]
    fn quintic_ends_exactly() {
        assert_eq!(quintic(0.0), (0.0, 0.0, 0.0));
        assert_eq!(quintic(1.0), (1.0, 0.0, 0.0));
        let (p, dp, _) = quintic(0.5);
        assert_eq!(p, 0.5);
        assert_eq!(dp, 1.875);
    }

    #[test]
    fn motor_filter_is_the_motor_and_converges() {
        let (a, b, l) = motor_filter(2.5e-3, 1e-3, 1e-4, 4.79e-5).expect("converges");
        // The angle integrates the velocity; a torque drives the velocity by ts / J.
        assert!((a[0][1] - 1e-4).abs() < 1e-3 * 1e-4);
        assert!((b[1] - 1e-4 / 2.5e-3).abs() < 1e-6);
        assert_eq!(a[2], [0.0, 0.0, 1.0]);
        // The filter's error dynamics (A - A L C) are stable.
        let m = Matrix3::from_fn(|i, j| a[i][j]);
        let lc = Matrix3::from_fn(|i, j| if j == 0 { l[i] } else { 0.0 });
        let err = m * (Matrix3::identity() - lc);
        let radius = err
            .complex_eigenvalues()
            .iter()
            .map(|z| z.norm())
            .fold(0.0, f64::max);
        assert!(radius < 1.0, "{radius}");
        assert!(l.iter().all(|g| *g > 0.0), "{l:?}");
    }
}
