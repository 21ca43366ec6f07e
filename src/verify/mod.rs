//! Verification of generated controllers against the reference: record the reference
//! controller's closed-loop inputs, replay them into another controller, compare outputs.
//!
//! Deviations are measured per signal relative to the signal's largest magnitude over the run:
//! `max_k |a_k - b_k| / max_k |b_k|` (for the estimates, per estimate, then the largest), so
//! that zero crossings do not blow the measure up.

mod verdict;

pub use verdict::{RunResult, ScenarioVerdict, Verification, VerifyError, verify, verify_scenario};

use crate::core::control::{Design, ReferenceController};
use crate::core::scenario::Setup;
use crate::core::sim::{Controller, Trace};

/// The bound on the f64 replay deviation (the generated f64 code is bit-identical in practice).
pub const F64_TOLERANCE: f64 = 1e-12;

/// The bound on the f32 replay deviation of u relative to max |u|, for continuous switching
/// functions (saturation, tanh). Measured on the shipped models: at most 1.4e-3.
pub const F32_U_TOLERANCE: f64 = 1e-2;

/// The unit roundoff of f32, 2^-24.
pub const F32_UNIT_ROUNDOFF: f64 = 5.960_464_477_539_063e-8;

/// The largest ratio of the f32 replay's deviation in s to its rounding-error bound
/// ([`s_rounding_ratio`]) that passes: the bound is a worst case, so a correct f32 controller
/// stays below 1 (measured on the shipped models: at most 0.37).
pub const F32_S_TOLERANCE: f64 = 1.0;

/// The bound on the f32 replay deviation of each estimate relative to its max magnitude.
/// Measured: at most 3.9e-4 (vcm2012, 10^6 samples of integration).
pub const F32_ESTIMATE_TOLERANCE: f64 = 1e-2;

/// `x <= bound`, false for NaN.
fn within(x: f64, bound: f64) -> bool {
    x <= bound
}

/// The checks of an f64 replay: every deviation within [`F64_TOLERANCE`], identical fault
/// flags. Returns what failed.
pub fn check_f64(d: &Deviation) -> Vec<String> {
    let mut f = Vec::new();
    if !within(d.max(), F64_TOLERANCE) || d.fault_mismatches > 0 {
        f.push(format!(
            "C f64 replay deviates from the reference by {:.3e} (bound {F64_TOLERANCE:.0e}) with {} fault-flag mismatches",
            d.max(),
            d.fault_mismatches
        ));
    }
    f
}

/// How far an f32 replay's surface `got.s` is from the reference's, in units of the forward
/// rounding-error bound of computing s in f32.
///
/// s = (w_{n-1} - x_{n-1}) + sum_k a_k (w_k - x_k) depends only on the sample's inputs (with
/// `controller.zeros: compensate`, w_k is the series sum_j a_j w_(k+j) of them). In f32,
/// from inputs and coefficients rounded to f32, it differs from its exact value by at most
/// gamma_{n+4} sum_k c_k (|w_k| + |x_k|) with c = (a_1 .. a_{n-1}, 1) and
/// gamma_m = m u / (1 - m u), u = 2^-24 (per term: the two inputs, their difference, the
/// coefficient and the product; then at most n - 1 sums; a fused multiply-add only removes
/// roundings). The bound holds
/// sample by sample, whatever the controller's state, so a controller that tracks well (tiny s)
/// is judged on the same scale as one that does not: the scale of the inputs, not of s.
/// Returns the largest ratio over the samples with finite inputs (0 when there are none), and
/// `None` with an estimator: s then depends on the filters' state, not on the sample's inputs
/// alone, and this bound does not apply.
pub fn s_rounding_ratio(design: &Design, rec: &Recording, got: &Outputs) -> Option<f64> {
    let n = rec.n;
    if rec.nx != n {
        return None;
    }
    // With the zero compensation the law's reference is wz_i = sum_j a_j w_(i+j), itself
    // computed in f32 with at most n + 2 roundings: |w_i| becomes sum_j |a_j w_(i+j)| and the
    // roundings add up to 2 n + 6.
    let series = design.zero_filter.as_ref().map(|z| &z.series);
    let roundings = if series.is_some() { 2 * n + 6 } else { n + 4 };
    let m = roundings as f64 * F32_UNIT_ROUNDOFF;
    let gamma = m / (1.0 - m);
    let reference = |w: &[f64], i: usize| -> f64 {
        match series {
            Some(a) => (0..=n - i).map(|j| (a[j] * w[i + j]).abs()).sum(),
            None => w[i].abs(),
        }
    };
    let mut worst = 0.0f64;
    for k in 0..rec.len().min(got.len()) {
        let (w, x) = (rec.w(k), rec.x(k));
        if !w.iter().chain(x).all(|v| v.is_finite()) {
            continue;
        }
        let scale: f64 = (0..n)
            .map(|i| {
                let c = if i + 1 < n {
                    design.surface[i].abs()
                } else {
                    1.0
                };
                c * (reference(w, i) + x[i].abs())
            })
            .sum();
        let ds = (got.s[k] - rec.out.s[k]).abs();
        let ratio = if ds == 0.0 {
            0.0
        } else if ds.is_nan() {
            f64::INFINITY
        } else {
            ds / (gamma * scale).max(f64::MIN_POSITIVE)
        };
        worst = worst.max(ratio);
    }
    Some(worst)
}

