//! The sampled-data loop: zero-order hold, RK4 between samples, traces and metrics.

use super::controller::Controller;
use super::error::{SimError, check_finite, check_nonneg, check_positive};
use super::noise::Noise;
use super::plant::Plant;
use super::reference::Reference;
use super::rk4::Rk4;
use crate::control::reference_filter::{ReferenceFilter, ReferenceFilterDesign};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::io;

/// A run stops as diverged when the tracking error |y - w| exceeds this bound (the error, not
/// y itself: a drive that tracks a multi-turn reference around 1e6 rad has not diverged).
pub const DIVERGENCE_BOUND: f64 = 1e6;

/// The largest number of samples (round(duration / sample_time)) and of integration substeps
/// per sample a run accepts.
pub const MAX_SAMPLES: usize = 1_000_000_000;

/// The largest number of integration steps of a run, samples x substeps: one RK4 step takes
/// tens of nanoseconds on a small train, so a run stays within minutes (each count alone is
/// bounded by [`MAX_SAMPLES`], their product was not: 1 sample of 1e9 substeps took 64 s).
pub const MAX_STEPS: f64 = 1.0e8;

/// The timing of a simulation run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimConfig {
    /// Simulated time; the run has round(duration / sample_time) samples.
    pub duration: f64,
    /// Controller sample time Ts (0 < Ts <= duration).
    pub sample_time: f64,
    /// Integration step; must divide `sample_time`: substeps = round(Ts / step), which must be
    /// an integer within 1e-9 relative. The RK4 step actually used is Ts / substeps.
    pub step: f64,
    /// Keep every k-th sample in the trace (k >= 1); the metrics use all samples.
    pub record_every: usize,
    /// Samples with t >= settle_time enter the `*_after_settle` metrics.
    pub settle_time: f64,
}

impl SimConfig {
    /// Validates the configuration and returns (number of samples, RK4 substeps per sample).
    ///
    /// ```
    /// use gearforge_core::sim::SimConfig;
    /// let cfg = SimConfig { duration: 70.0, sample_time: 1e-3, step: 2.5e-4, record_every: 10, settle_time: 10.0 };
    /// assert_eq!(cfg.validate().unwrap(), (70_000, 4));
    /// let bad = SimConfig { step: 3e-4, ..cfg };
    /// assert!(bad.validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<(usize, usize), SimError> {
        check_positive("duration", self.duration)?;
        check_positive("sample_time", self.sample_time)?;
        check_positive("step", self.step)?;
        check_nonneg("settle_time", self.settle_time)?;
        if self.sample_time > self.duration {
            return Err(SimError::invalid(
                "sample_time",
                format!(
                    "{:?} exceeds the duration {:?}",
                    self.sample_time, self.duration
                ),
            ));
        }
        if self.record_every == 0 {
            return Err(SimError::invalid("record_every", "must be at least 1"));
        }
        let ratio = self.sample_time / self.step;
        let substeps = ratio.round();
        if !ratio.is_finite() || substeps < 1.0 || (ratio - substeps).abs() > 1e-9 * substeps {
            return Err(SimError::StepNotDivisor {
                sample_time: self.sample_time,
                step: self.step,
            });
        }
        let samples = (self.duration / self.sample_time).round();
        for count in [samples, substeps] {
            if !count.is_finite() || count > MAX_SAMPLES as f64 {
                return Err(SimError::TooManySamples {
                    samples: count,
                    max: MAX_SAMPLES,
                });
            }
        }
        if samples * substeps > MAX_STEPS {
            return Err(SimError::TooManySteps {
                steps: samples * substeps,
                max: MAX_STEPS,
            });
        }
        Ok((samples as usize, substeps as usize))
    }
}

