//! The reference controller: the discrete-time semantics of [`super::Design`].

use super::{Design, EstimatorDesign, gap_plan, kfilter, zero_filter};
use crate::model::FaultOutput;
use crate::sim::Controller;

/// Fault flag: a measurement or reference value was NaN or infinite (u was 0, or the last good
/// u with `fault_output: hold`, and the estimates were left untouched).
pub const FAULT_NONFINITE_INPUT: u32 = 1;
/// Fault flag: the computed u or s was not finite (u as for [`FAULT_NONFINITE_INPUT`], nothing
/// updated).
pub const FAULT_NONFINITE_OUTPUT: u32 = 2;
/// Status flag: u was clamped to the actuator limit (the adaptation was frozen).
pub const FAULT_SATURATED: u32 = 4;
/// Fault flag: u has been clamped on more consecutive samples than
/// `controller.saturation_fault_after` allows (the actuator cannot follow the law).
pub const FAULT_SATURATED_LONG: u32 = 8;
/// Fault flag: an updated estimate was not finite (a finite but huge reading can overflow the
/// gradient); u was applied, the estimates were kept as they were.
pub const FAULT_NONFINITE_ESTIMATE: u32 = 16;
/// Fault flag: |s| has exceeded the boundary layer's width on more consecutive samples than
/// `controller.layer_fault_after` allows (the law no longer slides: a knock through a gap, an
/// overload, a train far outside its box).
pub const FAULT_OFF_LAYER_LONG: u32 = 32;

/// The reference implementation of a design, in f64.
///
/// ```
/// # let m = gearforge_core::model::load_str(include_str!("../../../models/vcm2012.yaml"), "vcm2012.yaml").unwrap();
/// # let d = gearforge_core::reduce::derive(&m).unwrap();
/// use gearforge_core::sim::Controller;
/// let design = gearforge_core::control::design(&m, &d.normal_form, None).unwrap();
/// let mut c = gearforge_core::control::ReferenceController::new(design);
/// let u = c.step(&[0.0, 0.1, 0.0, -0.001, 0.0], &[0.2, 0.0, 0.0, 0.0]);
/// assert!(u.is_finite());
/// ```
#[derive(Clone, Debug)]
pub struct ReferenceController {
    d: Design,
    rho: Vec<f64>,
    s: f64,
    u_last: f64,
    faults: u32,
    // Consecutive samples with u clamped (counted up to the limit + 1).
    saturated: u32,
    // Consecutive samples with |s| outside the layer (counted up to the limit + 1).
    off_layer: u32,
    // Scratch, so that a step does not allocate.
    phi: Vec<f64>,
    /// Scratch: the updated estimates before their commit.
    next: Vec<f64>,
    est: EstimatorState,
    // `controller.zeros: compensate`: the law's reference w / q(s).
    wz: Vec<f64>,
    // `controller.backlash: plan`: the plan's state.
    gap: Option<gap_plan::GapState>,
}

/// `u` clamped to the actuator limit `limits.0`, with the saturation flags raised and the count of
/// consecutive clamped samples kept (the long-saturation fault after `limits.1` of them);
/// whether it was clamped.
fn saturate(
    u: f64,
    limits: (Option<f64>, Option<u32>),
    saturated: &mut u32,
    faults: &mut u32,
) -> (f64, bool) {
    let Some(limit) = limits.0.filter(|l| u.abs() > *l) else {
        *saturated = 0;
        return (u, false);
    };
    *faults |= FAULT_SATURATED;
    if let Some(n) = limits.1 {
        if *saturated <= n {
            *saturated += 1;
        }
        if *saturated > n {
            *faults |= FAULT_SATURATED_LONG;
        }
    }
    (u.clamp(-limit, limit), true)
}

/// The estimator's state and scratch (empty without an estimator).
#[derive(Clone, Debug, Default)]
struct EstimatorState {
    // K-filters.
    filters: kfilter::FilterState,
    // Observer: whether it has seen a reading.
    started: bool,
    // The law's state estimate of the last step (n), and the disturbance estimate.
    x: Vec<f64>,
    disturbance: f64,
    // Observer: the predicted state for this sample.
    xh: Vec<f64>,
    // theta_f and theta_g at the current estimates.
    f: Vec<f64>,
    // The estimates before this step's update (observer).
    rho: Vec<f64>,
    // `controller.zeros: compensate`: the reading's filter 1 / q(s).
    reading: zero_filter::ReadingState,
}