/// The checks of an f32 replay `got` of the recording `rec`, `d` its deviation
/// ([`compare`]). s must stay within its rounding-error bound ([`s_rounding_ratio`],
/// [`F32_S_TOLERANCE`]), the estimates within [`F32_ESTIMATE_TOLERANCE`]; u within
/// [`F32_U_TOLERANCE`] unless the switching function is `sign`, whose u jumps by
/// 2 beta / theta_g wherever f32 rounding flips the sign of a tiny s (measured up to 0.18 of
/// max |u| on vcm2012; u is then reported, not checked). When the reference run diverged, the
/// comparison is reported only: the blow-up amplifies rounding.
pub fn check_f32(
    design: &Design,
    rec: &Recording,
    got: &Outputs,
    d: &Deviation,
    reference_diverged: bool,
    sensor: Option<&Deviation>,
) -> Vec<String> {
    let mut f = Vec::new();
    if reference_diverged {
        return f;
    }
    let sensor_note = |what: f64| {
        sensor.map_or(String::new(), |_| {
            format!(" or {SENSOR_NOISE_MARGIN} x what half a sensor step of error does, {what:.3e}")
        })
    };
    let u_bound = sensor.map_or(F32_U_TOLERANCE, |s| {
        (SENSOR_NOISE_MARGIN * s.u).max(F32_U_TOLERANCE)
    });
    let estimate_bound = sensor.map_or(F32_ESTIMATE_TOLERANCE, |s| {
        (SENSOR_NOISE_MARGIN * s.estimates).max(F32_ESTIMATE_TOLERANCE)
    });
    let ratio = s_rounding_ratio(design, rec, got);
    if let Some(ratio) = ratio.filter(|r| !within(*r, F32_S_TOLERANCE)) {
        f.push(format!(
            "C f32 replay deviates in s by {ratio:.3e} times its f32 rounding-error bound (bound {F32_S_TOLERANCE})"
        ));
    }
    if !within(d.estimates, estimate_bound) {
        f.push(format!(
            "C f32 replay deviates in the estimates by {:.3e} (bound {F32_ESTIMATE_TOLERANCE:.0e}{})",
            d.estimates,
            sensor_note(sensor.map_or(0.0, |s| s.estimates))
        ));
    }
    // A discontinuous switching function (no boundary layer) makes u jump where f32 rounding
    // flips the sign of a tiny s: u is then reported, not checked.
    if design.switching.needs_width() && !within(d.u, u_bound) {
        f.push(format!(
            "C f32 replay deviates in u by {:.3e} of max|u| (bound {F32_U_TOLERANCE:.0e}{}){}{}",
            d.u,
            sensor_note(sensor.map_or(0.0, |s| s.u)),
            modal_hint(design),
            frame_hint(design, rec)
        ));
    }
    f
}