/// Summary statistics of a run, over ALL samples (not only the recorded ones).
///
/// Means and maxima over an empty set (no samples, or none after `settle_time`) are 0; the
/// ranges are then (0, 0).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Metrics {
    /// max |e| over all samples.
    pub max_abs_e: f64,
    /// sqrt(mean e^2) over all samples.
    pub rms_e: f64,
    /// max |e| over samples with t >= settle_time.
    pub max_abs_e_after_settle: f64,
    /// When max |e| after settling was first reached, s (0 without samples after settling).
    pub t_max_abs_e_after_settle: f64,
    /// max |e| over the last fifth of the samples after settling (at least the last sample):
    /// whether an error over the bound after settling is still there at the end or was a
    /// transient.
    pub max_abs_e_end: f64,
    /// sqrt(mean e^2) over samples with t >= settle_time.
    pub rms_e_after_settle: f64,
    /// max |u| over all samples.
    pub max_abs_u: f64,
    /// sqrt(mean u^2) over all samples.
    pub rms_u: f64,
    /// (min, max) of each estimate over all samples, in the order of the estimate names.
    pub estimate_ranges: Vec<(f64, f64)>,
    /// The number of samples run (fewer than planned if the run diverged).
    pub samples: usize,
    /// The number of samples with t >= settle_time.
    pub samples_after_settle: usize,
    /// max |w| over all samples (the reference's peak magnitude).
    pub max_abs_w: f64,
    /// max |w - w(0)| over all samples: how far the reference moves from where it starts (the
    /// scale of the default tracking bound, which a reference offset by many turns leaves
    /// unchanged).
    pub w_excursion: f64,
    /// |e| at the first sample.
    pub initial_abs_e: f64,
    /// (min, max) of u over samples with t >= settle_time: what the actuator still works
    /// after settling (a limit cycle through a gap shows here when |e| is small).
    pub u_range_after_settle: (f64, f64),
}

/// The recorded result of a run: one entry per recorded sample (every `record_every`-th,
/// starting with the first), plus the metrics over all samples.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Trace {
    /// Names of the controller's estimates (the columns of `estimates`).
    pub estimate_names: Vec<String>,
    /// Sample times k Ts.
    pub t: Vec<f64>,
    /// The reference w(t).
    pub w: Vec<f64>,
    /// The true (noise-free) plant output y.
    pub y: Vec<f64>,
    /// The tracking error e = w - y (true output).
    pub e: Vec<f64>,
    /// The controller's sliding surface s.
    pub s: Vec<f64>,
    /// The input u held over the following sample interval.
    pub u: Vec<f64>,
    /// One column per estimate, the values after each recorded step.
    pub estimates: Vec<Vec<f64>>,
    /// With a sensor and an estimator: n columns, the estimator's error xhat_i - x_i against
    /// the plant's true (noise-free) normal-form state; empty otherwise.
    pub state_error: Vec<Vec<f64>>,
    /// The metrics over all samples.
    pub metrics: Metrics,
    /// `Some(t)` if the run stopped because the state or u became non-finite or |y - w| exceeded
    /// [`DIVERGENCE_BOUND`]; t is the sample time at which it was detected.
    pub diverged_at: Option<f64>,
}

impl Trace {
    /// The number of recorded samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// `true` if no sample was recorded.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Writes the recorded samples as CSV: header `t,w,y,e,s,u,hat_<name>...` (then
    /// `xerr_0 .. xerr_(n-1)`, the estimator's error, when recorded), one line per sample, floats printed with `{:?}` (shortest round-trip form; NaN and infinities as
    /// `NaN`, `inf`, `-inf`), LF endings. The output depends only on the data. Pass a buffered
    /// writer for large traces.
    ///
    /// ```
    /// use gearforge_core::sim::{Metrics, Trace};
    /// let trace = Trace {
    ///     estimate_names: vec!["g".into()],
    ///     t: vec![0.0], w: vec![1.0], y: vec![0.5], e: vec![0.5], s: vec![-0.25], u: vec![2.0],
    ///     estimates: vec![vec![1.0]], state_error: vec![], metrics: Metrics::default(),
    ///     diverged_at: None,
    /// };
    /// let mut out = Vec::new();
    /// trace.write_csv(&mut out).unwrap();
    /// assert_eq!(String::from_utf8(out).unwrap(), "t,w,y,e,s,u,hat_g\n0.0,1.0,0.5,0.5,-0.25,2.0,1.0\n");
    /// ```
    pub fn write_csv(&self, w: &mut impl io::Write) -> io::Result<()> {
        w.write_all(b"t,w,y,e,s,u")?;
        for name in &self.estimate_names {
            write!(w, ",hat_{name}")?;
        }
        for i in 0..self.state_error.len() {
            write!(w, ",xerr_{i}")?;
        }
        w.write_all(b"\n")?;
        let cols = [&self.w, &self.y, &self.e, &self.s, &self.u];
        for (i, t) in self.t.iter().enumerate() {
            write!(w, "{t:?}")?;
            let columns = cols.iter().copied().chain(&self.estimates);
            for col in columns.chain(&self.state_error) {
                match col.get(i) {
                    Some(v) => write!(w, ",{v:?}")?,
                    None => w.write_all(b",")?,
                }
            }
            w.write_all(b"\n")?;
        }
        Ok(())
    }
}