impl ReferenceController {
    /// A controller at its initial state.
    pub fn new(mut d: Design) -> Self {
        // A held realisation the design no longer holds (its estimates moved since) is dropped:
        // the filters then run modal, affine in the estimates.
        if d.held_filter().is_none()
            && let Some(EstimatorDesign::KFilter(kf)) = d.estimator.as_mut()
        {
            kf.held = None;
        }
        let rho = d.estimates.iter().map(|e| e.initial).collect();
        let m = d.estimates.len();
        ReferenceController {
            rho,
            s: 0.0,
            u_last: 0.0,
            faults: 0,
            saturated: 0,
            off_layer: 0,
            est: EstimatorState::new(&d),
            phi: vec![0.0; m],
            next: vec![0.0; m],
            wz: vec![0.0; d.order + 1],
            gap: d.gap_plan.as_ref().map(gap_plan::GapState::new),
            d,
        }
    }

    /// The estimate of the disturbance (normal-form units, 0 for the observer) of the last
    /// step; `None` without an estimator. The state estimate is
    /// [`Controller::state_estimate`].
    pub fn disturbance_estimate(&self) -> Option<f64> {
        self.d.estimator.as_ref().map(|_| self.est.disturbance)
    }

    /// theta_f, theta_g at the current estimates (into the scratch `f`), in the generated
    /// code's order: the known part, then each estimate times its regressor entry, zeros
    /// skipped; theta_g projected like the law's denominator.
    fn coefficients(&mut self) -> f64 {
        let d = &self.d;
        for (i, t) in self.est.f.iter_mut().enumerate() {
            let terms = d
                .regressor
                .iter()
                .zip(&self.rho)
                .map(|(r, rho)| (r[i], *rho));
            *t = kfilter::chain_sum([(d.known_f[i], 1.0)].into_iter().chain(terms));
        }
        let terms = d
            .input_regressor
            .iter()
            .zip(&self.rho)
            .map(|(r, rho)| (*r, *rho));
        let g = kfilter::chain_sum([(d.known_g, 1.0)].into_iter().chain(terms));
        if d.projection {
            project(g, d.g_bounds.0, d.g_bounds.1)
        } else {
            g
        }
    }

    /// One step from the sensor reading `y` (and the second sensor's `y2`): the estimator,
    /// then the law at its estimate.
    fn step_output(&mut self, w: &[f64], y: f64, y2: Option<f64>) -> f64 {
        let n = self.d.order;
        self.faults = 0;
        if w.len() < n + 1
            || w[..=n]
                .iter()
                .chain([&y])
                .chain(&y2)
                .any(|v| !v.is_finite())
        {
            self.faults |= FAULT_NONFINITE_INPUT;
            return self.fault_u();
        }
        // The K-filter's estimate is evaluated at the current coefficients (the observer's
        // gain is fixed).
        let g = match self.d.estimator {
            Some(EstimatorDesign::KFilter(_)) => self.coefficients(),
            _ => 0.0,
        };
        let mut est = std::mem::take(&mut self.est);
        // With the zeros compensated, the estimator is fed the reduced output y / q(s).
        // (with the reading's increment, summed from the stages' increments)
        let (y, dy) = match &self.d.zero_filter {
            Some(z) if !z.reading.is_empty() => {
                let (y, dy) = z.read(&mut est.reading, y);
                (y, Some(dy))
            }
            _ => (y, None),
        };
        let d_hat = match self.d.estimator.as_ref() {
            Some(EstimatorDesign::KFilter(kf)) => {
                kf.advance(&mut est.filters, y, dy);
                if let Some(y2) = y2 {
                    kf.second_reading(&mut est.filters, y2);
                }
                kf.estimate(&mut est.filters, &est.f, g);
                kf.chain(&mut est.filters, &mut est.x)
            }
            Some(EstimatorDesign::Observer(o)) => {
                if !est.started {
                    est.xh[0] = y;
                    est.started = true;
                }
                let innovation = y - est.xh[0];
                for (i, xb) in est.x.iter_mut().enumerate() {
                    *xb = est.xh[i] + o.gain[i] * innovation;
                }
                0.0
            }
            None => 0.0,
        };
        est.disturbance = d_hat;
        // The observer's prediction uses the estimates this step's law used.
        let observing = matches!(self.d.estimator, Some(EstimatorDesign::Observer(_)));
        if observing {
            est.rho.clone_from(&self.rho);
        }
        let u = self.tracking_law(w, &est.x, Some(d_hat));
        // The filters take the applied u; the observer predicts the next sample.
        if let Some(EstimatorDesign::KFilter(kf)) = self.d.estimator.as_ref() {
            kf.applied(&mut est.filters, u);
        }
        if let Some(EstimatorDesign::Observer(o)) = self.d.estimator.as_ref() {
            let d = &self.d;
            for i in 0..n {
                let mut acc = o.gamma[i] * u;
                for (p, xj) in o.phi[i].iter().zip(&est.x) {
                    acc += p * xj;
                }
                if i == n - 1 {
                    // The adapted estimates' correction, to first order in T_s.
                    let mut corr = 0.0;
                    for (l, rho) in est.rho.iter().enumerate() {
                        let mut px = d.input_regressor[l] * u;
                        for (r, xi) in d.regressor[l].iter().zip(&est.x) {
                            px += r * xi;
                        }
                        corr += (rho - d.estimates[l].nominal) * px;
                    }
                    acc += d.sample_time * corr;
                }
                est.xh[i] = acc;
            }
        }
        self.est = est;
        u
    }

