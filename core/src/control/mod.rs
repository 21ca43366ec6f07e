//! Controller design: the adaptive sliding-mode tracking law of PAPER.md section 3, in one
//! regressor form shared by both adaptation structures, and the reference implementation.
//!
//! # The law
//!
//! With e = w - x1, the surface s = a1 e + ... + a(n-1) e^(n-2) + e^(n-1) and
//! v = a1 e' + ... + a(n-1) e^(n-1) + w^(n) + beta psi(s), the controller applies
//!
//! ```text
//! u = (v - c0.x - sum_j rho_j phi_j.x) / (g0 + sum_j rho_j gamma_j)
//! ```
//!
//! where `c0`, `g0` are the known parts of theta_f and theta_g, and `rho` the estimates.
//! Writing theta_f.x + theta_g u = c0.x + g0 u + sum_j rho_j (phi_j.x + gamma_j u), the error
//! dynamics are s' = sum_j rhotilde_j Phi_j - beta psi(s) - d with the regressor
//! Phi_j = phi_j.x + gamma_j u and rhotilde = rhohat - rho. With
//! V = s^2/2 + rhotilde' Gamma^-1 rhotilde / 2 (Gamma symmetric positive definite), the law
//!
//! ```text
//! rhohat' = -Gamma (Phi s + sigma (rhohat - rho_nominal))
//! ```
//!
//! gives V' = -beta s psi(s) - s d <= -(beta - delta_d)|s| for psi = sgn and sigma = 0, the
//! argument of PAPER.md section 3.
//!
//! - `per_coefficient` (the paper's (11) + (15)): one estimate per unknown coefficient. For
//!   theta_f[i], phi = e_i and gamma = 0; for theta_g, phi = 0 and gamma = 1; Gamma is
//!   blockdiag(F, gamma).
//! - `lumped`: theta = k0 + sum_j k_j lambda_j from the derivation. The estimates are the
//!   normalised lumped unknowns rho_j = lambda_j / lambda_j,nominal (1 at nominal), so that
//!   phi_j = lambda_j,nominal k_j(theta_f) and gamma_j = lambda_j,nominal k_j(theta_g), and the
//!   gains do not depend on physical scale. Known coefficients are used as they are.
//!
//! # Discrete time (the semantics every generated controller matches)
//!
//! Once per sample, from w (n+1 entries) and x (n entries): e, s, v, u as above; with
//! projection, the denominator is clamped to the theta_g interval, so it never vanishes; with an
//! actuator limit, u is clamped and the adaptation frozen while |u| > limit; then, unless
//! frozen, rhohat += -Ts Gamma (Phi s + sigma (rhohat - rho_nominal)) and, with projection,
//! each estimate is clamped to its box ([`project`]: a NaN goes to the lower bound, so no
//! input sequence takes an estimate out of its box). A non-finite input, or a u or s that
//! overflowed, returns the last good u (0 before the first), raises a fault flag and leaves
//! the estimates untouched. Terms whose design constant is exactly 0 are skipped, as the
//! generated code omits them.

mod adaptation;
pub mod backlash;
mod estimated_loop;
mod estimator;
pub mod gap_plan;
pub mod jitter;
pub mod kfilter;
mod physical;
mod reference;
pub mod reference_filter;
mod remedy;
mod rules;
pub mod second_reading;
mod surface;
pub mod zero_filter;

pub use estimator::{EstimatorDesign, Observer, design_observer, error_radius};

pub use estimated_loop::{
    ESTIMATE_BOX_FRACTIONS, NARROWED_ESTIMATE_BOX, estimated_loop_radius, observer_loop_radius,
};
pub(crate) use physical::round3;
use physical::sig;
pub use physical::{
    CONVERGENCE_TIME_CONSTANTS, Choice, LAYER_SAMPLES, MIN_POLE_SAMPLE_PRODUCT,
    OUTPUT_FEEDBACK_CONVERGENCE_TIME_CONSTANTS, SWITCHING_MARGIN, coefficients_at,
    disturbance_bound, kinematic_gain, mode_frequencies, parameter_points, regressor_amplitude,
    sampled_loop_radius,
};
use rules::Notes;
pub(crate) use rules::hurwitz_problem;

pub use reference::{
    FAULT_NONFINITE_ESTIMATE, FAULT_NONFINITE_INPUT, FAULT_NONFINITE_OUTPUT, FAULT_OFF_LAYER_LONG,
    FAULT_SATURATED, FAULT_SATURATED_LONG, ReferenceController, project,
};
pub use surface::{coefficients_from_poles, eigenvalues, is_hurwitz, roots};