/// Running sums for the metrics.
struct Accumulator {
    settle_time: f64,
    samples: usize,
    samples_after: usize,
    max_e: f64,
    sum_e2: f64,
    max_e_after: f64,
    t_max_e_after: f64,
    end_from: usize,
    max_e_end: f64,
    sum_e2_after: f64,
    max_u: f64,
    sum_u2: f64,
    ranges: Vec<(f64, f64)>,
    max_w: f64,
    w_start: f64,
    max_w_excursion: f64,
    initial_e: f64,
    u_lo_after: f64,
    u_hi_after: f64,
}

impl Accumulator {
    /// `end_from`: the index of the first sample of the end window ([`end_window`]).
    fn new(settle_time: f64, end_from: usize, estimates: usize) -> Self {
        Accumulator {
            settle_time,
            samples: 0,
            samples_after: 0,
            max_e: 0.0,
            sum_e2: 0.0,
            max_e_after: 0.0,
            t_max_e_after: 0.0,
            end_from,
            max_e_end: 0.0,
            sum_e2_after: 0.0,
            max_u: 0.0,
            sum_u2: 0.0,
            ranges: vec![(f64::INFINITY, f64::NEG_INFINITY); estimates],
            max_w: 0.0,
            w_start: 0.0,
            max_w_excursion: 0.0,
            initial_e: 0.0,
            u_lo_after: f64::INFINITY,
            u_hi_after: f64::NEG_INFINITY,
        }
    }

    #[inline]
    fn add(&mut self, t: f64, w: f64, e: f64, u: f64, estimates: &[f64]) {
        if self.samples == 0 {
            self.initial_e = e.abs();
            self.w_start = w;
        }
        self.samples += 1;
        self.max_w = self.max_w.max(w.abs());
        self.max_w_excursion = self.max_w_excursion.max((w - self.w_start).abs());
        self.max_e = self.max_e.max(e.abs());
        self.sum_e2 += e * e;
        if t >= self.settle_time {
            self.samples_after += 1;
            if e.abs() > self.max_e_after {
                self.t_max_e_after = t;
            }
            self.max_e_after = self.max_e_after.max(e.abs());
            self.sum_e2_after += e * e;
            if self.samples > self.end_from {
                self.max_e_end = self.max_e_end.max(e.abs());
            }
        }
        self.max_u = self.max_u.max(u.abs());
        self.sum_u2 += u * u;
        if t >= self.settle_time {
            self.u_lo_after = self.u_lo_after.min(u);
            self.u_hi_after = self.u_hi_after.max(u);
        }
        for (r, v) in self.ranges.iter_mut().zip(estimates) {
            r.0 = r.0.min(*v);
            r.1 = r.1.max(*v);
        }
    }

    fn finish(self) -> Metrics {
        let rms = |sum: f64, n: usize| if n == 0 { 0.0 } else { (sum / n as f64).sqrt() };
        let empty = self.samples == 0;
        Metrics {
            max_abs_e: self.max_e,
            rms_e: rms(self.sum_e2, self.samples),
            max_abs_e_after_settle: self.max_e_after,
            t_max_abs_e_after_settle: self.t_max_e_after,
            max_abs_e_end: self.max_e_end,
            rms_e_after_settle: rms(self.sum_e2_after, self.samples_after),
            max_abs_u: self.max_u,
            rms_u: rms(self.sum_u2, self.samples),
            estimate_ranges: self
                .ranges
                .into_iter()
                .map(|r| if empty { (0.0, 0.0) } else { r })
                .collect(),
            samples: self.samples,
            samples_after_settle: self.samples_after,
            max_abs_w: self.max_w,
            w_excursion: self.max_w_excursion,
            initial_abs_e: self.initial_e,
            u_range_after_settle: if self.samples_after == 0 {
                (0.0, 0.0)
            } else {
                (self.u_lo_after, self.u_hi_after)
            },
        }
    }
}

/// The index of the first sample of the end window of a run of `samples` samples every `ts`:
/// the last fifth (rounded up, at least one) of those at t = k ts >= `settle_time`.
fn end_window(samples: usize, ts: f64, settle_time: f64) -> usize {
    // The first k with k ts >= settle_time, as the loop computes t.
    let mut settled = ((settle_time / ts).ceil().max(0.0) as usize).min(samples);
    while settled > 0 && (settled - 1) as f64 * ts >= settle_time {
        settled -= 1;
    }
    while settled < samples && (settled as f64 * ts) < settle_time {
        settled += 1;
    }
    let after = samples - settled;
    samples - after.div_ceil(5).max(1).min(after)
}

/// `true` if every entry is finite and |y - w| <= [`DIVERGENCE_BOUND`].
fn healthy(x: &[f64], y: f64, w: f64) -> bool {
    x.iter().all(|v| v.is_finite()) && (y - w).abs() <= DIVERGENCE_BOUND
}

