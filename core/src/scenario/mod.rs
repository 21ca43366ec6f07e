//! Scenarios: a model's named simulation set-ups turned into a plant, a reference, noise and a
//! timing, and run with a controller (`Design + Scenario --sim--> Trace`).
//!
//! [`setup`] designs the controller and builds the plant once; [`Setup::with_truth`] then
//! derives runs with other true parameter values (a new plant, the same design), and
//! [`Setup::with_seed_offset`] runs with other noise seeds, so a sweep needs neither the model
//! nor a new design per run.
//!
//! ```
//! use gearforge_core::scenario::setup;
//! use std::collections::BTreeMap;
//! # let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/two_wheel.yaml");
//! let model = gearforge_core::model::load(&path).unwrap();
//! let d = gearforge_core::reduce::derive(&model).unwrap();
//! let mut base = setup(&model, &d, "nominal").unwrap();
//! base.cfg.duration = 0.5;
//! let mut stiff = base.with_truth(&BTreeMap::from([("c".to_owned(), 1.2e6)])).unwrap();
//! let a = base.run_reference(100).unwrap();
//! let b = stiff.run_reference(100).unwrap();
//! assert_eq!(stiff.design, base.design);
//! assert_ne!(a.y, b.y);
//! ```

mod acceptance;
mod plant;
mod truth;

pub use acceptance::{
    CYCLE_FLOOR, CYCLE_MIN_SAMPLES, CYCLE_MOTION_FACTOR, CYCLE_PERIODS, CYCLE_PURITY, CycleSignal,
    DEFAULT_RELATIVE_ERROR, DEFAULT_SCALE_CAP, GROWTH_FACTOR, GROWTH_STEP, Judgement, LimitCycle,
    RUNAWAY_FACTOR, SATURATED_FRACTION, growing, judge, limit_cycle,
};
pub use plant::train_params;

use crate::control::reference_filter::{self, ReferenceFilter, ReferenceFilterDesign};
use crate::control::{Design, ReferenceController, design};
use crate::model::{Expect, Loc, Model, ModelError, ModelErrors, Reference as RefSpec, Scenario};
use crate::reduce::Derivation;
use crate::sim::{
    Controller, Noise, Plant, Reference, SimConfig, Simulation, Sine, SmoothStep, Steps, Trace,
};
use plant::PlantRecipe;
use std::collections::BTreeMap;
use std::fmt;
use std::sync::Arc;
use truth::Truth;

/// A reference shared by the set-ups of a sweep.
type SharedReference = Arc<dyn Reference + Send + Sync>;

/// Everything a scenario run needs. `Send + Sync` and cheap to clone (the plant and the
/// reference are shared): the runs of a sweep are [`with_truth`](Setup::with_truth) and
/// [`with_seed_offset`](Setup::with_seed_offset) of one set-up.
#[derive(Clone)]
pub struct Setup {
    /// The scenario's name.
    pub name: String,
    /// The design for this scenario (its projection override applied).
    pub design: Design,
    /// The plant, with the true parameter values.
    pub plant: Arc<dyn Plant + Send + Sync>,
    /// The reference with derivatives up to order n, or (with `reference_filter`) the
    /// set-point.
    pub reference: Arc<dyn Reference + Send + Sync>,
    /// The design's reference filter, when the scenario runs its reference through it
    /// (`reference_filter: true`): the controller is given the filter's w .. w^(n).
    pub reference_filter: Option<ReferenceFilterDesign>,
    /// Initial state of the plant.
    pub x0: Vec<f64>,
    /// Disturbance noise.
    pub noise: Option<Noise>,
    /// Measurement noise.
    pub measurement: Option<Noise>,
    /// Sample-time jitter (a fraction of the sample time).
    pub jitter: Option<Noise>,
    /// Samples by which the sensor reading reaches the controller late.
    pub sensor_delay: u32,
    /// `rebase_every`: the step (rad) by which the simulated firmware moves the readings'
    /// origin ([`Simulation::origin`]).
    pub rebase_every: Option<f64>,
    /// Timing; `settle_time` is the acceptance's settling time.
    pub cfg: SimConfig,
    /// What a run must show to pass ([`Setup::judge`]).
    pub expect: Expect,
    /// The true parameter values the plant was built with.
    truth: Truth,
    /// How to rebuild the plant for other true values.
    recipe: Arc<Recipe>,
}