    /// The design it implements.
    pub fn design(&self) -> &Design {
        &self.d
    }

    /// u on a faulted sample: 0, or the last good u ([`FaultOutput`]).
    fn fault_u(&self) -> f64 {
        match self.d.fault_output {
            FaultOutput::Zero => 0.0,
            FaultOutput::Hold => self.u_last,
        }
    }

    /// Fault flags of the last step ([`FAULT_NONFINITE_INPUT`], ...).
    pub fn faults(&self) -> u32 {
        self.faults
    }

    /// Moves the frame of the readings between two steps: from the next step on, the reading
    /// `i` is given less `shift[i]`, and w less `shift[0]` (firmware that counts turns keeps the
    /// angles it hands over small, so that f32 resolves them). The stored angles move with
    /// them: the last reading and the reading filter's (less `shift[0]`), and a second
    /// encoder's offset (less `shift[1] - h_0 shift[0]`). Refused, with the reason, where
    /// [`Design::rebase_refusal`] says so, or for a shift that is not finite or not one value
    /// per reading.
    pub fn rebase(&mut self, shift: &[f64]) -> Result<(), String> {
        if let Some(why) = self.d.rebase_refusal() {
            return Err(format!(
                "model `{}` cannot move its readings' frame: {why}",
                self.d.model
            ));
        }
        let inputs = self.d.inputs();
        if shift.len() != inputs || shift.iter().any(|v| !v.is_finite()) {
            return Err(format!(
                "a frame shift takes {inputs} finite value(s), one per reading; got {shift:?}"
            ));
        }
        let d = shift[0];
        let est = &mut self.est;
        est.filters.y_prev -= d;
        est.reading.last -= d;
        if let Some(x) = est.x.first_mut() {
            *x -= d;
        }
        if matches!(self.d.estimator, Some(EstimatorDesign::Observer(_)))
            && let Some(x) = est.xh.first_mut()
        {
            *x -= d;
        }
        if let (Some(h0), [_, d2]) = (self.d.second_reading_map(), shift) {
            est.filters.y2_offset -= d2 - h0 * d;
        }
        Ok(())
    }
}

/// `v` clamped to [lo, hi], a NaN (which lies nowhere in the box) going to `lo`: the
/// projection of the estimates and of the theta_g denominator, so that no input sequence can
/// take them out of their boxes.
pub fn project(v: f64, lo: f64, hi: f64) -> f64 {
    if v.is_nan() || v < lo {
        lo
    } else if v > hi {
        hi
    } else {
        v
    }
}