/// A closed-loop simulation run, built by value: a plant, a reference and a timing, then
/// optionally an initial state and seeded noise on the disturbance, on the measurement and on
/// the sample time; [`run`](Simulation::run) runs a controller and returns the [`Trace`].
///
/// [`run`](Simulation::run) [`reset`](Controller::reset)s the controller first. Then per sample
/// k = 0..N-1, N = round(duration / Ts), t = k Ts:
/// 1. measure x = `plant.normal_state(t, state)` and add one measurement noise draw to each
///    entry (in order);
/// 2. w = `reference.eval(t)` with n+1 entries (with a [reference
///    filter](Simulation::reference_filter): the filter's output, then it takes the set-point
///    `reference.eval(k Ts)[0]`, by the sample count even under jitter);
/// 3. u = `ctrl.step(w, x)`;
/// 4. record t, w, y (true output), e = w - y, s = `ctrl.surface()`, u, `ctrl.estimates()`
///    (metrics for every sample, the trace every `record_every`-th);
/// 5. draw d from the disturbance noise (0 without), hold u and d, and take Ts/step RK4 steps.
///
/// The run stops early, with [`Trace::diverged_at`] set (not an error), when at a sample time
/// the state is non-finite or |y - w| > [`DIVERGENCE_BOUND`], or u is non-finite; the final state
/// at t = N Ts is checked too. The loop does not allocate except to grow the trace.
///
/// ```
/// use gearforge_core::sim::{Coef, LinearStateFeedback, NormalFormPlant, SimConfig, Simulation, Sine};
/// // x' = u, u = -5 x: x_{k+1} = (1 - 5 Ts) x_k exactly
/// let plant = NormalFormPlant::new(vec![Coef::Const(0.0)], Coef::Const(1.0)).unwrap();
/// let mut ctrl = LinearStateFeedback::new(vec![5.0], 0.0).unwrap();
/// let zero = Sine { amplitude: 0.0, frequency: 0.0 };
/// let cfg = SimConfig { duration: 1.0, sample_time: 0.1, step: 0.05, record_every: 1, settle_time: 0.0 };
/// let trace = Simulation::new(&plant, &zero, &cfg)
///     .initial_state(&[1.0])
///     .run(&mut ctrl)
///     .unwrap();
/// assert_eq!(&trace.y[..3], &[1.0, 0.5, 0.25]);
/// ```
#[must_use = "a simulation does nothing until it is run"]
pub struct Simulation<'a, P: Plant + ?Sized, R: Reference + ?Sized> {
    plant: &'a P,
    reference: &'a R,
    cfg: &'a SimConfig,
    x0: Option<&'a [f64]>,
    disturbance: Option<&'a mut Noise>,
    measurement: Option<&'a mut Noise>,
    jitter: Option<&'a mut Noise>,
    sensor: Option<(f64, u32)>,
    second_sensor: Option<f64>,
    reference_filter: Option<&'a ReferenceFilterDesign>,
    origin: Option<f64>,
}

impl<P: Plant + ?Sized, R: Reference + ?Sized> fmt::Debug for Simulation<'_, P, R> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Simulation")
            .field("cfg", self.cfg)
            .field("x0", &self.x0)
            .field("disturbance", &self.disturbance)
            .field("measurement", &self.measurement)
            .field("jitter", &self.jitter)
            .field("sensor", &self.sensor)
            .field("second_sensor", &self.second_sensor)
            .field("reference_filter", &self.reference_filter)
            .field("origin", &self.origin)
            .finish_non_exhaustive()
    }
}

impl<'a, P: Plant + ?Sized, R: Reference + ?Sized> Simulation<'a, P, R> {
    /// A run of `plant` following `reference` with the timing `cfg`, from the zero state,
    /// without noise.
    ///
    /// ```
    /// use gearforge_core::sim::{Coef, LinearStateFeedback, NormalFormPlant, SimConfig, Simulation, Sine};
    /// // x' = u with u = -2 x + 2 w, tracking w = sin(t).
    /// let plant = NormalFormPlant::new(vec![Coef::Const(0.0)], Coef::Const(1.0)).unwrap();
    /// let mut ctrl = LinearStateFeedback::new(vec![2.0], 2.0).unwrap();
    /// let reference = Sine { amplitude: 1.0, frequency: 1.0 };
    /// let cfg = SimConfig { duration: 10.0, sample_time: 0.01, step: 0.005, record_every: 10, settle_time: 5.0 };
    /// let trace = Simulation::new(&plant, &reference, &cfg).run(&mut ctrl).unwrap();
    /// assert_eq!(trace.metrics.samples, 1000);
    /// assert_eq!(trace.y[0], 0.0);
    /// ```
    pub fn new(plant: &'a P, reference: &'a R, cfg: &'a SimConfig) -> Self {
        Simulation {
            plant,
            reference,
            cfg,
            x0: None,
            disturbance: None,
            measurement: None,
            jitter: None,
            sensor: None,
            second_sensor: None,
            reference_filter: None,
            origin: None,
        }
    }