/// Where the readings (or w) reach angles whose f32 steps are coarser than the K-filters'
/// rule allows ([`MIN_F32_STEPS_PER_COUNT`](crate::core::control::kfilter::MIN_F32_STEPS_PER_COUNT)
/// per sensor count), the hint that firmware keeps them small by moving their frame (empty
/// otherwise, and where the frame cannot move).
pub(crate) fn frame_hint(design: &Design, rec: &Recording) -> String {
    use crate::core::control::{EstimatorDesign, kfilter};
    let Some(EstimatorDesign::KFilter(kf)) = &design.estimator else {
        return String::new();
    };
    let angles = rec.x.iter().chain(rec.w.iter().step_by(rec.n + 1));
    let far = angles.fold(0.0_f64, |a, v| a.max(v.abs()));
    let step = kfilter::f32_step(far);
    if kf.resolution <= 0.0
        || kfilter::f32_resolves(kf.resolution, step)
        || design.rebase_refusal().is_some()
    {
        return String::new();
    }
    let unit = design.output_motion.position();
    format!(
        "; the readings reach {far:.3e} {unit}, where f32 steps are {step:.3e} {unit} ({:.3} \
         times the sensor's count): firmware that keeps them small by moving their frame (the \
         generated `{}_rebase`; `rebase_every` in a scenario) resolves them",
        step / kf.resolution,
        design.model
    )
}

/// With K-filters whose estimates adapt, the hint that holding them changes the filters'
/// realisation to one that f32 carries (empty otherwise).
fn modal_hint(design: &Design) -> &'static str {
    let kfilter = matches!(
        design.estimator,
        Some(crate::core::control::EstimatorDesign::KFilter(_))
    );
    if kfilter && design.held_filter().is_none() {
        "; the estimates adapt, so the K-filters run modal, their estimate a sum that cancels; \
         with `controller.adaptation.hold: true` they run as one filter of the estimate, which \
         f32 carries (docs/method.md 3.6)"
    } else {
        ""
    }
}

/// How far the reference controller's outputs move when each recorded reading is shifted by a
/// deterministic pseudo-random fraction in [-1/2, 1/2) of the sensor's step `q` (noise,
/// [`SENSOR_NOISE_RUNS`] realisations) or by a constant half step either way (an offset): the
/// scale of what the sensor's own quantisation does to u and the estimates. With an estimator, the f32
/// replay's filters accumulate their rounding over the run, and the fixed bounds of the
/// full-state law do not apply; the f32 code passes when its deviation is within this scale
/// (rounding below the sensor's resolution) or the fixed bound, whichever is larger. `None`
/// without an estimator (the measurement is then the exact state) or for an ideal sensor.
pub fn sensor_scale(design: &Design, rec: &Recording) -> Option<Deviation> {
    let q = match design.estimator.as_ref()? {
        crate::core::control::EstimatorDesign::KFilter(kf) => kf.resolution,
        crate::core::control::EstimatorDesign::Observer(_) => return None,
    };
    if q <= 0.0 || rec.nx != 1 {
        return None;
    }
    let mut worst = Deviation::default();
    // Noise realisations, then a constant offset of half a step either way: f32 rounding of
    // a position at rest is systematic, and the controller's disturbance estimate integrates
    // it as it integrates an encoder's offset.
    for run in 1..=SENSOR_NOISE_RUNS + 2 {
        let mut shifted = rec.clone();
        // A 64-bit linear congruential sequence (Knuth's MMIX constants), top 53 bits as
        // [0, 1).
        let mut state: u64 = 0x9e37_79b9_7f4a_7c15_u64.wrapping_mul(run);
        for x in &mut shifted.x {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            let unit = (state >> 11) as f64 / (1u64 << 53) as f64;
            *x += match run.saturating_sub(SENSOR_NOISE_RUNS) {
                0 => q * (unit - 0.5),
                1 => 0.5 * q,
                _ => -0.5 * q,
            };
        }
        let mut reference = ReferenceController::new(design.clone());
        let out = replay(&mut reference, &shifted, &|c: &ReferenceController| {
            c.faults()
        });
        let d = compare(&out, &rec.out);
        worst.u = worst.u.max(d.u);
        worst.s = worst.s.max(d.s);
        worst.estimates = worst.estimates.max(d.estimates);
    }
    Some(worst)
}