use crate::model::{
    FaultOutput, Loc, Model, ModelError, ModelErrors, Projection, Structure, Surface,
    SwitchFunction,
};
use crate::reduce::NormalForm;

/// One adapted estimate.
#[derive(Clone, Debug, PartialEq)]
pub struct Estimate {
    /// Name (`theta_f2`, `theta_g`, `kappa`, ...).
    pub name: String,
    /// Initial value.
    pub initial: f64,
    /// The value sigma-modification pulls towards (the nominal value).
    pub nominal: f64,
    /// Projection box lower bound.
    pub lo: f64,
    /// Projection box upper bound.
    pub hi: f64,
    /// Physical value of one unit of the estimate (lambda_nominal for lumped, 1 otherwise).
    pub scale: f64,
}

/// A designed controller: numbers only, the contract between core and codegen.
#[derive(Clone, Debug, PartialEq)]
pub struct Design {
    /// Model name (the symbol prefix of generated code).
    pub model: String,
    /// How the output moves: the units of y, e and w in messages, plots and generated
    /// comments.
    pub output_motion: crate::model::Motion,
    /// Order n.
    pub order: usize,
    /// a1..a(n-1).
    pub surface: Vec<f64>,
    /// beta.
    pub beta: f64,
    /// Switching function.
    pub switching: SwitchFunction,
    /// Boundary-layer width (1 for sign, unused).
    pub width: f64,
    /// Sample time Ts.
    pub sample_time: f64,
    /// Symmetric actuator limit.
    pub actuator_limit: Option<f64>,
    /// u on a faulted sample (non-finite inputs or result).
    pub fault_output: FaultOutput,
    /// [`FAULT_SATURATED_LONG`] is raised once u has been clamped on more than this many
    /// consecutive samples (`controller.saturation_fault_after` / Ts, rounded up).
    pub saturation_fault_samples: Option<u32>,
    /// [`FAULT_OFF_LAYER_LONG`] is raised once |s| has exceeded the boundary layer's width on
    /// more than this many consecutive samples (`controller.layer_fault_after` / Ts, rounded
    /// up; only with a layer).
    pub layer_fault_samples: Option<u32>,
    /// sigma-modification (0: none).
    pub sigma: f64,
    /// Whether estimates (and the theta_g denominator) are projected.
    pub projection: bool,
    /// Adaptation structure.
    pub structure: Structure,
    /// Known part c0 of theta_f (n entries).
    pub known_f: Vec<f64>,
    /// Known part g0 of theta_g.
    pub known_g: f64,
    /// The estimates.
    pub estimates: Vec<Estimate>,
    /// phi_j (m rows of n).
    pub regressor: Vec<Vec<f64>>,
    /// gamma_j (m entries).
    pub input_regressor: Vec<f64>,
    /// Gamma (m x m, symmetric positive definite).
    pub gain: Vec<Vec<f64>>,
    /// The interval of theta_g (its sign is proven); the denominator is kept inside it.
    pub g_bounds: (f64, f64),
    /// Every number of the design with the key that gave it or the rule that chose it.
    pub rationale: Vec<Choice>,
    /// Located warnings: the design works but is fragile (`gearforge check` prints them).
    pub warnings: Vec<ModelError>,
    /// The reference filter, with `controller.reference_filter`.
    pub reference_filter: Option<reference_filter::ReferenceFilterDesign>,
    /// The state estimator when the model has `sensors` (the step then takes the sensor reading
    /// instead of the state).
    pub estimator: Option<EstimatorDesign>,
    /// With `controller.zeros: compensate`: the series that turns w into w / q(s), which the
    /// law then tracks (q the nominal zero polynomial, q(0) = 1).
    pub zero_filter: Option<zero_filter::ZeroFilterDesign>,
    /// The relative degree of y / u: below `order` when the design neglects zeros
    /// (`controller.zeros: neglect`); the measured state is then the reduced form's.
    pub relative_degree: usize,
    /// With declared backlash and the K-filters: the limit cycle the describing function
    /// forecasts at rest ([`backlash::rattle`], also a warning).
    pub rattle: Option<backlash::Rattle>,
    /// With `controller.backlash: plan`: the gap plan the step runs in place of the adaptive
    /// law (which is still designed from the load's encoder; where its own checks refuse it,
    /// they are warnings).
    pub gap_plan: Option<gap_plan::GapPlan>,
}