    /// With [`sensor`](Simulation::sensor): the readings and w are handed over relative to an
    /// origin, one per reading, as firmware that counts whole turns does to keep the angles
    /// small: when a reading is more than `every` rad from its origin, the origin moves by the
    /// nearest whole multiple of `every` towards it and the controller is told
    /// ([`Controller::rebase`], before the step that first sees the new frame; a controller
    /// that refuses is an error of the run). The trace's w, y and e stay absolute, and so does
    /// the estimator's error. `None`: the absolute angles.
    pub fn origin(mut self, every: Option<f64>) -> Self {
        self.origin = every;
        self
    }

    /// The reference's value is a set-point r(t), and the controller is given w .. w^(n) from
    /// `filter`, as the generated reference filter gives them: per sample, w is the filter's
    /// output, then the filter takes r(t) (held until the next sample). The reference then
    /// needs to supply only w (one entry). `None`: the reference's own derivatives.
    ///
    /// ```
    /// use gearforge_core::control::reference_filter::design;
    /// use gearforge_core::sim::{Coef, LinearStateFeedback, NormalFormPlant, SimConfig, Simulation, Sine};
    /// let plant = NormalFormPlant::new(vec![Coef::Const(0.0)], Coef::Const(1.0)).unwrap();
    /// let one = Sine { amplitude: 1.0, frequency: 0.0 }; // r = 0: sin 0
    /// let cfg = SimConfig { duration: 1.0, sample_time: 0.01, step: 0.01, record_every: 1, settle_time: 0.0 };
    /// let filter = design(1, 10.0, 0.01).unwrap();
    /// let mut ctrl = LinearStateFeedback::new(vec![5.0], 0.0).unwrap();
    /// let trace = Simulation::new(&plant, &one, &cfg).reference_filter(Some(&filter)).run(&mut ctrl).unwrap();
    /// assert!(trace.w.iter().all(|w| *w == 0.0));
    /// ```
    pub fn reference_filter(mut self, filter: Option<&'a ReferenceFilterDesign>) -> Self {
        self.reference_filter = filter;
        self
    }

    /// The controller sees one angle sensor on the output instead of the state: y plus the
    /// measurement noise, quantised to `resolution` rad (an encoder; 0: an ideal angle), read
    /// `delay` samples late (the first reading until there is an older one), as the one-entry
    /// measurement `[y_measured]`.
    pub fn sensor(mut self, sensor: Option<(f64, u32)>) -> Self {
        self.sensor = sensor;
        self
    }

    /// With [`sensor`](Simulation::sensor), a second one: the plant's
    /// [`second_reading`](Plant::second_reading) (another body's angle) quantised to
    /// `resolution` rad (0: ideal), without noise, read as late as the first, as the second
    /// entry of the measurement `[y_measured, y2_measured]`.
    pub fn second_sensor(mut self, resolution: Option<f64>) -> Self {
        self.second_sensor = resolution;
        self
    }

    /// Starts from `x0` (`plant.dim()` finite entries, checked by [`run`](Simulation::run))
    /// instead of the zero state.
    ///
    /// ```
    /// use gearforge_core::sim::{Coef, LinearStateFeedback, NormalFormPlant, SimConfig, Simulation, Sine};
    /// let plant = NormalFormPlant::new(vec![Coef::Const(0.0)], Coef::Const(1.0)).unwrap();
    /// let zero = Sine { amplitude: 0.0, frequency: 0.0 };
    /// let cfg = SimConfig { duration: 1.0, sample_time: 0.1, step: 0.1, record_every: 1, settle_time: 0.0 };
    /// let mut hold = LinearStateFeedback::new(vec![0.0], 0.0).unwrap();
    /// let trace = Simulation::new(&plant, &zero, &cfg).initial_state(&[2.0]).run(&mut hold).unwrap();
    /// assert!(trace.y.iter().all(|&y| y == 2.0));
    /// // The wrong length is an error of the run.
    /// assert!(Simulation::new(&plant, &zero, &cfg).initial_state(&[1.0, 2.0]).run(&mut hold).is_err());
    /// ```
    pub fn initial_state(mut self, x0: &'a [f64]) -> Self {
        self.x0 = Some(x0);
        self
    }