/// How many noise realisations [`sensor_scale`] takes the largest deviation of.
pub const SENSOR_NOISE_RUNS: u64 = 3;

/// The f32 replay of an estimator passes within this many times [`sensor_scale`]: the scale is
/// itself one sample of a spread (on two_wheel_encoder's backlash scenario, 0.075 to 0.142 in
/// the estimates over the three realisations, a factor 1.9).
pub const SENSOR_NOISE_MARGIN: f64 = 2.0;

/// Per-sample outputs of a controller.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Outputs {
    /// Number of estimates per sample.
    pub m: usize,
    /// u.
    pub u: Vec<f64>,
    /// The surface after each step.
    pub s: Vec<f64>,
    /// The estimates after each step, m per sample.
    pub estimates: Vec<f64>,
    /// The fault flags of each step.
    pub faults: Vec<u32>,
}

impl Outputs {
    /// Empty outputs for `cap` samples of `m` estimates.
    pub fn with_capacity(cap: usize, m: usize) -> Outputs {
        Outputs {
            m,
            u: Vec::with_capacity(cap),
            s: Vec::with_capacity(cap),
            estimates: Vec::with_capacity(cap * m),
            faults: Vec::with_capacity(cap),
        }
    }

    /// Appends one sample.
    pub fn push(&mut self, u: f64, s: f64, estimates: &[f64], faults: u32) {
        self.u.push(u);
        self.s.push(s);
        self.estimates.extend_from_slice(&estimates[..self.m]);
        self.faults.push(faults);
    }

    /// The number of samples.
    pub fn len(&self) -> usize {
        self.u.len()
    }

    /// `true` if there are none.
    pub fn is_empty(&self) -> bool {
        self.u.is_empty()
    }

    /// Keeps the first `k` samples.
    pub fn truncate(&mut self, k: usize) {
        self.u.truncate(k);
        self.s.truncate(k);
        self.estimates.truncate(k * self.m);
        self.faults.truncate(k);
    }
}

/// The reference controller's inputs and outputs at every sample of a closed-loop run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Recording {
    /// Order n.
    pub n: usize,
    /// The length of the measurement: n (the state), or 1 (a sensor reading, with an estimator).
    pub nx: usize,
    /// Number of estimates.
    pub m: usize,
    /// w, n+1 per sample.
    pub w: Vec<f64>,
    /// x, nx per sample.
    pub x: Vec<f64>,
    /// What the reference returned.
    pub out: Outputs,
    /// The frame shifts the simulated firmware made (`rebase_every`): before sample k, the
    /// readings' frame moved by these values (one per reading).
    pub rebases: Vec<(usize, Vec<f64>)>,
    /// Samples the reference ran, recorded or not (the recording keeps at most
    /// [`MAX_REPLAY_SAMPLES`]).
    pub total: usize,
}

/// The replay compares the generated code with the reference over at most this many samples
/// of a scenario (100 s at a 0.1 ms sample time, every shipped scenario whole; at most about
/// 170 MB of recording, for an order-8 train); the closed loop of the generated code is still
/// run and compared over the whole scenario. This bounds verification's memory however long a
/// scenario is.
pub const MAX_REPLAY_SAMPLES: usize = 1_000_000;

impl Recording {
    /// The number of samples.
    pub fn len(&self) -> usize {
        self.out.len()
    }

    /// `true` if there are none.
    pub fn is_empty(&self) -> bool {
        self.out.is_empty()
    }

