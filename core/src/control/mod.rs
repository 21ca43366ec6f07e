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

mod estimated_loop;
mod estimator;
pub mod kfilter;
mod physical;
mod reference;
pub mod reference_filter;
mod rules;
mod surface;
pub mod zero_filter;

pub use estimator::{EstimatorDesign, Observer, design_observer, error_radius};

pub use estimated_loop::{estimated_loop_radius, observer_loop_radius};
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
    FAULT_NONFINITE_ESTIMATE, FAULT_NONFINITE_INPUT, FAULT_NONFINITE_OUTPUT, FAULT_SATURATED,
    FAULT_SATURATED_LONG, ReferenceController, project,
};
pub use surface::{coefficients_from_poles, eigenvalues, is_hurwitz, roots};

use crate::model::{
    EstimatorKind, FaultOutput, Gain, Loc, Model, ModelError, ModelErrors, Projection, Structure,
    Surface, SwitchFunction,
};
use crate::reduce::NormalForm;
use nalgebra::DMatrix;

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
}

impl Design {
    /// The length of the controller's measurement: the state (n values), or with an estimator
    /// the one sensor reading.
    pub fn inputs(&self) -> usize {
        if self.estimator.is_some() {
            1
        } else {
            self.order
        }
    }
}

/// The largest |p| Ts a surface pole p may have: beyond it the sampled law (updated once per
/// sample, u held) no longer approximates the continuous surface dynamics, and the loop loses
/// the sliding mode or diverges.
pub const MAX_POLE_SAMPLE_PRODUCT: f64 = 0.5;

/// The estimator's bandwidth, when not given, as a multiple of the tracking bandwidth.
pub const ESTIMATOR_BANDWIDTHS: f64 = 3.0;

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

pub(super) fn err(model: &Model, loc: Loc, key: &str, msg: impl Into<String>) -> ModelError {
    ModelError::new(model.file.clone(), loc, key, msg)
}