/// What a set-up keeps of its model to rebuild its plant and to locate its errors.
#[derive(Debug)]
struct Recipe {
    plant: PlantRecipe,
    file: String,
    loc: Loc,
    scenario: String,
}

impl Recipe {
    /// An error at key `scenarios.<name>.<key>` of the scenario.
    fn err(&self, key: &str, msg: impl Into<String>) -> ModelError {
        located(&self.file, self.loc, &self.scenario, key, msg)
    }
}

// The sweep shares set-ups across threads.
const _: fn() = || {
    fn shared<T: Send + Sync>() {}
    shared::<Setup>();
};

impl fmt::Debug for Setup {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Setup")
            .field("name", &self.name)
            .field("design", &self.design)
            .field("plant", &self.recipe.plant)
            .field("x0", &self.x0)
            .field("noise", &self.noise)
            .field("measurement", &self.measurement)
            .field("jitter", &self.jitter)
            .field("sensor_delay", &self.sensor_delay)
            .field("rebase_every", &self.rebase_every)
            .field("reference_filter", &self.reference_filter)
            .field("cfg", &self.cfg)
            .field("truth", &self.truth)
            .finish_non_exhaustive()
    }
}

fn located(file: &str, loc: Loc, scenario: &str, key: &str, msg: impl Into<String>) -> ModelError {
    ModelError::new(
        file,
        loc,
        format!(
            "scenarios.{scenario}{}{key}",
            if key.is_empty() { "" } else { "." }
        ),
        msg,
    )
}

fn err(model: &Model, sc: &Scenario, key: &str, msg: impl Into<String>) -> ModelErrors {
    ModelErrors::from(located(&model.file, sc.name.loc, &sc.name.value, key, msg))
}

/// The reference of a scenario, with derivatives up to order n.
fn reference(spec: &RefSpec, n: usize) -> Result<SharedReference, String> {
    Ok(match spec {
        RefSpec::Sine {
            amplitude,
            frequency,
        } => Arc::new(Sine {
            amplitude: *amplitude,
            frequency: *frequency,
        }),
        RefSpec::SmoothStep {
            amplitude,
            start,
            rise_time,
        } => {
            Arc::new(SmoothStep::new(*amplitude, *start, *rise_time, n).map_err(|e| e.to_string())?)
        }
        RefSpec::Move {
            distance,
            start,
            max_velocity,
            max_acceleration,
            max_jerk,
        } => {
            let rise = move_rise_time(*distance, n, *max_velocity, *max_acceleration, *max_jerk)?;
            Arc::new(SmoothStep::new(*distance, *start, rise, n.max(3)).map_err(|e| e.to_string())?)
        }
        RefSpec::Steps(steps) => Arc::new(Steps::new(steps.clone())),
        RefSpec::Expression(e) => Arc::new(ExprReference(e.clone())),
    })
}

/// The shortest rise time of a smooth step of order `n` over `distance` whose velocity,
/// acceleration and jerk stay within the limits: the unit step's peak derivatives c_k (sampled
/// finely) scale as |distance| c_k / T^k, so T = max_k (|distance| c_k / limit_k)^(1/k).
pub fn move_rise_time(
    distance: f64,
    n: usize,
    max_velocity: f64,
    max_acceleration: Option<f64>,
    max_jerk: Option<f64>,
) -> Result<f64, String> {
    let unit = SmoothStep::new(1.0, 0.0, 1.0, n.max(3)).map_err(|e| e.to_string())?;
    let mut peak = [0.0f64; 4];
    let mut w = vec![0.0; n.max(3) + 1];
    for i in 0..=4000 {
        unit.eval(f64::from(i) / 4000.0, &mut w);
        for k in 1..4 {
            peak[k] = peak[k].max(w[k].abs());
        }
    }
    let d = distance.abs();
    let mut rise: f64 = d * peak[1] / max_velocity;
    if let Some(a) = max_acceleration {
        rise = rise.max((d * peak[2] / a).sqrt());
    }
    if let Some(j) = max_jerk {
        rise = rise.max((d * peak[3] / j).cbrt());
    }
    if rise.is_finite() && rise > 0.0 {
        Ok(rise)
    } else {
        Err(format!(
            "the move's rise time {rise} is not a positive number; check the distance and the limits"
        ))
    }
}

