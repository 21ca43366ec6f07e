//! The plant of a scenario: what of the model and the derivation it depends on, kept so that a
//! set-up can rebuild it for other true parameter values without the model or a new design.
//!
//! Adding a plant: its file in `sim/`, its export in `sim/mod.rs`, and a variant of
//! [`PlantRecipe`] here (its recipe from the model, and how it is built from a [`Truth`]).

use super::truth::Truth;
use crate::expr::Expr;
use crate::model::{Backlash, Coulomb, PlantKind, Scenario};
use crate::reduce::{Derivation, LinearSystem, ReducedTrain};
use crate::sim::{Coef, LinearPlant, Link, NormalFormPlant, PhysicalTrain, Plant, TrainParams};
use std::sync::Arc;

/// A plant shared by the set-ups of a sweep.
type SharedPlant = Arc<dyn Plant + Send + Sync>;

/// Why a plant could not be built: the scenario key to blame and a lower-case message.
pub(crate) type PlantError = (&'static str, String);

/// Everything a scenario's plant depends on besides the true parameter values.
#[derive(Clone, Debug)]
pub(crate) enum PlantRecipe {
    /// The normal form with true coefficients.
    NormalForm {
        /// The coefficient expressions theta_f.
        theta_f: Vec<Expr>,
        /// The input gain expression theta_g.
        theta_g: Expr,
    },
    /// The equations of motion of an `equations:` model.
    Linear(LinearSystem),
    /// The physical train with the scenario's backlash and Coulomb friction.
    Physical {
        /// The reduced train.
        train: ReducedTrain,
        /// Dead-zone backlash per coupling.
        backlash: Vec<Backlash>,
        /// Coulomb friction per body.
        coulomb: Vec<Coulomb>,
        /// The body a second sensor reads (`sensors[1]`).
        second: Option<String>,
        /// The order the controller measures (the design's; below the train's own where a
        /// scenario's `compliance` adds modes).
        measured: usize,
    },
}

impl PlantRecipe {
    /// The recipe of scenario `sc`'s plant.
    pub(crate) fn new(
        model: &crate::model::Model,
        sc: &Scenario,
        d: &Derivation,
        second: Option<&str>,
    ) -> Result<PlantRecipe, PlantError> {
        let nf = &d.normal_form;
        if !sc.compliance.is_empty() && nf.zero_count() > 0 {
            return Err((
                "compliance",
                format!(
                    "this train's y / u has {} zeros, and the design's state is the reduced \
                     form's, which a train with more modes does not give; compliance is \
                     simulated on trains without zeros",
                    nf.zero_count()
                ),
            ));
        }
        if let Some(body) = second
            && !(sc.plant == PlantKind::Physical && d.train.is_some())
        {
            return Err((
                "plant",
                format!(
                    "the second sensor reads `{body}`, a body of the physical train: simulate it \
                     with `plant: physical`"
                ),
            ));
        }
        Ok(match sc.plant {
            PlantKind::NormalForm if nf.zero_count() > 0 => {
                return Err((
                    "plant",
                    format!(
                        "the normal-form plant has no zeros, and this train's y / u has {}: it would not be the train; use `plant: physical`",
                        nf.zero_count()
                    ),
                ));
            }
            PlantKind::NormalForm => PlantRecipe::NormalForm {
                theta_f: nf.theta_f.iter().map(|c| c.expr.clone()).collect(),
                theta_g: nf.theta_g.expr.clone(),
            },
            // The equations plant reports y's own derivatives (C A^k z), which are not the
            // reduced form's state when y / u has zeros.
            PlantKind::Physical if d.train.is_none() && nf.zero_count() > 0 => {
                return Err((
                    "plant",
                    format!(
                        "y / u has {} zeros, and an `equations` plant measures y's own derivatives, not the reduced form's state the design needs; describe the plant as a `train`",
                        nf.zero_count()
                    ),
                ));
            }
            PlantKind::Physical if d.train.is_none() => match &d.linear {
                Some(lin) => PlantRecipe::Linear(lin.clone()),
                None => {
                    return Err((
                        "plant",
                        "`plant: physical` needs equations of at most second order in each coordinate"
                            .into(),
                    ));
                }
            },
            PlantKind::Physical => match &d.train {
                Some(train) => PlantRecipe::Physical {
                    train: if sc.compliance.is_empty() {
                        train.clone()
                    } else {
                        let elastic: Vec<(usize, f64)> = sc
                            .compliance
                            .iter()
                            .map(|c| (c.coupling.value, c.stiffness))
                            .collect();
                        crate::reduce::compliant_train(model, &elastic)
                            .map_err(|e| ("compliance", e))?
                    },
                    measured: nf.order,
                    backlash: sc.backlash.clone(),
                    coulomb: sc.coulomb.clone(),
                    second: second.map(str::to_owned),
                },
                None => return Err(("plant", "`plant: physical` needs a train model".into())),
            },
        })
    }

    /// Why `plant`, built from this recipe, cannot be measured by a controller of order `n`.
    pub(crate) fn order_error(&self, plant: &dyn Plant, n: usize) -> Option<String> {
        // The equations are measured as y, y', ...: their order must be the normal form's.
        (matches!(self, PlantRecipe::Linear(_)) && plant.order() != n).then(|| {
            format!(
                "the equations have order {} but the normal form has order {n}: the physical plant cannot be measured as the controller expects",
                plant.order()
            )
        })
    }

    /// The plant at the true values `truth`.
    pub(crate) fn build(&self, truth: &Truth) -> Result<SharedPlant, PlantError> {
        match self {
            PlantRecipe::NormalForm { theta_f, theta_g } => {
                let p = normal_form_plant(theta_f, theta_g, truth).map_err(|e| ("truth", e))?;
                Ok(Arc::new(p))
            }
            PlantRecipe::Linear(lin) => {
                constant_truth(truth)?;
                Ok(Arc::new(
                    linear_plant(lin, truth).map_err(|e| ("plant", e))?,
                ))
            }
            PlantRecipe::Physical {
                train,
                backlash,
                coulomb,
                second,
                measured,
            } => {
                constant_truth(truth)?;
                let mut p = physical_train(train, backlash, coulomb, truth)?;
                if 2 * train.coordinates.len() != *measured {
                    p = p
                        .with_measured_order(*measured)
                        .map_err(|e| ("compliance", e))?;
                }
                if let Some(body) = second {
                    let (k, g) = train
                        .body(body)
                        .ok_or(("plant", format!("`{body}` is not a body of the train")))?;
                    let g = g
                        .eval(&|s| truth.value(s, 0.0))
                        .map_err(|e| ("truth", format!("the gear ratio of `{body}`: {e}")))?;
                    p = p.with_second_reading(k, g);
                }
                Ok(Arc::new(p))
            }
        }
    }
}

/// A physical plant takes constant parameter values.
fn constant_truth(truth: &Truth) -> Result<(), PlantError> {
    if truth.time_varying() {
        return Err((
            "truth",
            "the physical plant takes constant true parameter values; time functions need `plant: normal_form`"
                .into(),
        ));
    }
    Ok(())
}

/// The normal form plant with the true parameters.
fn normal_form_plant(
    theta_f: &[Expr],
    theta_g: &Expr,
    truth: &Truth,
) -> Result<NormalFormPlant, String> {
    let truth = Arc::new(truth.clone());
    let coef = |e: &Expr| -> Coef {
        if e.symbols().iter().any(|s| truth.varies(s)) {
            let e = e.clone();
            let truth = Arc::clone(&truth);
            Coef::func(move |t| e.eval(&|s: &str| truth.value(s, t)).unwrap_or(f64::NAN))
        } else {
            Coef::Const(e.eval(&|s: &str| truth.value(s, 0.0)).unwrap_or(f64::NAN))
        }
    };
    let f = theta_f.iter().map(coef).collect();
    NormalFormPlant::new(f, coef(theta_g)).map_err(|e| e.to_string())
}

/// The equations of motion at the true (constant) parameter values.
fn linear_plant(lin: &LinearSystem, truth: &Truth) -> Result<LinearPlant, String> {
    let value = |s: &str| truth.value(s, 0.0);
    let ev = |e: &Expr| e.eval(&value).map_err(|x| x.to_string());
    let ev_m = |rows: &Vec<Vec<Expr>>| -> Result<Vec<Vec<f64>>, String> {
        rows.iter().map(|r| r.iter().map(ev).collect()).collect()
    };
    let b: Vec<f64> = lin.input.iter().map(ev).collect::<Result<_, _>>()?;
    LinearPlant::new(
        &ev_m(&lin.mass)?,
        &ev_m(&lin.damping)?,
        &ev_m(&lin.stiffness)?,
        &b,
        lin.output,
    )
    .map_err(|e| e.to_string())
}

/// The physical train at the true (constant) parameter values, with backlash and Coulomb
/// friction.
fn physical_train(
    train: &ReducedTrain,
    backlash: &[Backlash],
    coulomb: &[Coulomb],
    truth: &Truth,
) -> Result<PhysicalTrain, PlantError> {
    let mut params = train_params(train, &|s| truth.value(s, 0.0)).map_err(|e| ("truth", e))?;
    for b in backlash {
        match params
            .links
            .iter_mut()
            .zip(&train.links)
            .find(|(_, rl)| rl.coupling == b.coupling.value)
        {
            Some((l, _)) => l.backlash = b.width,
            None => {
                return Err((
                    "backlash",
                    format!(
                        "coupling {} is not an elastic coupling of the train",
                        b.coupling.value
                    ),
                ));
            }
        }
    }
    for c in coulomb {
        if let Some((k, g)) = train.body(&c.body.value) {
            let g = g.eval(&|s| truth.value(s, 0.0)).unwrap_or(1.0);
            params.coulomb[k] += c.torque * g.abs();
        }
    }
    PhysicalTrain::new(params).map_err(|e| ("plant", e.to_string()))
}

/// The physical train's numeric parameters at the values `value` gives.
pub fn train_params(
    train: &ReducedTrain,
    value: &dyn Fn(&str) -> Option<f64>,
) -> Result<TrainParams, String> {
    let ev = |e: &Expr| {
        e.eval(value)
            .map_err(|er| format!("cannot evaluate `{e}`: {er}"))
    };
    let m = train.coordinates.len();
    let mut links = Vec::new();
    for l in &train.links {
        links.push(Link {
            a: l.a,
            b: l.b,
            ga: ev(&l.ga)?,
            gb: ev(&l.gb)?,
            stiffness: ev(&l.stiffness)?,
            damping: ev(&l.damping)?,
            backlash: 0.0,
        });
    }
    let mut disturbance_gain = vec![0.0; m];
    if let Some(g) = disturbance_gain.get_mut(train.input) {
        *g = 1.0;
    }
    Ok(TrainParams {
        inertia: train.inertia.iter().map(ev).collect::<Result<_, _>>()?,
        damping: train.damping.iter().map(ev).collect::<Result<_, _>>()?,
        links,
        coulomb: vec![0.0; m],
        input: train.input,
        input_gain: ev(&train.input_gain)?,
        output: train.output,
        disturbance_gain,
    })
}