impl Design {
    /// u's jitter from the sensors' counts over the box, where the design forecast it (the
    /// K-filters, a law with a boundary layer, encoders that quantise).
    pub fn jitter(&self) -> Option<&jitter::Forecast> {
        match &self.estimator {
            Some(EstimatorDesign::KFilter(kf)) => kf.jitter.as_deref(),
            _ => None,
        }
    }

    /// The K-filters' realisation at held estimates ([`kfilter::Held`]), where the design
    /// holds them where it was computed: every estimate's projection box the point it starts
    /// at, and the coefficients there those it holds. `None` otherwise (the filters then run
    /// in their modal realisation).
    pub fn held_filter(&self) -> Option<&kfilter::Held> {
        let Some(EstimatorDesign::KFilter(kf)) = &self.estimator else {
            return None;
        };
        let h = kf.held.as_deref()?;
        (held_at_start(self.projection, &self.estimates) && self.start_coefficients() == h.at)
            .then_some(h)
    }

    /// theta_f and theta_g at the initial estimates: the coefficients the controller starts
    /// from (nominal unless `controller.adaptation.initial` moves an estimate), where the design
    /// checks the sampled loop.
    ///
    /// ```
    /// # let m = gearforge_core::model::load_str(include_str!("../../../models/vcm2012.yaml"), "vcm2012.yaml").unwrap();
    /// # let d = gearforge_core::reduce::derive(&m).unwrap();
    /// let design = gearforge_core::control::design(&m, &d.normal_form, None).unwrap();
    /// let (f, g) = design.start_coefficients();
    /// assert_eq!(f.len(), design.order);
    /// assert!(g.is_finite());
    /// ```
    pub fn start_coefficients(&self) -> (Vec<f64>, f64) {
        adaptation::start_coefficients(
            &self.known_f,
            self.known_g,
            &self.estimates,
            &self.regressor,
            &self.input_regressor,
        )
    }

    /// The length of the controller's measurement: the state (n values), or with an estimator
    /// the sensor readings: one, or two where a second sensor corrects the held filter (a
    /// design whose estimates were moved since runs the modal filters from the first alone, as
    /// its generated code does).
    pub fn inputs(&self) -> usize {
        match &self.estimator {
            _ if self.gap_plan.is_some() => 2,
            Some(_) if self.held_filter().is_some_and(|h| h.second.is_some()) => 2,
            Some(_) => 1,
            None => self.order,
        }
    }

    /// Why the frame of the controller's readings cannot be moved
    /// ([`ReferenceController::rebase`]); `None` when it can. It can with `sensors` on a train
    /// whose normal form has no y term (its output turns freely: no spring to ground), where
    /// the law is the same at y and at y - c: only the last reading (and a second encoder's
    /// offset) is stored as an angle, and moving it with the readings leaves every step as it
    /// was.
    pub fn rebase_refusal(&self) -> Option<String> {
        if self.gap_plan.is_some() {
            return Some(
                "it runs the gap plan (`controller.backlash: plan`), whose filters store the \
                 motor's and the load's angles and the knock's; its frame is fixed"
                    .to_owned(),
            );
        }
        if self.estimator.is_none() {
            return Some(
                "it has no `sensors`: the firmware gives the whole state every step and moves \
                 its frame itself (the controller stores no angle)"
                    .to_owned(),
            );
        }
        (!self.frame_free()).then(|| {
            "its normal form has a y term (a spring to ground): the law depends on the \
             output's absolute angle"
                .to_owned()
        })
    }

    /// Whether the law is the same at y and at y - c (no y term in the normal form: the output
    /// turns freely, no spring to ground), so that the frame of the angles may move.
    pub fn frame_free(&self) -> bool {
        self.known_f.first().is_none_or(|c| *c == 0.0)
            && self
                .regressor
                .iter()
                .all(|r| r.first().is_none_or(|c| *c == 0.0))
    }

    /// The second encoder's image of the output's reading, h_0 in
    /// [`second_reading::SecondReading`] (`None` without a second sensor): moving the output's
    /// frame by d and the second reading's by d2 moves its offset by d2 - h_0 d.
    pub fn second_reading_map(&self) -> Option<f64> {
        self.held_filter()
            .and_then(|h| h.second.as_ref())
            .map(|s| s.read[0])
    }
}

/// The largest |p| Ts a surface pole p may have: beyond it the sampled law (updated once per
/// sample, u held) no longer approximates the continuous surface dynamics, and the loop loses
/// the sliding mode or diverges.
pub const MAX_POLE_SAMPLE_PRODUCT: f64 = 0.5;