/// Designs the controller of `model` from its normal form; `projection` overrides the model's.
pub fn design(
    model: &Model,
    nf: &NormalForm,
    projection: Option<Projection>,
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
        errors: Vec::new(),
        warnings: Vec::new(),
        rationale: Vec::new(),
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

    // Estimates and regressors.
    let ad = &spec.adaptation;
    let mut known_f = vec![0.0; n];
    let mut known_g = 0.0;
    let mut estimates = Vec::new();
    let mut regressor: Vec<Vec<f64>> = Vec::new();
    let mut input_regressor = Vec::new();
    let mut f_count = 0usize;
    match ad.structure {
        Structure::PerCoefficient => {
            for (i, c) in nf.theta_f.iter().enumerate() {
                if c.known {
                    known_f[i] = c.nominal;
                } else {
                    estimates.push(Estimate {
                        name: format!("theta_f{}", i + 1),
                        initial: c.nominal,
                        nominal: c.nominal,
                        lo: c.interval.lo(),
                        hi: c.interval.hi(),
                        scale: 1.0,
                    });
                    let mut phi = vec![0.0; n];
                    phi[i] = 1.0;
                    regressor.push(phi);
                    input_regressor.push(0.0);
                    f_count += 1;
                }
            }
            if g.known {
                known_g = g.nominal;
            } else {
                estimates.push(Estimate {
                    name: "theta_g".into(),
                    initial: g.nominal,
                    nominal: g.nominal,
                    lo: g.interval.lo(),
                    hi: g.interval.hi(),
                    scale: 1.0,
                });
                regressor.push(vec![0.0; n]);
                input_regressor.push(1.0);
            }
        }
        Structure::Lumped => {
            for (i, c) in nf.theta_f.iter().enumerate() {
                known_f[i] = c.constant.1;
            }
            known_g = g.constant.1;
            for (j, l) in nf.lumped.iter().enumerate() {
                let scale = l.nominal;
                if !(scale.is_finite() && scale != 0.0) {
                    errors.push(err(
                        model,
                        spec.loc,
                        "controller.adaptation",
                        format!("the lumped unknown {} = {} is 0 at the nominal parameters, so it cannot be normalised; use structure: per_coefficient", l.name, l.expr),
                    ));
                    continue;
                }
                let (a, b) = (l.interval.lo() / scale, l.interval.hi() / scale);
                estimates.push(Estimate {
                    name: l.name.clone(),
                    initial: 1.0,
                    nominal: 1.0,
                    lo: a.min(b),
                    hi: a.max(b),
                    scale,
                });
                let mut phi = vec![0.0; n];
                for (i, c) in nf.theta_f.iter().enumerate() {
                    for (jj, _, k) in &c.lumped {
                        if *jj == j {
                            phi[i] = scale * k;
                        }
                    }
                }
                regressor.push(phi);
                let gk = g.lumped.iter().find(|t| t.0 == j).map_or(0.0, |t| t.2);
                input_regressor.push(scale * gk);
                f_count += 1;
            }
        }
    }
    let m = estimates.len();

    // Initial estimates.
    for (name, v) in &ad.initial {
        match estimates.iter_mut().find(|e| e.name == *name) {
            // The box is where the parameter ranges put the estimate (and the projection keeps
            // it): a start outside it contradicts the ranges, and the first projected update
            // would move it.
            Some(e) if !(e.lo..=e.hi).contains(&v.value) => {
                let sign = if name == "theta_g" && e.lo > 0.0 {
                    "; theta_g divides the control law and is positive over the ranges"
                } else if name == "theta_g" && e.hi < 0.0 {
                    "; theta_g divides the control law and is negative over the ranges"
                } else {
                    ""
                };
                errors.push(err(
                    model,
                    v.loc,
                    &format!("controller.adaptation.initial.{name}"),
                    format!(
                        "the initial estimate {name} = {} lies outside its box [{}, {}] (where \
                         the parameter ranges put it{}){sign}; give a value inside the box",
                        short(v.value),
                        short(e.lo),
                        short(e.hi),
                        if e.scale == 1.0 {
                            String::new()
                        } else {
                            format!(", as a ratio to its nominal value {}", short(e.scale))
                        }
                    ),
                ));
            }
            Some(e) => e.initial = v.value,
            None => errors.push(err(
                model,
                v.loc,
                &format!("controller.adaptation.initial.{name}"),
                format!(
                    "`{name}` is not an estimate of this design; the estimates are: {}",
                    if m == 0 {
                        "none".to_owned()
                    } else {
                        estimates
                            .iter()
                            .map(|e| e.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    }
                ),
            )),
        }
    }

    // Gains: given, or chosen from the convergence time on the design motion.
    let constants = if model.sensors.is_empty() {
        CONVERGENCE_TIME_CONSTANTS
    } else {
        OUTPUT_FEEDBACK_CONVERGENCE_TIME_CONSTANTS
    };
    let ta = ad
        .convergence_time
        .as_ref()
        .map_or(constants / bandwidth, |t| t.value);
    if let Some(t) = &ad.convergence_time
        && t.value < 10.0 * ts
    {
        errors.push(err(
            model,
            t.loc,
            "controller.adaptation.convergence_time",
            format!(
                "a convergence time of {} s is shorter than 10 sample times ({} s): the estimates \
                 cannot settle faster than the sampled boundary layer, and the update would overshoot",
                sig(t.value),
                sig(10.0 * ts)
            ),
        ));
    }
    let chosen: Vec<f64> = (0..m)
        .map(|j| {
            let amp = regressor_amplitude(nf, bandwidth, &regressor[j], input_regressor[j]);
            round3(beta / (layer * ta * amp * amp))
        })
        .collect();
    if (ad.gain.is_none() || (ad.structure == Structure::PerCoefficient && ad.gamma.is_none()))
        && m > 0
    {
        let names: Vec<String> = estimates
            .iter()
            .zip(&chosen)
            .map(|(e, g)| format!("{} {}", e.name, sig(*g)))
            .collect();
        rationale.push(Choice::new(
            "adaptation time T_a",
            format!("{} s", sig(ta)),
            match &ad.convergence_time {
                Some(_) => "given (controller.adaptation.convergence_time)".to_owned(),
                None if model.sensors.is_empty() => {
                    format!("{CONVERGENCE_TIME_CONSTANTS} / bandwidth")
                }
                None => format!(
                    "{OUTPUT_FEEDBACK_CONVERGENCE_TIME_CONSTANTS} / bandwidth: ten times the \
                     full-state default, the gradient running on the estimated state"
                ),
            },
        ));
        rationale.push(Choice::new(
            "adaptation gains (chosen)",
            names.join(", "),
            format!(
                "Gamma_jj = beta / (phi T_a Phi_j^2), Phi_j the regressor's amplitude when the nominal train \
                 follows sin({} t) rad: each estimate's error then decays with time constant T_a inside the layer{}",
                sig(bandwidth),
                if model.sensors.is_empty() || spec.estimator.kind != EstimatorKind::KFilter {
                    ""
                } else {
                    " on the exact state; from the sensor the K-filters' disturbance estimate absorbs most of \
                     the parameter error first, and the estimates barely move (docs/method.md 3.6)"
                }
            ),
        ));
        if !(beta.is_finite() && layer.is_finite() && layer > 0.0) {
            // Reported where beta or the layer was chosen; no gain follows from them.
        } else if let Some(j) = chosen.iter().position(|g| !(g.is_finite() && *g > 0.0)) {
            errors.push(err(
                model,
                spec.loc,
                "controller.adaptation.gain",
                format!(
                    "no usable adaptation gain for `{}` follows from a convergence time of {} s (it \
                     comes out as {}); give `adaptation.gain`",
                    estimates[j].name,
                    sig(ta),
                    sig(chosen[j])
                ),
            ));
        }
    }
    let gain_key = "controller.adaptation.gain";
    let gl = ad.gain.as_ref().map_or(spec.loc, |g| g.loc);
    let fmat: Option<DMatrix<f64>> = match ad.gain.as_ref().map(|g| &g.value) {
        None if chosen.iter().any(|g| !(g.is_finite() && *g > 0.0)) => None,
        None => Some(DMatrix::from_fn(f_count, f_count, |i, j| {
            if i == j { chosen[i] } else { 0.0 }
        })),
        Some(Gain::Scalar(x)) => Some(DMatrix::identity(f_count, f_count) * *x),
        Some(Gain::Diagonal(d)) if d.len() == f_count => Some(DMatrix::from_diagonal(
            &nalgebra::DVector::from_vec(d.clone()),
        )),
        Some(Gain::Matrix(rows))
            if rows.len() == f_count && rows.iter().all(|r| r.len() == f_count) =>
        {
            Some(DMatrix::from_fn(f_count, f_count, |i, j| rows[i][j]))
        }
        Some(other) => {
            let got = match other {
                Gain::Diagonal(d) => format!("{} diagonal entries", d.len()),
                Gain::Matrix(r) => format!("a {}-row matrix", r.len()),
                Gain::Scalar(_) => String::new(),
            };
            errors.push(err(
                model,
                gl,
                gain_key,
                format!("the gain must be a scalar, {f_count} diagonal entries or a {f_count}x{f_count} matrix (one per adapted coefficient), not {got}"),
            ));
            None
        }
    };
    if ad.gain.is_some() {
        rationale.push(Choice::new(
            "adaptation gain",
            "as given",
            "given (controller.adaptation.gain)",
        ));
    }
    let mut gain = vec![vec![0.0; m]; m];
    if let Some(f) = fmat {
        let sym = (0..f_count).all(|i| {
            (0..f_count).all(|j| (f[(i, j)] - f[(j, i)]).abs() <= 1e-12 * f[(i, j)].abs().max(1.0))
        });
        if !sym {
            errors.push(err(model, gl, gain_key, "the gain matrix is not symmetric"));
        } else if f_count > 0 && f.clone().cholesky().is_none() {
            let mut ev: Vec<f64> = f.symmetric_eigenvalues().iter().copied().collect();
            ev.sort_by(f64::total_cmp);
            errors.push(err(
                model,
                gl,
                gain_key,
                format!(
                    "the gain matrix is not positive definite: its eigenvalues are {}",
                    ev.iter()
                        .map(|x| format!("{x:.6}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            ));
        }
        for i in 0..f_count {
            for j in 0..f_count {
                gain[i][j] = f[(i, j)];
            }
        }
    }
    if ad.structure == Structure::PerCoefficient && !g.known {
        match &ad.gamma {
            Some(gm) if gm.value > 0.0 && gm.value.is_finite() => gain[m - 1][m - 1] = gm.value,
            Some(gm) => errors.push(err(
                model,
                gm.loc,
                "controller.adaptation.gamma",
                format!("gamma must be positive, not {}", gm.value),
            )),
            None => gain[m - 1][m - 1] = chosen[m - 1],
        }
    }
    let sigma = ad.sigma.as_ref().map_or(0.0, |s| s.value);
    // The coefficients the controller starts from (the initial estimates, nominal unless
    // `adaptation.initial` moves them): the linear checks of the loop are made there.
    let mut start_f = known_f.clone();
    let mut start_g = known_g;
    for ((e, row), ir) in estimates.iter().zip(&regressor).zip(&input_regressor) {
        for (sf, r) in start_f.iter_mut().zip(row) {
            *sf += e.initial * r;
        }
        start_g += e.initial * ir;
    }
    let start = (&start_f[..], start_g);
    if errors.is_empty() && sw.function.needs_width() {
        let mut sampled = Notes {
            errors: Vec::new(),
            warnings: Vec::new(),
            rationale: Vec::new(),
        };
        rules::sampled_loop_check(
            model,
            nf,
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
    let estimator = match model.sensors.first() {
        // The filters model a train without zeros; the anti-resonances of the part beyond an
        // inner output dominate what its sensor reads (a motor encoder on a collocated train
        // tracked this way lost its loop), so they are refused rather than left to mislead.
        Some(sensor) if nf.internal.is_some() => {
            errors.push(err(
                model,
                sensor.body.loc,
                "sensors",
                format!(
                    "the estimator models y / u without zeros, and `{}` inside the chain sees the anti-resonances of the part beyond it ({}): the K-filters would estimate the wrong state; measure the far end of the chain, or simulate without `sensors` (the state given)",
                    sensor.body.value,
                    nf.internal.as_ref().map_or(String::new(), |z| z.bodies.join(", "))
                ),
            ));
            None
        }
        Some(sensor) => {
            let q = sensor.resolution();
            let from = &sensor.body.value;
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
            };
            let designed = match spec.estimator.kind {
                EstimatorKind::KFilter => {
                    let mut loop_notes = Notes::default();
                    let k = estimated_loop::kfilter(&loop_cx, sensor, (delta, q), &mut loop_notes);
                    errors.append(&mut loop_notes.errors);
                    rationale.append(&mut loop_notes.rationale);
                    k.map(EstimatorDesign::KFilter)
                }
                EstimatorKind::Observer => {
                    let bw = spec
                        .estimator
                        .bandwidth
                        .unwrap_or(ESTIMATOR_BANDWIDTHS * bandwidth);
                    design_observer(nf, bw, ts, q)
                        .map(|o| {
                            let mut loop_notes = Notes::default();
                            estimated_loop::observer_check(&loop_cx, &o, sensor, &mut loop_notes);
                            warnings.append(&mut loop_notes.warnings);
                            rationale.push(Choice::new(
                                "estimator",
                                format!(
                                    "observer at {} rad/s, error radius {:.6}",
                                    sig(bw),
                                    error_radius(&o)
                                ),
                                format!(
                                    "from `{from}` alone; every eigenvalue of the nominal estimation \
                                     error at exp(-bandwidth Ts) (controller.estimator.bandwidth, \
                                     default {ESTIMATOR_BANDWIDTHS} x the tracking bandwidth)"
                                ),
                            ));
                            EstimatorDesign::Observer(o)
                        })
                        .ok_or_else(|| Some("the observer's numbers overflow f64".to_owned()))
                }
            };
            match designed {
                Ok(e) => Some(e),
                // Refused with its own error already.
                Err(None) => None,
                Err(Some(reason)) => {
                    errors.push(err(
                        model,
                        sensor.body.loc,
                        "sensors",
                        format!("no estimator can be designed from `{from}`: {reason}"),
                    ));
                    None
                }
            }
        }
        None => None,
    };
    let reference_filter = match &spec.reference_filter {
        Some(b) if b.value * ts > MAX_POLE_SAMPLE_PRODUCT => {
            errors.push(err(
                model,
                b.loc,
                "controller.reference_filter.bandwidth",
                format!(
                    "a reference filter at {} rad/s is too fast for the sample time {} s: keep \
                     bandwidth x Ts at or below {MAX_POLE_SAMPLE_PRODUCT}",
                    sig(b.value),
                    sig(ts)
                ),
            ));
            None
        }
        Some(b) => match reference_filter::design(n, b.value, ts) {
            Ok(f) => {
                rationale.push(Choice::new(
                    "reference filter",
                    format!("{} poles at -{} rad/s", n + 1, sig(b.value)),
                    "given (controller.reference_filter): the set-point's w .. w^(n)".to_owned(),
                ));
                Some(f)
            }
            Err(reason) => {
                errors.push(err(
                    model,
                    b.loc,
                    "controller.reference_filter.bandwidth",
                    reason,
                ));
                None
            }
        },
        None => None,
    };
    let zero_filter = match &spec.zeros {
        Some(z) if z.value == crate::model::ZeroHandling::Compensate && nf.zero_count() > 0 => {
            match zero_filter::design(n, &zero_polynomial(nf)) {
                Ok(f) => Some(f),
                Err(reason) => {
                    errors.push(err(model, z.loc, "controller.zeros", reason));
                    None
                }
            }
        }
        _ => None,
    };
    if !errors.is_empty() {
        return Err(ModelErrors::new(errors));
    }
    Ok(Design {
        model: model.name.value.clone(),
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
    })
}

/// q(s) = N(s) / N(0) at the nominal parameters, lowest degree first (q_0 = 1): the factors
/// 1 - s / z of the damped couplings' zeros times the polynomial of the part beyond an inner
/// output, divided by its value at 0.
fn zero_polynomial(nf: &NormalForm) -> Vec<f64> {
    let mul = |a: &[f64], b: &[f64]| {
        let mut out = vec![0.0; a.len() + b.len() - 1];
        for (i, x) in a.iter().enumerate() {
            for (j, y) in b.iter().enumerate() {
                out[i + j] += x * y;
            }
        }
        out
    };
    let mut q = vec![1.0];
    for z in &nf.zeros {
        q = mul(&q, &[1.0, -1.0 / z.nominal]);
    }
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