    /// w of sample k.
    pub fn w(&self, k: usize) -> &[f64] {
        &self.w[k * (self.n + 1)..(k + 1) * (self.n + 1)]
    }

    /// x of sample k.
    pub fn x(&self, k: usize) -> &[f64] {
        &self.x[k * self.nx..(k + 1) * self.nx]
    }

    /// Keeps the first `k` samples.
    pub fn truncate(&mut self, k: usize) {
        let k = k.min(self.len());
        self.w.truncate(k * (self.n + 1));
        self.x.truncate(k * self.nx);
        self.out.truncate(k);
        self.rebases.retain(|(at, _)| *at < k);
    }

    /// Sample k's frame shift, one value per reading (zeros where the frame stays), when the
    /// recording has any; `None` when it has none.
    pub fn shift(&self, k: usize) -> Option<Vec<f64>> {
        if self.rebases.is_empty() {
            return None;
        }
        let at = self.rebases.partition_point(|(at, _)| *at < k);
        Some(match self.rebases.get(at) {
            Some((i, s)) if *i == k => s.clone(),
            _ => vec![0.0; self.nx],
        })
    }
}

/// The reference controller with a recording of everything it saw and returned.
#[derive(Debug)]
pub struct Recorder {
    inner: ReferenceController,
    /// The recording so far.
    pub rec: Recording,
}

impl Recorder {
    /// A recorder around the reference controller of `design`.
    pub fn new(design: Design) -> Recorder {
        let n = design.order;
        let nx = design.inputs();
        let m = design.estimates.len();
        Recorder {
            inner: ReferenceController::new(design),
            rec: Recording {
                n,
                nx,
                m,
                out: Outputs::with_capacity(0, m),
                ..Recording::default()
            },
        }
    }
}

impl Controller for Recorder {
    fn order(&self) -> usize {
        self.inner.order()
    }
    fn estimate_names(&self) -> Vec<String> {
        self.inner.estimate_names()
    }
    fn reset(&mut self) {
        self.inner.reset();
        let (n, nx, m) = (self.rec.n, self.rec.nx, self.rec.m);
        self.rec = Recording {
            n,
            nx,
            m,
            out: Outputs::with_capacity(0, m),
            ..Recording::default()
        };
    }
    fn step(&mut self, w: &[f64], x: &[f64]) -> f64 {
        let u = self.inner.step(w, x);
        self.rec.total += 1;
        if self.rec.len() < MAX_REPLAY_SAMPLES {
            let (n, nx) = (self.rec.n, self.rec.nx);
            self.rec.w.extend_from_slice(&w[..=n]);
            self.rec.x.extend_from_slice(&x[..nx]);
            self.rec.out.push(
                u,
                self.inner.surface(),
                self.inner.estimates(),
                self.inner.faults(),
            );
        }
        u
    }
    fn surface(&self) -> f64 {
        self.inner.surface()
    }
    fn estimates(&self) -> &[f64] {
        self.inner.estimates()
    }
    fn state_estimate(&self) -> Option<&[f64]> {
        self.inner.state_estimate()
    }
    fn rebase(&mut self, shift: &[f64]) -> Result<(), String> {
        self.inner.rebase(shift)?;
        if self.rec.len() < MAX_REPLAY_SAMPLES {
            self.rec.rebases.push((self.rec.len(), shift.to_vec()));
        }
        Ok(())
    }
}

/// Shortens a set-up to at most `max_samples` samples (for fast tests).
pub fn truncate(setup: &mut Setup, max_samples: usize) {
    let ts = setup.cfg.sample_time;
    let d = (max_samples as f64 * ts).max(ts);
    if d < setup.cfg.duration {
        setup.cfg.duration = d;
        setup.cfg.settle_time = 0.5 * d;
    }
}

/// Runs `setup` with the reference controller, recording every sample.
pub fn record(setup: &mut Setup) -> Result<(Recording, Trace), String> {
    let mut rec = Recorder::new(setup.design.clone());
    let samples = (setup.cfg.duration / setup.cfg.sample_time).round() as usize;
    let trace = setup.run(&mut rec, samples.div_ceil(2000).max(1))?;
    Ok((rec.rec, trace))
}