/// The estimator's bandwidth, when not given, as a multiple of the tracking bandwidth.
pub const ESTIMATOR_BANDWIDTHS: f64 = 3.0;

/// The gap plan's warning where the motor's encoder is coarser, at the load, than the load's:
/// the rest catch places the motor to the load's count.
fn coarse_motor_encoder(model: &Model, plan: &gap_plan::GapPlan) -> Option<ModelError> {
    let at_load = plan.motor_resolution / plan.ratio;
    if at_load <= plan.load_resolution {
        return None;
    }
    let sensor = model.sensors.get(1)?;
    // The counts per revolution at which the motor's step at the load is the load's (a whole
    // number within rounding is taken as it is).
    let exact = std::f64::consts::TAU / (plan.load_resolution * plan.ratio);
    let needed = if (exact - exact.round()).abs() <= 1e-9 * exact {
        exact.round()
    } else {
        exact.ceil()
    };
    Some(err(
        model,
        sensor.body.loc,
        "sensors",
        format!(
            "the motor's encoder (`{}`) steps {} rad at the load through the ratio {}, {} of the \
             load encoder's counts: the gap plan's rest catch places the motor's flank to within \
             the load's count ({} counts of band, {} of standoff), and with a coarser motor \
             reading its knocks can miss their aim (docs/method.md 3.7); a motor encoder of {} \
             counts per revolution or more resolves it",
            sensor.body.value,
            short(at_load),
            short(plan.ratio),
            short(at_load / plan.load_resolution),
            gap_plan::catch::BAND,
            gap_plan::catch::STANDOFF,
            needed
        ),
    ))
}

/// Whether a design error is the adaptive law's own (its estimator, surface, switching,
/// adaptation, bandwidth, or the loop checks at a declared backlash), which the gap plan does
/// not need.
fn adaptive_law_only(e: &ModelError) -> bool {
    let k = e.key.as_str();
    k.starts_with("sensors")
        || k.starts_with("controller.estimator")
        || k.starts_with("controller.bandwidth")
        || k.starts_with("controller.surface")
        || k.starts_with("controller.switching")
        || k.starts_with("controller.adaptation")
        || (k.starts_with("train.couplings[") && k.ends_with("].backlash"))
}

/// A plant-only model (or one missing a section) cannot be designed: one error per missing
/// section, at the model's name.
fn missing_sections(model: &Model) -> ModelErrors {
    let needs = [
        (
            "disturbance",
            model.disturbance.is_none(),
            "`disturbance: { torque: <N m>, at: <body> }` (or `bound:`)",
        ),
        (
            "controller",
            model.controller.is_none(),
            "`controller:` (at least `bandwidth` and `sample_time`)",
        ),
    ];
    ModelErrors::new(
        needs
            .iter()
            .filter(|(_, missing, _)| *missing)
            .map(|(key, _, what)| {
                err(
                    model,
                    model.name.loc,
                    key,
                    format!(
                        "the model has no `{key}` section: it derives, but designing a controller needs {what}"
                    ),
                )
            })
            .collect(),
    )
}

/// Five significant digits, without trailing zeros (`0.58`, `1.45`, `2.5e-9`).
fn short(x: f64) -> String {
    let r: f64 = format!("{x:.4e}").parse().unwrap_or(x);
    if r == 0.0 || (1e-4..1e9).contains(&r.abs()) {
        format!("{r}")
    } else {
        format!("{r:e}")
    }
}

/// A second sensor whose map is off by more than this many of its counts over the box is
/// warned of: its reading barely corrects the estimate.
pub const SECOND_READING_COUNTS: f64 = 100.0;

/// The rationale's name for the projection box of `controller.adaptation.hold`.
pub const HELD_ESTIMATE_BOX: &str = "estimate box (held)";

/// Whether the estimates never move: each projected onto the point it starts at (or none).
fn held_at_start(projection: bool, estimates: &[Estimate]) -> bool {
    estimates
        .iter()
        .all(|e| projection && e.lo == e.initial && e.hi == e.initial)
}