impl Controller for ReferenceController {
    fn order(&self) -> usize {
        self.d.order
    }

    fn estimate_names(&self) -> Vec<String> {
        self.d.estimates.iter().map(|e| e.name.clone()).collect()
    }

    fn reset(&mut self) {
        for (r, e) in self.rho.iter_mut().zip(&self.d.estimates) {
            *r = e.initial;
        }
        self.s = 0.0;
        self.u_last = 0.0;
        self.faults = 0;
        self.saturated = 0;
        self.off_layer = 0;
        self.est = EstimatorState::new(&self.d);
        self.gap = self.d.gap_plan.as_ref().map(gap_plan::GapState::new);
    }

    /// `x` is the normal-form state, or with an estimator the sensor readings `[y]` (or
    /// `[y, y_2]` with a second sensor).
    fn step(&mut self, w: &[f64], x: &[f64]) -> f64 {
        let n = self.d.order;
        if self.d.gap_plan.is_some() {
            return self.gap_step(w, x);
        }
        if self.d.estimator.is_some() {
            return match x.get(..self.d.inputs()) {
                Some(&[y]) => self.step_output(w, y, None),
                Some(&[y, y2]) => self.step_output(w, y, Some(y2)),
                _ => {
                    self.faults = FAULT_NONFINITE_INPUT;
                    self.fault_u()
                }
            };
        }
        self.faults = 0;
        if w.len() < n + 1 || x.len() < n || w[..=n].iter().chain(&x[..n]).any(|v| !v.is_finite()) {
            self.faults |= FAULT_NONFINITE_INPUT;
            return self.fault_u();
        }
        self.tracking_law(w, x, None)
    }

    fn surface(&self) -> f64 {
        self.s
    }

    fn estimates(&self) -> &[f64] {
        &self.rho
    }

    fn state_estimate(&self) -> Option<&[f64]> {
        // The plan estimates the motor's state, not the law's.
        self.d
            .estimator
            .as_ref()
            .filter(|_| self.d.gap_plan.is_none())
            .map(|_| &self.est.x[..])
    }

    fn rebase(&mut self, shift: &[f64]) -> Result<(), String> {
        ReferenceController::rebase(self, shift)
    }
}

impl EstimatorState {
    fn new(d: &Design) -> Self {
        let n = d.order;
        let na = match &d.estimator {
            Some(EstimatorDesign::KFilter(k)) => k.order(),
            _ => 0,
        };
        EstimatorState {
            filters: kfilter::FilterState::new(na),
            x: vec![0.0; n],
            xh: vec![0.0; n],
            f: vec![0.0; n],
            rho: vec![0.0; d.estimates.len()],
            reading: zero_filter::ReadingState::new(d.zero_filter.as_ref().map_or(0, |z| {
                z.reading
                    .iter()
                    .map(zero_filter::ReadingStage::states)
                    .sum()
            })),
            ..Default::default()
        }
    }
}

impl ReferenceController {
    /// One step of the gap plan ([`gap_plan`]): `meas` the load's and the motor's readings.
    fn gap_step(&mut self, w: &[f64], meas: &[f64]) -> f64 {
        // The u of a faulted sample, read before the plan's state is borrowed.
        let fault_u = self.fault_u();
        let (Some(plan), Some(st)) = (self.d.gap_plan.as_ref(), self.gap.as_mut()) else {
            return self.fault_u();
        };
        self.faults = 0;
        let ok = w.len() >= 5 && meas.len() >= 2;
        if !ok || w[..5].iter().chain(&meas[..2]).any(|v| !v.is_finite()) {
            self.faults = FAULT_NONFINITE_INPUT;
            return self.fault_u();
        }
        plan.read(st, meas[0], meas[1]);
        let step = plan.law(st, w);
        let mut u = step.u;
        if !(u.is_finite() && step.error.is_finite()) {
            self.faults |= FAULT_NONFINITE_OUTPUT;
            // The motor's filter takes the u applied.
            plan.applied(st, fault_u, step.known);
            return fault_u;
        }
        let limits = (self.d.actuator_limit, self.d.saturation_fault_samples);
        (u, _) = saturate(u, limits, &mut self.saturated, &mut self.faults);
        plan.applied(st, u, step.known);
        self.s = step.error;
        self.u_last = u;
        u
    }

