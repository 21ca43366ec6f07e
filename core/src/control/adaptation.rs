//! The adaptation's numbers (docs/method.md, sections 3.2 and 3.6): the estimates and their
//! regressors in the structure the model asks for, where they start, and the gain Gamma, given
//! or chosen from the convergence time.

use super::physical::{round3, sig};
use super::{
    CONVERGENCE_TIME_CONSTANTS, Choice, Estimate, OUTPUT_FEEDBACK_CONVERGENCE_TIME_CONSTANTS, err,
    regressor_amplitude, short,
};
use crate::model::{ControllerSpec, EstimatorKind, Gain, Model, ModelError, Structure};
use crate::reduce::NormalForm;
use nalgebra::DMatrix;

/// The estimates and the regressor form of theta_f, theta_g in them (the law of `super`):
/// theta_f = known_f + sum_j rho_j regressor_j, theta_g = known_g + sum_j rho_j input_regressor_j.
pub(super) struct Regression {
    pub(super) known_f: Vec<f64>,
    pub(super) known_g: f64,
    pub(super) estimates: Vec<Estimate>,
    pub(super) regressor: Vec<Vec<f64>>,
    pub(super) input_regressor: Vec<f64>,
    /// How many estimates `adaptation.gain` covers: all of them, less theta_g's in
    /// `per_coefficient` (its gain is `adaptation.gamma`).
    pub(super) f_count: usize,
}

/// The estimates and regressors of `controller.adaptation.structure`, each estimate at its
/// nominal value (see [`initial`]); a lumped unknown that is 0 at nominal is refused.
pub(super) fn regression(
    model: &Model,
    nf: &NormalForm,
    spec: &ControllerSpec,
    errors: &mut Vec<ModelError>,
) -> Regression {
    let n = nf.order;
    let g = &nf.theta_g;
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
    Regression {
        known_f,
        known_g,
        estimates,
        regressor,
        input_regressor,
        f_count,
    }
}

/// `controller.adaptation.initial`: each named estimate starts there, inside its box.
pub(super) fn initial(
    model: &Model,
    spec: &ControllerSpec,
    estimates: &mut [Estimate],
    errors: &mut Vec<ModelError>,
) {
    let ad = &spec.adaptation;
    let m = estimates.len();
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
}

/// Gamma: given (`adaptation.gain`, `adaptation.gamma`), or chosen so that each estimate's
/// error decays with the convergence time on the design motion; `beta`, `layer` the switching
/// gain and the boundary layer's width.
pub(super) fn gain(
    model: &Model,
    nf: &NormalForm,
    spec: &ControllerSpec,
    r: &Regression,
    (beta, layer, bandwidth, ts): (f64, f64, f64, f64),
    errors: &mut Vec<ModelError>,
    rationale: &mut Vec<Choice>,
) -> Vec<Vec<f64>> {
    let g = &nf.theta_g;
    let ad = &spec.adaptation;
    let (estimates, regressor, input_regressor, f_count) =
        (&r.estimates, &r.regressor, &r.input_regressor, r.f_count);
    let m = estimates.len();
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
             follows sin({} t) {}: each estimate's error then decays with time constant T_a inside the layer{}",
            sig(bandwidth),
            model.output_motion().position(),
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
    gain
}

/// theta_f, theta_g at the initial estimates: where the controller starts (nominal unless
/// `adaptation.initial` moves them), in the order the estimates' terms are summed.
pub(super) fn start_coefficients(
    known_f: &[f64],
    known_g: f64,
    estimates: &[Estimate],
    regressor: &[Vec<f64>],
    input_regressor: &[f64],
) -> (Vec<f64>, f64) {
    let values = estimates.iter().map(|e| e.initial);
    offset_coefficients((known_f, known_g), values, regressor, input_regressor)
}

/// theta_f, theta_g of `base` moved by each estimate's `moves` along its regressor:
/// base + sum_j moves_j (regressor_j, input_regressor_j), the terms summed in the estimates'
/// order.
pub(super) fn offset_coefficients(
    (base_f, base_g): (&[f64], f64),
    moves: impl IntoIterator<Item = f64>,
    regressor: &[Vec<f64>],
    input_regressor: &[f64],
) -> (Vec<f64>, f64) {
    let mut f = base_f.to_vec();
    let mut g = base_g;
    for ((d, row), ir) in moves.into_iter().zip(regressor).zip(input_regressor) {
        for (fi, r) in f.iter_mut().zip(row) {
            *fi += d * r;
        }
        g += d * ir;
    }
    (f, g)
}