/// A body whose inertia is one parameter with a unit that says the other motion: a mass (`kg`)
/// on a body that turns, or a moment of inertia (`kg m^2`) on one declared `motion: linear`.
/// The equations do not care; the warning is for the units messages give.
fn motion_warnings(model: &Model) -> Vec<ModelError> {
    let crate::model::Plant::Train(train) = &model.plant else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for (i, b) in train.bodies.iter().enumerate() {
        // An inertia that is one parameter prints as its name.
        let name = b.inertia.value.to_string();
        let Some(unit) = model.parameters.get(&name).and_then(|p| p.unit.as_deref()) else {
            continue;
        };
        let unit: String = unit.split_whitespace().collect::<Vec<_>>().join(" ");
        let mass = unit == "kg";
        let moment = matches!(unit.as_str(), "kg m^2" | "kg m2" | "kg*m^2" | "kg m²");
        let message = match b.motion {
            crate::model::Motion::Rotary if mass => {
                format!(
                    "`{name}` is in kg, a mass: a body that moves along a line (a table, a \
                     carriage) takes `motion: linear`, so that messages, plots and the generated \
                     code's comments give its positions in m and its forces in N (the equations \
                     are the same either way)"
                )
            }
            crate::model::Motion::Linear if moment => format!(
                "`{name}` is in kg m^2, a moment of inertia, on a body declared `motion: \
                 linear`: a body that turns is `motion: rotary` (the default), its angles in rad \
                 and its torques in N m"
            ),
            _ => continue,
        };
        out.push(err(
            model,
            b.inertia.loc,
            &format!("train.bodies[{i}].inertia"),
            message,
        ));
    }
    out
}

pub(super) fn err(model: &Model, loc: Loc, key: &str, msg: impl Into<String>) -> ModelError {
    ModelError::new(model.file.clone(), loc, key, msg)
}

/// Designs the controller of `model` from its normal form; `projection` overrides the model's.
///
/// Where it is refused for its sampling or its loops, the design is run again as a whole
/// with a shorter sample time or another bandwidth ([`remedy::search`]), and the first change
/// with which every check passes is added to the errors: each check's own hint holds for its
/// check alone, and another check may still refuse it.
pub fn design(
    model: &Model,
    nf: &NormalForm,
    projection: Option<Projection>,
) -> Result<Design, ModelErrors> {
    design_once(model, nf, projection, false).map_err(|errors| {
        remedy::search(model, errors, |trial| {
            design_once(trial, nf, projection, true).is_ok()
        })
    })
}