/// The scenario's initial state (zeros when not given), which must have `dim` entries.
/// The scenario's initial state for a plant of `dim` states: zeros when not given. Loading
/// already checked the length against the model's rule (`Plant::physical_state_dimension`, the
/// normal form's order); this check guards set-ups built from other models.
fn initial_state(model: &Model, sc: &Scenario, dim: usize) -> Result<Vec<f64>, ModelErrors> {
    if sc.initial_state.is_empty() {
        return Ok(vec![0.0; dim]);
    }
    if sc.initial_state.len() != dim {
        return Err(err(
            model,
            sc,
            "initial_state",
            format!(
                "the plant has {dim} states, so the initial state needs {dim} values, not {}",
                sc.initial_state.len()
            ),
        ));
    }
    Ok(sc.initial_state.clone())
}

/// The largest |eigenvalue| times the integration step a scenario's `compliance` may give the
/// simulated train (RK4's amplitude error per step is about (|lambda| h)^6 / 144: 1e-4 at 0.5).
pub const COMPLIANCE_MODE_STEP: f64 = 0.5;

/// Builds the set-up of scenario `name`: the design (with the scenario's projection and
/// actuator limit), the plant at the scenario's true parameter values, the reference, the
/// noise and the timing (`record_every` 1, `settle_time` half the duration).
pub fn setup(model: &Model, d: &Derivation, name: &str) -> Result<Setup, ModelErrors> {
    let sc = model.scenarios.get(name).ok_or_else(|| {
        ModelErrors::from(ModelError::new(
            model.file.clone(),
            model.name.loc,
            "scenarios",
            format!(
                "no scenario `{name}`; the scenarios are: {}",
                model
                    .scenarios
                    .keys()
                    .cloned()
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ))
    })?;
    let nf = &d.normal_form;
    let n = nf.order;
    let mut design = design(model, nf, sc.projection)?;
    if let Some(l) = &sc.actuator_limit {
        design.actuator_limit = Some(l.value);
    }
    let truth = Truth::new(model, sc);
    let recipe = PlantRecipe::new(
        model,
        sc,
        d,
        model.sensors.get(1).map(|s| s.body.value.as_str()),
    )
    .map_err(|(key, e)| err(model, sc, key, e))?;
    let plant = recipe
        .build(&truth)
        .map_err(|(key, e)| err(model, sc, key, e))?;
    let x0 = initial_state(model, sc, plant.dim())?;
    if let Some(e) = recipe.order_error(&*plant, n) {
        return Err(err(model, sc, "plant", e));
    }
    let reference =
        reference(&sc.reference.value, n).map_err(|e| err(model, sc, "reference", e))?;
    if let Some(why) = sc.rebase_every.as_ref().and(design.rebase_refusal()) {
        return Err(err(
            model,
            sc,
            "rebase_every",
            format!("the controller's readings cannot be moved to another frame: {why}"),
        ));
    }
    let reference_filter = match (sc.reference_filter, &design.reference_filter) {
        (true, Some(f)) => Some(f.clone()),
        (true, None) => {
            return Err(err(
                model,
                sc,
                "reference_filter",
                "the design has no reference filter to run the reference through",
            ));
        }
        (false, _) => None,
    };
    if sc.actuator_limit.is_none()
        && !matches!(sc.expect, Expect::Diverges(_))
        && let Some(limit) = design.actuator_limit
        && let Some((t, u)) = peak_reference_torque(
            nf,
            &*reference,
            reference_filter.as_ref(),
            sc.duration.value,
            design.sample_time,
        )
        && u > limit
    {
        return Err(ModelErrors::from(located(
            &model.file,
            sc.reference.loc,
            &sc.name.value,
            "reference",
            format!(
                "the reference needs a torque of {u:.4e} at t = {t:.4} s on the nominal train, above \
                 controller.actuator_limit = {limit}: it cannot be tracked; slow the reference, or \
                 raise the limit (a scenario's own `actuator_limit` is a fault to simulate and is not checked)"
            ),
        )));
    }
    let noise = |spec: &Option<crate::model::Noise>, key: &str| match spec {
        Some(nz) => Noise::new(nz.seed, nz.bound)
            .map(Some)
            .map_err(|e| err(model, sc, key, e.to_string())),
        None => Ok(None),
    };
    let disturbance = noise(&sc.noise, "noise")?;
    let measurement = noise(&sc.measurement_noise, "measurement_noise")?;
    let jitter = noise(&sc.jitter, "jitter")?;
    let duration = sc.duration.value;
    let step = sc.step.as_ref().map_or(design.sample_time, |s| s.value);
    // A compliance's mode is the design's to neglect, not the integrator's: RK4 resolves it
    // where it turns at most half a radian a step.
    if !sc.compliance.is_empty()
        && let Some(w) = plant.fastest_mode()
        && w * step > COMPLIANCE_MODE_STEP
    {
        // A power of two divides T_s exactly.
        let k = (w * design.sample_time / COMPLIANCE_MODE_STEP)
            .log2()
            .ceil()
            .exp2();
        return Err(err(
            model,
            sc,
            "step",
            format!(
                "the train with its compliance has a mode at {w:.4e} rad/s, which the \
                 integration step {step:e} s does not resolve (|lambda| step {:.3} > \
                 {COMPLIANCE_MODE_STEP}); give `step: {:e}` (T_s / {k})",
                w * step,
                design.sample_time / k
            ),
        ));
    }
    let cfg = SimConfig {
        duration,
        sample_time: design.sample_time,
        step,
        record_every: 1,
        settle_time: match &sc.expect {
            Expect::Track { after: Some(a), .. } => a.value,
            _ => 0.5 * duration,
        },
    };
    cfg.validate()
        .map_err(|e| err(model, sc, "", e.to_string()))?;
    Ok(Setup {
        name: name.to_owned(),
        design,
        plant,
        reference,
        x0,
        noise: disturbance,
        measurement,
        jitter,
        sensor_delay: sc.sensor_delay,
        rebase_every: sc.rebase_every.as_ref().map(|r| r.value),
        reference_filter,
        cfg,
        expect: sc.expect.clone(),
        truth,
        recipe: Arc::new(Recipe {
            plant: recipe,
            file: model.file.clone(),
            loc: sc.name.loc,
            scenario: sc.name.value.clone(),
        }),
    })
}

/// The largest |u| the nominal train needs to follow the reference exactly over the scenario,
/// u = (w^(n) - theta_f.(w, .., w^(n-1))) / theta_g, sampled at most 100,000 times: (t, |u|).
/// With a reference filter, w .. w^(n) are the filter's, run on that coarser grid (the filter
/// redesigned for it, so its numbers are those of the sampled filter up to where the set-point's
/// steps fall).
fn peak_reference_torque(
    nf: &crate::reduce::NormalForm,
    reference: &dyn Reference,
    filter: Option<&ReferenceFilterDesign>,
    duration: f64,
    ts: f64,
) -> Option<(f64, f64)> {
    let n = nf.order;
    let samples = (duration / ts).ceil().clamp(1.0, 100_000.0) as usize;
    let mut filter = match filter {
        Some(f) => Some(ReferenceFilter::new(
            reference_filter::design(n, f.bandwidth, duration / samples as f64).ok()?,
        )),
        None => None,
    };
    let mut w = vec![0.0; n + 1];
    let mut peak: Option<(f64, f64)> = None;
    for k in 0..=samples {
        let t = duration * k as f64 / samples as f64;
        crate::sim::sample_reference(reference, filter.as_mut(), t, &mut w);
        let drift: f64 = nf
            .theta_f
            .iter()
            .zip(&w)
            .map(|(c, wk)| c.nominal * wk)
            .sum();
        let u = ((w[n] - drift) / nf.theta_g.nominal).abs();
        if u.is_finite() && peak.is_none_or(|(_, p)| u > p) {
            peak = Some((t, u));
        }
    }
    peak
}

impl Setup {
    /// Judges a run of this set-up against the scenario's acceptance, the actuator limit included
    /// ([`judge`]).
    pub fn judge(&self, trace: &Trace) -> Judgement {
        judge(
            &self.expect,
            self.cfg.settle_time,
            trace,
            self.design.actuator_limit,
        )
    }

    /// Runs the set-up with `ctrl`, keeping every `record_every`-th sample in the trace (0 is
    /// taken as 1). The noise generators restart from their seeds, so a run is reproducible.
    ///
    /// ```
    /// # let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/two_wheel.yaml");
    /// # let model = gearforge_core::model::load(&path).unwrap();
    /// # let d = gearforge_core::reduce::derive(&model).unwrap();
    /// use gearforge_core::control::ReferenceController;
    /// let mut s = gearforge_core::scenario::setup(&model, &d, "noisy_sensors").unwrap();
    /// s.cfg.duration = 0.2;
    /// let mut ctrl = ReferenceController::new(s.design.clone());
    /// let a = s.run(&mut ctrl, 10).unwrap();
    /// assert_eq!(a, s.run(&mut ctrl, 10).unwrap());
    /// ```
    pub fn run(&mut self, ctrl: &mut dyn Controller, record_every: usize) -> Result<Trace, String> {
        let cfg = SimConfig {
            record_every: record_every.max(1),
            ..self.cfg.clone()
        };
        for n in [&mut self.noise, &mut self.measurement, &mut self.jitter]
            .into_iter()
            .flatten()
        {
            n.reset();
        }
        Simulation::new(&*self.plant, &*self.reference, &cfg)
            .initial_state(&self.x0)
            .disturbance(self.noise.as_mut())
            .measurement(self.measurement.as_mut())
            .jitter(self.jitter.as_mut())
            .reference_filter(self.reference_filter.as_ref())
            .origin(self.rebase_every)
            .sensor(match (&self.design.gap_plan, &self.design.estimator) {
                (Some(g), _) => Some((g.load_resolution, self.sensor_delay)),
                (None, e) => e.as_ref().map(|e| (e.resolution(), self.sensor_delay)),
            })
            .second_sensor(match (&self.design.gap_plan, &self.design.estimator) {
                (Some(g), _) => Some(g.motor_resolution),
                (None, Some(crate::control::EstimatorDesign::KFilter(k))) => {
                    k.second.as_ref().map(|s| s.resolution)
                }
                _ => None,
            })
            .run(ctrl)
            .map_err(|e| e.to_string())
    }

    /// Runs the set-up with the reference controller of its design.
    ///
    /// ```
    /// # let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/two_wheel.yaml");
    /// # let model = gearforge_core::model::load(&path).unwrap();
    /// # let d = gearforge_core::reduce::derive(&model).unwrap();
    /// let mut s = gearforge_core::scenario::setup(&model, &d, "nominal").unwrap();
    /// s.cfg.duration = 0.2;
    /// let trace = s.run_reference(1).unwrap();
    /// assert_eq!(trace.len(), (0.2 / s.cfg.sample_time).round() as usize);
    /// ```
    pub fn run_reference(&mut self, record_every: usize) -> Result<Trace, String> {
        let mut ctrl = ReferenceController::new(self.design.clone());
        self.run(&mut ctrl, record_every)
    }

    /// The true value of parameter `name` at time `t` in this set-up: its override, else the
    /// scenario's `truth:` entry, else its nominal value; `None` for a name that is not a
    /// parameter (or a truth expression that cannot be evaluated).
    ///
    /// ```
    /// # let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/two_wheel.yaml");
    /// # let model = gearforge_core::model::load(&path).unwrap();
    /// # let d = gearforge_core::reduce::derive(&model).unwrap();
    /// let s = gearforge_core::scenario::setup(&model, &d, "soft_mesh").unwrap();
    /// assert_eq!(s.true_value("c", 0.0), Some(7.0e5));
    /// assert_eq!(s.true_value("no_such_parameter", 0.0), None);
    /// ```
    pub fn true_value(&self, name: &str, t: f64) -> Option<f64> {
        self.truth.value(name, t)
    }

    /// This set-up with the true values of some parameters replaced by the constants
    /// `overrides` (on top of the scenario's `truth:` and earlier overrides): the plant is
    /// rebuilt, the design, reference, initial state, noise and timing are kept. Overriding
    /// a parameter with the value it already has gives a bit-identical run.
    ///
    /// Errors: a name that is not a parameter of the model, a non-finite value, or values at
    /// which the plant cannot be built (e.g. a singular mass matrix); each located at the
    /// scenario's `truth` (or `plant`) key.
    ///
    /// ```
    /// # let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/two_wheel.yaml");
    /// # let model = gearforge_core::model::load(&path).unwrap();
    /// # let d = gearforge_core::reduce::derive(&model).unwrap();
    /// use std::collections::BTreeMap;
    /// let s = gearforge_core::scenario::setup(&model, &d, "sine").unwrap();
    /// let soft = s.with_truth(&BTreeMap::from([("c".to_owned(), 7.0e5)])).unwrap();
    /// assert_eq!(soft.true_value("c", 0.0), Some(7.0e5));
    /// let bad = s.with_truth(&BTreeMap::from([("q".to_owned(), 1.0)])).unwrap_err();
    /// assert!(bad.to_string().contains("`q` is not a parameter"), "{bad}");
    /// ```
    pub fn with_truth(&self, overrides: &BTreeMap<String, f64>) -> Result<Setup, ModelErrors> {
        let recipe = &self.recipe;
        let truth = self.truth.with_values(overrides).map_err(|unknown| {
            let known = self.truth.parameters().collect::<Vec<_>>().join(", ");
            ModelErrors::new(
                unknown
                    .iter()
                    .map(|p| {
                        recipe.err(
                            "truth",
                            format!("`{p}` is not a parameter; the parameters are: {known}"),
                        )
                    })
                    .collect(),
            )
        })?;
        let infinite: Vec<ModelError> = overrides
            .iter()
            .filter(|(_, v)| !v.is_finite())
            .map(|(p, v)| {
                recipe.err(
                    &format!("truth.{p}"),
                    format!("the true value must be a finite number, not {v:?}"),
                )
            })
            .collect();
        if !infinite.is_empty() {
            return Err(ModelErrors::new(infinite));
        }
        let plant = recipe
            .plant
            .build(&truth)
            .map_err(|(key, e)| ModelErrors::from(recipe.err(key, e)))?;
        Ok(Setup {
            plant,
            truth,
            ..self.clone()
        })
    }

    /// This set-up with the seeds of its disturbance and measurement noise advanced by
    /// `offset` (wrapping); the jitter keeps its seed. Offset 0 changes nothing.
    ///
    /// ```
    /// # let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/two_wheel.yaml");
    /// # let model = gearforge_core::model::load(&path).unwrap();
    /// # let d = gearforge_core::reduce::derive(&model).unwrap();
    /// let s = gearforge_core::scenario::setup(&model, &d, "noisy_sensors").unwrap();
    /// let seed = s.noise.as_ref().unwrap().seed();
    /// let other = s.clone().with_seed_offset(5);
    /// assert_eq!(other.noise.as_ref().unwrap().seed(), seed + 5);
    /// ```
    pub fn with_seed_offset(mut self, offset: u64) -> Setup {
        for n in [&mut self.noise, &mut self.measurement]
            .into_iter()
            .flatten()
        {
            *n = n.reseeded(n.seed().wrapping_add(offset));
        }
        self
    }
}

/// A reference given by an expression of t: w and its derivatives by Taylor-mode
/// differentiation ([`Expr::derivatives`]), not by differentiating the expression
/// symbolically (whose size can grow exponentially with the order).
#[derive(Debug)]
struct ExprReference(crate::expr::Expr);

impl Reference for ExprReference {
    fn eval(&self, t: f64, out: &mut [f64]) {
        let Some(order) = out.len().checked_sub(1) else {
            return;
        };
        match crate::expr::Expr::derivatives(&self.0, "t", t, order, &|_| None) {
            Ok(d) => out.copy_from_slice(&d),
            Err(_) => out.fill(f64::NAN),
        }
    }
}