    /// Draws the lumped disturbance d, held over each sample interval, from `noise` (one draw
    /// per sample); `None` keeps d = 0. The generator is not reset: pass a fresh or
    /// [`reset`](Noise::reset) one for a reproducible run.
    ///
    /// ```
    /// use gearforge_core::sim::{Coef, LinearStateFeedback, Noise, NormalFormPlant, SimConfig, Simulation, Sine};
    /// let plant = NormalFormPlant::new(vec![Coef::Const(0.0)], Coef::Const(1.0)).unwrap();
    /// let zero = Sine { amplitude: 0.0, frequency: 0.0 };
    /// let cfg = SimConfig { duration: 1.0, sample_time: 0.1, step: 0.1, record_every: 1, settle_time: 0.0 };
    /// let mut open = LinearStateFeedback::new(vec![0.0], 0.0).unwrap();
    /// let mut d = Noise::new(7, 0.5).unwrap();
    /// let trace = Simulation::new(&plant, &zero, &cfg).disturbance(&mut d).run(&mut open).unwrap();
    /// // x' = d: the state integrates the held draws.
    /// let mut again = Noise::new(7, 0.5).unwrap();
    /// assert!((trace.y[1] - 0.1 * again.sample()).abs() < 1e-15);
    /// ```
    pub fn disturbance(mut self, noise: impl Into<Option<&'a mut Noise>>) -> Self {
        self.disturbance = noise.into();
        self
    }

    /// Adds one draw of `noise` to each measured normal-form state, every sample (the trace's y
    /// stays the true output); `None` measures exactly. The generator is not reset.
    ///
    /// ```
    /// use gearforge_core::sim::{Coef, LinearStateFeedback, Noise, NormalFormPlant, SimConfig, Simulation, Sine};
    /// let plant = NormalFormPlant::new(vec![Coef::Const(0.0)], Coef::Const(1.0)).unwrap();
    /// let zero = Sine { amplitude: 0.0, frequency: 0.0 };
    /// let cfg = SimConfig { duration: 1.0, sample_time: 0.1, step: 0.1, record_every: 1, settle_time: 0.0 };
    /// let mut ctrl = LinearStateFeedback::new(vec![1.0], 0.0).unwrap();
    /// let mut n = Noise::new(3, 0.01).unwrap();
    /// let trace = Simulation::new(&plant, &zero, &cfg).measurement(&mut n).run(&mut ctrl).unwrap();
    /// // u = -x_measured: the controller sees only the noise.
    /// let mut again = Noise::new(3, 0.01).unwrap();
    /// assert_eq!(trace.u[0], -again.sample());
    /// assert_eq!(trace.y[0], 0.0);
    /// ```
    pub fn measurement(mut self, noise: impl Into<Option<&'a mut Noise>>) -> Self {
        self.measurement = noise.into();
        self
    }

    /// Sample-time jitter: the k-th sample interval lasts `Ts (1 + j_k)` with `j_k` drawn from
    /// `noise` (a fraction of the sample time, clamped to [-0.99, 0.99]), while the controller
    /// still assumes `Ts`; the trace's t are the jittered sample times. `None` keeps the
    /// nominal grid k Ts. Used for the timing-fault scenarios.
    ///
    /// ```
    /// use gearforge_core::sim::{Coef, LinearStateFeedback, Noise, NormalFormPlant, SimConfig, Simulation, Sine};
    /// let plant = NormalFormPlant::new(vec![Coef::Const(0.0)], Coef::Const(1.0)).unwrap();
    /// let zero = Sine { amplitude: 0.0, frequency: 0.0 };
    /// let cfg = SimConfig { duration: 1.0, sample_time: 0.1, step: 0.1, record_every: 1, settle_time: 0.0 };
    /// let mut ctrl = LinearStateFeedback::new(vec![1.0], 0.0).unwrap();
    /// let mut j = Noise::new(5, 0.2).unwrap();
    /// let trace = Simulation::new(&plant, &zero, &cfg).jitter(&mut j).run(&mut ctrl).unwrap();
    /// let mut again = Noise::new(5, 0.2).unwrap();
    /// assert_eq!(trace.t[1], 0.1 * (1.0 + again.sample()));
    /// ```
    pub fn jitter(mut self, noise: impl Into<Option<&'a mut Noise>>) -> Self {
        self.jitter = noise.into();
        self
    }