/// [`design`] without the search for a remedy; `trial`: a remedy's trial, whose refusals skip
/// their hints.
fn design_once(
    model: &Model,
    nf: &NormalForm,
    projection: Option<Projection>,
    trial: bool,
) -> Result<Design, ModelErrors> {
    let (Some(spec), Some(disturbance)) = (&model.controller, &model.disturbance) else {
        return Err(missing_sections(model));
    };
    let n = nf.order;
    let ts = spec.sample_time.value;
    let surface_key = match &spec.surface.value {
        Surface::Poles(_) => "controller.surface.poles",
        Surface::Coefficients(_) => "controller.surface.coefficients",
        Surface::Bandwidth(_) => "controller.bandwidth",
    };

    let mut notes = Notes {
        trial,
        ..Notes::default()
    };
    let surface = rules::surface(model, spec, n, surface_key, &mut notes);
    let bandwidth = rules::pole_checks(model, spec, n, &surface, surface_key, &mut notes);
    // The train's elastic modes over the box, for the mode checks and the sampled loop.
    let modes = mode_frequencies(model, nf);
    rules::mode_checks(model, modes, spec, bandwidth, surface_key, &mut notes);
    rules::zero_checks(model, nf, spec, bandwidth, modes, &mut notes);
    let rules::Switched {
        beta,
        width,
        layer,
        delta,
    } = rules::switching(model, nf, spec, disturbance, &surface, &mut notes);
    let sw = &spec.switching;
    let Notes {
        mut errors,
        mut warnings,
        mut rationale,
        ..
    } = notes;
    if !(ts > 0.0 && ts.is_finite()) {
        errors.push(err(
            model,
            spec.sample_time.loc,
            "controller.sample_time",
            format!("the sample time must be positive, not {ts}"),
        ));
    }
    let projection = projection.unwrap_or(spec.adaptation.projection) == Projection::Auto;

    // theta_g must have a proven sign.
    let g = &nf.theta_g;
    let Some(g_sign) = g.sign else {
        errors.push(err(
            model,
            spec.loc,
            "controller",
            format!(
                "theta_g = {} is not provably non-zero over the parameter ranges (interval [{}, {}]); the control law divides by it",
                g.expr,
                g.interval.lo(),
                g.interval.hi()
            ),
        ));
        return Err(ModelErrors::new(errors));
    };
    let _ = g_sign;

    // The estimates, where they start, and Gamma.
    let ad = &spec.adaptation;
    let mut reg = adaptation::regression(model, nf, spec, &mut errors);
    adaptation::initial(model, spec, &mut reg.estimates, &mut errors);
    let gain = adaptation::gain(
        model,
        nf,
        spec,
        &reg,
        (beta, layer, bandwidth, ts),
        &mut errors,
        &mut rationale,
    );
    let adaptation::Regression {
        known_f,
        known_g,
        mut estimates,
        regressor,
        input_regressor,
        ..
    } = reg;
    let sigma = ad.sigma.as_ref().map_or(0.0, |s| s.value);
    // The coefficients the controller starts from: the linear checks of the loop are made there.
    let (start_f, start_g) =
        adaptation::start_coefficients(&known_f, known_g, &estimates, &regressor, &input_regressor);
    let start = (&start_f[..], start_g);
    // The train's coefficients at the nominal point and every corner of the box, once for every
    // linear check of the loop, which all run inside the layer (`None` without one, or when a
    // point does not evaluate: the other checks say why).
    let points = parameter_points(model);
    let coefficients: Option<Vec<(Vec<f64>, f64)>> = if sw.function.needs_width() {
        physical::coefficients_over(nf, &points)
    } else {
        None
    };
    let at_points = coefficients.as_deref().map(|c| (&points[..], c));
    // The declared backlash: the train with a backlashed coupling's stiffness at shares of its
    // value at those points, where the loops are checked too.
    let gap = match backlash::gap_points(model, nf, &points) {
        Ok(g) => g,
        Err((coupling, message)) => {
            let loc = match &model.plant {
                crate::model::Plant::Train(t) => t.couplings[coupling]
                    .backlash
                    .as_ref()
                    .map_or(spec.loc, |b| b.loc),
                _ => spec.loc,
            };
            let key = format!("train.couplings[{coupling}].backlash");
            errors.push(err(model, loc, &key, message));
            None
        }
    };
    if let Some(at) = at_points
        && errors.is_empty()
        && sw.function.needs_width()
    {
        let mut sampled = Notes {
            trial,
            ..Notes::default()
        };
        rules::sampled_loop_check(
            (model, nf),
            at,
            spec,
            (&surface, beta / width, bandwidth),
            (
                start_f.as_slice(),
                start_g,
                estimated_loop::estimates_at(&estimates),
            ),
            modes,
            &mut sampled,
        );
        errors.append(&mut sampled.errors);
        rationale.append(&mut sampled.rationale);
    }
    // What the sensor reads at those points in the (reduced) state, and the zeros whose
    // 1 / q(s) the estimator is fed it through.
    let reading_maps = zero_filter::reading_maps(nf, &points);
    // (a factor that cannot be compensated is refused at `controller.zeros`, below)
    let compensated = zero_filter::compensated_zeros(nf, spec).unwrap_or_default();
    // `controller.backlash: plan`: the plan reads the second encoder (the motor's) itself.
    let planned = spec
        .backlash
        .as_ref()
        .is_some_and(|b| b.value == crate::model::BacklashLaw::Plan);
    let mut plan_errors = Vec::new();
    let gap_plan = if planned {
        gap_plan::design(
            model,
            nf,
            spec,
            &points,
            &mut plan_errors,
            (&mut rationale, &mut warnings),
        )
    } else {
        None
    };
    // A second sensor on another body, and what it reads at those points.
    let second = match second_reading::from_model(model, nf, &points, (delta, bandwidth)) {
        _ if planned => None,
        Ok(s) => s,
        Err((key, message)) => {
            let loc = model.sensors.get(1).map_or(spec.loc, |s| s.body.loc);
            errors.push(err(model, loc, key, message));
            None
        }
    };
    let second_failed = !planned && model.sensors.len() > 1 && second.is_none();
    let estimator = model
        .sensors
        .first()
        .filter(|_| !second_failed)
        .and_then(|sensor| {
            let loop_cx = estimated_loop::LoopContext {
                model,
                nf,
                spec,
                layer: (errors.is_empty() && sw.function.needs_width())
                    .then_some((&surface[..], beta / width)),
                bandwidth,
                modes,
                ts,
                estimates: &estimates,
                regressor: &regressor,
                input_regressor: &input_regressor,
                start,
                projection,
                at_points,
                reading: estimated_loop::ReadingPath {
                    maps: &reading_maps,
                    compensated: &compensated,
                    second: second.as_ref().map(|(s, m)| (s, &m[..])),
                },
                gap: gap.as_ref(),
            };
            let mut est_notes = Notes {
                trial,
                ..Notes::default()
            };
            let e = estimated_loop::estimator(&loop_cx, sensor, delta, &mut est_notes);
            errors.append(&mut est_notes.errors);
            warnings.append(&mut est_notes.warnings);
            rationale.append(&mut est_notes.rationale);
            e
        });
    let mut rattle = None;
    if let Some(g) = &gap {
        let observer = matches!(estimator, Some((EstimatorDesign::Observer(_), _)));
        let checked = !g.coefficients.is_empty()
            && !observer
            && (estimator.is_none()
                || estimated_loop::gap_checked(
                    g,
                    &estimated_loop::ReadingPath {
                        maps: &reading_maps,
                        compensated: &compensated,
                        second: second.as_ref().map(|(s, m)| (s, &m[..])),
                    },
                ));
        // Only a full-state design's line reads the loop on the exact state there.
        let state_loop = (estimator.is_none()
            && errors.is_empty()
            && sw.function.needs_width()
            && !g.coefficients.is_empty())
        .then(|| {
            let omega = modes.map_or(bandwidth, |(_, hi)| hi.max(bandwidth));
            let (i, r) = rules::state_loop_worst(
                &g.coefficients,
                (&surface, beta / width),
                start,
                ts,
                omega,
            );
            (g.places[i].clone(), r)
        });
        backlash::notes(
            model,
            g,
            (estimator.is_some(), checked),
            state_loop,
            (&mut rationale, &mut warnings),
        );
        // The limit cycle the gap leaves at rest, where the loop with the K-filters was
        // checked there. (The law on the exact state is left out: its derivatives of a train
        // in and out of contact are not a linear loop's, and its rattle is not this one.)
        if let (true, Some((EstimatorDesign::KFilter(kf), _))) = (
            !planned && checked && errors.is_empty() && sw.function.needs_width(),
            &estimator,
        ) {
            let omega = modes.map_or(bandwidth, |(_, hi)| hi.max(bandwidth));
            let loop_at = |f: &[f64], g: f64, second: Option<&[f64]>| {
                estimated_loop::estimated_loop_matrix(
                    kf,
                    &surface,
                    beta / width,
                    ts,
                    f,
                    g,
                    start.0,
                    start.1,
                    omega,
                    (&[1.0], &[]),
                    second.filter(|_| kf.second.is_some()),
                )
                .map(|l| (l.closed, Some(l.u)))
            };
            rattle = backlash::rattle(model, nf, g, &loop_at, omega, ts);
            if let Some(r) = &rattle {
                backlash::rattle_warning(model, g, r, &mut warnings);
            }
        }
    }
    // The estimates' projection box, where the loop with the filters narrowed it.
    let mut estimator = estimator.map(|(e, narrowed)| {
        for (est, (lo, hi)) in estimates.iter_mut().zip(narrowed.into_iter().flatten()) {
            est.lo = lo;
            est.hi = hi;
        }
        e
    });
    // `controller.adaptation.hold`: every estimate's box the point it starts at.
    if spec.adaptation.hold.as_ref().is_some_and(|h| h.value) {
        for e in estimates.iter_mut() {
            e.lo = e.initial;
            e.hi = e.initial;
        }
        rationale.push(Choice::new(
            HELD_ESTIMATE_BOX,
            "at their initial values",
            "controller.adaptation.hold: the projection keeps every estimate at its start, and \
             the generated step has no adaptation update; with sensors the K-filters are one \
             filter whose state is the estimate (docs/method.md 3.6)",
        ));
    }
    // Estimates held at their start (their box a point, or none to adapt): the K-filters are
    // one filter of the estimate itself, whose rounding does not cancel (`kfilter::Held`).
    if let (Some(EstimatorDesign::KFilter(kf)), true) =
        (estimator.as_mut(), held_at_start(projection, &estimates))
        && let Err(e) = kf.hold(&start_f, start_g)
    {
        let loc = model
            .sensors
            .first()
            .map_or(spec.sample_time.loc, |s| s.body.loc);
        errors.push(err(model, loc, "controller.estimator", e));
    }
    if let Some(EstimatorDesign::KFilter(kf)) = &estimator
        && let (Some(s), Some(h)) = (&kf.second, kf.held.as_ref().and_then(|h| h.second.as_ref()))
    {
        let terms: Vec<String> = s
            .map
            .iter()
            .enumerate()
            .filter(|(_, m)| **m != 0.0)
            .map(|(i, m)| format!("{} {}", short(*m), nf.states[i]))
            .collect();
        let gain: Vec<String> = h.gain.iter().map(|g| short(*g)).collect();
        let poles: Vec<String> = kf
            .held
            .as_deref()
            .and_then(|held| second_reading::poles(held, ts))
            .unwrap_or_default()
            .iter()
            .map(|&(re, im)| rules::show_root(re, im))
            .collect();
        rationale.push(Choice::new(
            "estimator with both readings",
            format!("poles {}", poles.join(", ")),
            "the steady-state Kalman filter of the nominal train (at the held estimates) with both \
             readings, in place of the K-filters' (the `estimator` line): process noise \
             an input torque of intensity delta_d and a drifting input disturbance, measurement \
             noise each encoder's step^2 / 12 and the second reading's mismatch^2 (docs/method.md \
             3.6)",
        ));
        // A reading its map leaves off by this many of its counts adds next to nothing.
        if s.resolution > 0.0 && s.mismatch > SECOND_READING_COUNTS * s.resolution {
            let loc = model.sensors.get(1).map_or(spec.loc, |x| x.body.loc);
            warnings.push(err(
                model,
                loc,
                "sensors",
                format!(
                    "the second sensor `{}` reads its body's angle, which the train's linear part \
                     maps to the output's state, off by up to {} rad over the parameter box, the \
                     declared torques and `backlash` ({} of its counts): its reading barely \
                     corrects the estimate; it counts where the parts between it and the output \
                     are known (their stiffness and inertia, not only the motor's)",
                    s.body,
                    short(s.mismatch),
                    (s.mismatch / s.resolution).round()
                ),
            ));
        }
        rationale.push(Choice::new(
            "second sensor",
            format!("`{}` = {}", s.body, terms.join(" + ")),
            format!(
                "its angle in the law's state at the nominal parameters (through the train's \
                 linear part), off by up to {} {} over the box (a sine at the bandwidth), the \
                 declared torques' twist and `backlash`; its reading corrects the estimate with \
                 the gain ({})",
                short(s.mismatch),
                model.motion_of(&s.body).position(),
                gain.join(", ")
            ),
        ));
    }
    let reference_filter = reference_filter::from_spec(model, spec, n, &mut errors, &mut rationale);
    let zero_filter =
        zero_filter::from_spec(model, nf, spec, (estimator.is_some(), ts), &mut errors);
    // With the gap plan, the adaptive law is designed beside it but not run: where its own
    // checks refuse it (its estimator, its loops), the plan stands, and they are warnings.
    if gap_plan.is_some() && plan_errors.is_empty() && errors.iter().all(adaptive_law_only) {
        for mut e in errors.drain(..) {
            e.message = format!(
                "the adaptive law, which `backlash: plan` designs but does not run, is refused: {}",
                e.message
            );
            warnings.push(e);
        }
    }
    errors.append(&mut plan_errors);
    if !errors.is_empty() {
        return Err(ModelErrors::new(errors));
    }
    warnings.extend(motion_warnings(model));
    if let Some(w) = gap_plan
        .as_ref()
        .and_then(|g| coarse_motor_encoder(model, g))
    {
        warnings.push(w);
    }
    Ok(Design {
        model: model.name.value.clone(),
        output_motion: model.output_motion(),
        order: n,
        surface,
        beta,
        switching: spec.switching.function,
        width,
        sample_time: ts,
        actuator_limit: spec.actuator_limit.as_ref().map(|l| l.value),
        fault_output: spec.fault_output,
        saturation_fault_samples: spec
            .saturation_fault_after
            .as_ref()
            .map(|t| (t.value / ts).ceil().clamp(1.0, f64::from(u32::MAX - 1)) as u32),
        layer_fault_samples: spec
            .layer_fault_after
            .as_ref()
            .filter(|_| sw.function.needs_width())
            .map(|t| (t.value / ts).ceil().clamp(1.0, f64::from(u32::MAX - 1)) as u32),
        sigma,
        projection,
        structure: ad.structure,
        known_f,
        known_g,
        estimates,
        regressor,
        input_regressor,
        gain,
        g_bounds: (g.interval.lo(), g.interval.hi()),
        rationale,
        warnings,
        estimator,
        reference_filter,
        zero_filter,
        relative_degree: nf.relative_degree(),
        rattle,
        gap_plan,
    })
}