    /// The law of [`ReferenceController::law`] tracking w, or with the zeros compensated
    /// w / q(s) (`controller.zeros: compensate`).
    fn tracking_law(&mut self, w: &[f64], x: &[f64], d_hat: Option<f64>) -> f64 {
        let Some(f) = &self.d.zero_filter else {
            return self.law(w, x, d_hat);
        };
        let mut wz = std::mem::take(&mut self.wz);
        f.apply(&w[..=self.d.order], &mut wz);
        let u = self.law(&wz, x, d_hat);
        self.wz = wz;
        u
    }

    /// One step of the law at the state `x` (measured, or estimated: the inputs are checked by
    /// the caller), with `d_hat` the estimated disturbance (normal-form units) the law
    /// compensates.
    fn law(&mut self, w: &[f64], x: &[f64], d_hat: Option<f64>) -> f64 {
        let d = &self.d;
        let n = d.order;
        // Surface and the known part of the law.
        let mut s = w[n - 1] - x[n - 1];
        let mut v = w[n];
        for k in 0..n - 1 {
            let ek = w[k] - x[k];
            let ek1 = w[k + 1] - x[k + 1];
            s += d.surface[k] * ek;
            v += d.surface[k] * ek1;
        }
        v += d.beta * d.switching.eval(s, d.width);
        let mut num = match d_hat {
            Some(dh) => v - dh,
            None => v,
        };
        for (c, xi) in d.known_f.iter().zip(x) {
            num -= c * xi;
        }
        let mut den = d.known_g;
        for (j, rho) in self.rho.iter().enumerate() {
            let mut px = 0.0;
            for (r, xi) in d.regressor[j].iter().zip(x) {
                px += r * xi;
            }
            self.phi[j] = px;
            num -= rho * px;
            den += rho * d.input_regressor[j];
        }
        if d.projection {
            den = project(den, d.g_bounds.0, d.g_bounds.1);
        }
        let mut u = num / den;
        // An overflowed s (huge but finite inputs) would make the gradient NaN: a fault too.
        if !(u.is_finite() && s.is_finite()) {
            self.faults |= FAULT_NONFINITE_OUTPUT;
            return self.fault_u();
        }
        let frozen;
        let limits = (d.actuator_limit, d.saturation_fault_samples);
        (u, frozen) = saturate(u, limits, &mut self.saturated, &mut self.faults);
        if let Some(n) = d.layer_fault_samples {
            if s > d.width || s < -d.width {
                if self.off_layer <= n {
                    self.off_layer += 1;
                }
                if self.off_layer > n {
                    self.faults |= FAULT_OFF_LAYER_LONG;
                }
            } else {
                self.off_layer = 0;
            }
        }
        self.s = s;
        self.u_last = u;
        if !frozen {
            // rho_j -= Ts * sum_l Gamma_jl (Phi_l s + sigma (rho_l - nominal_l)), with
            // Phi_l = phi_l.x + gamma_l u; the gradient is formed in the scratch first.
            let m = self.rho.len();
            for l in 0..m {
                let regress = self.phi[l] + d.input_regressor[l] * u;
                self.phi[l] = regress * s + d.sigma * (self.rho[l] - d.estimates[l].nominal);
            }
            for j in 0..m {
                let mut acc = 0.0;
                for l in 0..m {
                    // A zero gain entry contributes nothing (as in generated code, which omits
                    // it): 0 * phi would be NaN when phi overflowed to infinity.
                    if d.gain[j][l] != 0.0 {
                        acc += d.gain[j][l] * self.phi[l];
                    }
                }
                let next = self.rho[j] - d.sample_time * acc;
                self.next[j] = if d.projection {
                    project(next, d.estimates[j].lo, d.estimates[j].hi)
                } else {
                    next
                };
            }
            // Committed only when all are finite: one non-finite update would otherwise
            // poison every later step.
            if self.next.iter().all(|r| r.is_finite()) {
                self.rho.copy_from_slice(&self.next);
            } else {
                self.faults |= FAULT_NONFINITE_ESTIMATE;
            }
        }
        u
    }
}