    /// Runs `ctrl` in closed loop and returns the trace (see [`Simulation`] for the loop).
    ///
    /// Errors: an invalid configuration (see [`SimConfig::validate`]), a controller order
    /// different from the plant order, an initial state not of length `plant.dim()` or not
    /// finite, a reference that cannot supply n+1 entries, or a controller whose estimates do
    /// not match its names.
    ///
    /// ```
    /// use gearforge_core::sim::{Coef, LinearStateFeedback, NormalFormPlant, SimConfig, SimError, Simulation, Sine};
    /// let plant = NormalFormPlant::new(vec![Coef::Const(0.0), Coef::Const(0.0)], Coef::Const(1.0)).unwrap();
    /// let zero = Sine { amplitude: 0.0, frequency: 0.0 };
    /// let cfg = SimConfig { duration: 1.0, sample_time: 0.1, step: 0.1, record_every: 1, settle_time: 0.0 };
    /// let mut first_order = LinearStateFeedback::new(vec![1.0], 0.0).unwrap();
    /// let err = Simulation::new(&plant, &zero, &cfg).run(&mut first_order).unwrap_err();
    /// assert_eq!(err, SimError::OrderMismatch { plant: 2, controller: 1 });
    /// ```
    pub fn run<C: Controller + ?Sized>(self, ctrl: &mut C) -> Result<Trace, SimError> {
        let Simulation {
            plant,
            reference,
            cfg,
            x0,
            mut disturbance,
            mut measurement,
            mut jitter,
            sensor,
            second_sensor,
            reference_filter,
            origin,
        } = self;
        let (samples, substeps) = cfg.validate()?;
        let n = plant.order();
        if n == 0 {
            return Err(SimError::invalid("plant order", "must be at least 1"));
        }
        if ctrl.order() != n {
            return Err(SimError::OrderMismatch {
                plant: n,
                controller: ctrl.order(),
            });
        }
        let dim = plant.dim();
        if let Some(x0) = x0 {
            if x0.len() != dim {
                return Err(SimError::dims("initial state", dim, x0.len()));
            }
            for (i, v) in x0.iter().enumerate() {
                check_finite(&format!("initial state[{i}]"), *v)?;
            }
        }
        let needed = if reference_filter.is_some() { 1 } else { n + 1 };
        if let Some(available) = reference.max_len()
            && available < needed
        {
            return Err(SimError::ReferenceTooShort { needed, available });
        }
        let mut filter = match reference_filter {
            Some(d) if d.order() != n + 1 => {
                return Err(SimError::dims("reference filter", n + 1, d.order()));
            }
            Some(d) => Some(ReferenceFilter::new(d.clone())),
            None => None,
        };

        ctrl.reset();
        let estimate_names = ctrl.estimate_names();
        let ne = estimate_names.len();
        let ts = cfg.sample_time;
        let h = ts / substeps as f64;

        let recorded = samples.div_ceil(cfg.record_every).min(1 << 20);
        let column = || Vec::with_capacity(recorded);
        let mut trace = Trace {
            estimate_names,
            t: column(),
            w: column(),
            y: column(),
            e: column(),
            s: column(),
            u: column(),
            estimates: (0..ne).map(|_| column()).collect(),
            // Only a controller that estimates the normal-form state has an error of it.
            state_error: match sensor {
                Some(_) if ctrl.state_estimate().is_some() => (0..n).map(|_| column()).collect(),
                _ => Vec::new(),
            },
            metrics: Metrics::default(),
            diverged_at: None,
        };
        let mut acc = Accumulator::new(
            cfg.settle_time,
            end_window(samples, ts, cfg.settle_time),
            ne,
        );

        let mut x = x0.map_or_else(|| vec![0.0; dim], <[f64]>::to_vec);
        let mut meas = vec![0.0; n];
        // The true state, for the estimator's error (with a sensor).
        let mut truth = vec![0.0; n];
        // The readings not yet delivered (a delayed sensor), oldest first.
        let mut pending: std::collections::VecDeque<[f64; 2]> =
            std::collections::VecDeque::with_capacity(sensor.map_or(0, |(_, d)| d as usize + 1));
        let mut wbuf = vec![0.0; n + 1];
        let mut rk = Rk4::new(dim);
        if let Some(every) = origin
            && !(every.is_finite() && every > 0.0)
        {
            return Err(SimError::invalid(
                "origin",
                format!("the frame's step must be positive, not {every}"),
            ));
        }
        // The firmware's frame: one origin per reading, and w relative to the first's.
        let mut frame = [0.0_f64; 2];
        let mut shift = [0.0_f64; 2];
        let mut w_rel = if origin.is_some() {
            vec![0.0; n + 1]
        } else {
            Vec::new()
        };

        let mut t_jittered = 0.0;
        for k in 0..samples {
            let t = if jitter.is_some() {
                t_jittered
            } else {
                k as f64 * ts
            };
            let y = plant.output(&x);
            // The firmware's set-point goes by the sample count (k Ts, also under jitter).
            let t_reference = if filter.is_some() { k as f64 * ts } else { t };
            super::reference::sample(reference, filter.as_mut(), t_reference, &mut wbuf);
            if !healthy(&x, y, wbuf[0]) {
                trace.diverged_at = Some(t);
                break;
            }
            plant.normal_state(t, &x, &mut meas);
            if sensor.is_some() {
                truth.copy_from_slice(&meas);
            }
            // The noise on the state's entries; the sensor's is the first one's.
            let mut noise_0 = 0.0;
            if let Some(noise) = measurement.as_deref_mut() {
                for (i, m) in meas.iter_mut().enumerate() {
                    let v = noise.sample();
                    if i == 0 {
                        noise_0 = v;
                    }
                    *m += v;
                }
            }
            let u = match sensor {
                Some((q, delay)) => {
                    // The sensor reads the output's angle y. With a damper's zero the state's
                    // first entry is the reduced output y / q(s), which no sensor reads.
                    let angle = y + noise_0;
                    let quantised = |angle: f64, q: f64| {
                        if q > 0.0 {
                            (angle / q).round() * q
                        } else {
                            angle
                        }
                    };
                    let second = second_sensor
                        .map(|q2| quantised(plant.second_reading(&x).unwrap_or(f64::NAN), q2));
                    let reading = [quantised(angle, q), second.unwrap_or(0.0)];
                    pending.push_back(reading);
                    let mut seen = if pending.len() > delay as usize {
                        pending.pop_front().unwrap_or(reading)
                    } else {
                        pending.front().copied().unwrap_or(reading)
                    };
                    let readings = 1 + usize::from(second.is_some());
                    match origin {
                        Some(every) => {
                            let mut moved = false;
                            for i in 0..readings {
                                let off = seen[i] - frame[i];
                                shift[i] = if off.abs() > every {
                                    (off / every).round() * every
                                } else {
                                    0.0
                                };
                                moved |= shift[i] != 0.0;
                            }
                            if moved && seen[..readings].iter().all(|v| v.is_finite()) {
                                ctrl.rebase(&shift[..readings])
                                    .map_err(|why| SimError::invalid("origin", why))?;
                                for i in 0..readings {
                                    frame[i] += shift[i];
                                }
                            }
                            for i in 0..readings {
                                seen[i] -= frame[i];
                            }
                            w_rel.copy_from_slice(&wbuf);
                            w_rel[0] -= frame[0];
                            ctrl.step(&w_rel, &seen[..readings])
                        }
                        None => ctrl.step(&wbuf, &seen[..readings]),
                    }
                }
                None => ctrl.step(&wbuf, &meas),
            };
            if !u.is_finite() {
                trace.diverged_at = Some(t);
                break;
            }
            let s = ctrl.surface();
            let est = ctrl.estimates();
            if est.len() != ne {
                return Err(SimError::EstimateCount {
                    expected: ne,
                    found: est.len(),
                });
            }
            let e = wbuf[0] - y;
            acc.add(t, wbuf[0], e, u, est);
            if k % cfg.record_every == 0 {
                trace.t.push(t);
                trace.w.push(wbuf[0]);
                trace.y.push(y);
                trace.e.push(e);
                trace.s.push(s);
                trace.u.push(u);
                for (col, v) in trace.estimates.iter_mut().zip(est) {
                    col.push(*v);
                }
                if !trace.state_error.is_empty() {
                    let xh = ctrl.state_estimate().unwrap_or(&[]);
                    for (i, col) in trace.state_error.iter_mut().enumerate() {
                        // The estimate is in the firmware's frame: y's less the origin.
                        let at = if i == 0 { frame[0] } else { 0.0 };
                        col.push(xh.get(i).map_or(f64::NAN, |v| v + at - truth[i]));
                    }
                }
            }
            let d = disturbance.as_deref_mut().map_or(0.0, Noise::sample);
            let h = match jitter.as_deref_mut() {
                Some(j) => {
                    let ts_k = ts * (1.0 + j.sample().clamp(-0.99, 0.99));
                    t_jittered += ts_k;
                    ts_k / substeps as f64
                }
                None => h,
            };
            for j in 0..substeps {
                rk.step_unchecked(plant, t + j as f64 * h, &mut x, u, d, h);
            }
        }
        // The final state against the last reference sampled.
        if trace.diverged_at.is_none() && !healthy(&x, plant.output(&x), wbuf[0]) {
            trace.diverged_at = Some(samples as f64 * ts);
        }
        trace.metrics = acc.finish();
        Ok(trace)
    }
}