/// Replays the recorded inputs into `ctrl` (after a reset), with the recorded frame shifts
/// before their samples; `faults` reads the controller's fault flags after each step. A
/// controller that refuses a shift gets u = NaN on that sample (the comparison fails it).
pub fn replay<C: Controller + ?Sized>(
    ctrl: &mut C,
    rec: &Recording,
    faults: &dyn Fn(&C) -> u32,
) -> Outputs {
    ctrl.reset();
    let mut o = Outputs::with_capacity(rec.len(), rec.m);
    let mut rebases = rec.rebases.iter().peekable();
    for k in 0..rec.len() {
        let mut refused = false;
        while let Some((_, shift)) = rebases.next_if(|(at, _)| *at == k) {
            refused |= ctrl.rebase(shift).is_err();
        }
        let u = ctrl.step(rec.w(k), rec.x(k));
        let u = if refused { f64::NAN } else { u };
        o.push(u, ctrl.surface(), ctrl.estimates(), faults(ctrl));
    }
    o
}

/// How far one run's outputs are from the reference's.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Deviation {
    /// Samples compared.
    pub samples: usize,
    /// max |du| / max |u_ref|.
    pub u: f64,
    /// max |ds| / max |s_ref|.
    pub s: f64,
    /// The largest of max |d rho_j| / max |rho_j,ref| over the estimates.
    pub estimates: f64,
    /// Samples whose fault flags differ.
    pub fault_mismatches: usize,
    /// Samples where u, s or an estimate differ in any bit (+0 and -0 count as equal).
    pub bit_mismatches: usize,
    /// The first sample with a bit mismatch.
    pub first_mismatch: Option<usize>,
}

impl Deviation {
    /// The largest of the three relative deviations.
    pub fn max(&self) -> f64 {
        self.u.max(self.s).max(self.estimates)
    }
}

fn rel(a: &[f64], b: &[f64], stride: usize, col: usize) -> f64 {
    let mut scale = 0.0f64;
    let mut dev = 0.0f64;
    for (x, y) in a
        .iter()
        .skip(col)
        .step_by(stride)
        .zip(b.iter().skip(col).step_by(stride))
    {
        if y.is_finite() {
            scale = scale.max(y.abs());
        }
        let d = if x == y || (x.is_nan() && y.is_nan()) {
            0.0
        } else {
            (x - y).abs()
        };
        dev = dev.max(if d.is_nan() { f64::INFINITY } else { d });
    }
    if dev == 0.0 {
        0.0
    } else {
        dev / scale.max(f64::MIN_POSITIVE)
    }
}

/// Compares `a` with the reference outputs `r` (same length and m).
pub fn compare(a: &Outputs, r: &Outputs) -> Deviation {
    let k = a.len().min(r.len());
    let m = r.m;
    let same = |x: f64, y: f64| x == y || x.to_bits() == y.to_bits();
    let mut bit = 0;
    let mut first = None;
    let mut faults = 0;
    for i in 0..k {
        let ok = same(a.u[i], r.u[i])
            && same(a.s[i], r.s[i])
            && (0..m).all(|j| same(a.estimates[i * m + j], r.estimates[i * m + j]));
        if !ok {
            bit += 1;
            first.get_or_insert(i);
        }
        if a.faults[i] != r.faults[i] {
            faults += 1;
        }
    }
    let est = (0..m)
        .map(|j| rel(&a.estimates[..k * m], &r.estimates[..k * m], m, j))
        .fold(0.0, f64::max);
    Deviation {
        samples: k,
        u: rel(&a.u[..k], &r.u[..k], 1, 0),
        s: rel(&a.s[..k], &r.s[..k], 1, 0),
        estimates: est,
        fault_mismatches: faults,
        bit_mismatches: bit,
        first_mismatch: first,
    }
}
