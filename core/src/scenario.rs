//! Scenarios: a model's named simulation set-ups turned into a plant, a reference, noise and a
//! timing, and run with a controller (`Design + Scenario --sim--> Trace`).

use crate::control::{Design, ReferenceController, design};
use crate::expr::Expr;
use crate::model::{Model, ModelError, ModelErrors, PlantKind, Reference as RefSpec, Scenario};
use crate::reduce::{Derivation, NormalForm, ReducedTrain};
use crate::sim::{
    Coef, Controller, FnReference, Link, Noise, NormalFormPlant, PhysicalTrain, Plant, Reference,
    SimConfig, Sine, SmoothStep, Trace, TrainParams, simulate_jittered,
};
use std::collections::BTreeMap;
use std::sync::Arc;

/// Everything a scenario run needs.
#[derive(Debug)]
pub struct Setup {
    /// The scenario's name.
    pub name: String,
    /// The design for this scenario (its projection override applied).
    pub design: Design,
    /// The plant.
    pub plant: AnyPlant,
    /// The reference with derivatives up to order n.
    pub reference: AnyReference,
    /// Initial state of the plant.
    pub x0: Vec<f64>,
    /// Disturbance noise.
    pub noise: Option<Noise>,
    /// Measurement noise.
    pub measurement: Option<Noise>,
    /// Sample-time jitter (a fraction of the sample time).
    pub jitter: Option<Noise>,
    /// Timing.
    pub cfg: SimConfig,
}

/// The plants a scenario can integrate.
#[derive(Debug)]
pub enum AnyPlant {
    /// The normal form with true coefficients.
    NormalForm(NormalFormPlant),
    /// The physical train.
    Physical(PhysicalTrain),
    /// The equations of motion of an `equations:` model, `M q'' + C q' + K q = b u + b d`.
    Linear(LinearPlant),
}

impl AnyPlant {
    /// The plant as a trait object.
    pub fn as_plant(&self) -> &dyn Plant {
        match self {
            AnyPlant::NormalForm(p) => p,
            AnyPlant::Physical(p) => p,
            AnyPlant::Linear(p) => p,
        }
    }
}

/// `z' = A z + b (u + d)` with z = (q, q'), from second-order matrices; it measures the output
/// derivatives `y^(k) = C A^k z`, exact for a relative degree equal to the order.
#[derive(Clone, Debug)]
pub struct LinearPlant {
    a: nalgebra::DMatrix<f64>,
    b: nalgebra::DVector<f64>,
    rows: nalgebra::DMatrix<f64>,
    output: usize,
}

impl LinearPlant {
    /// From numeric M, C, K, b (M must be invertible).
    pub fn new(
        mass: &[Vec<f64>],
        damping: &[Vec<f64>],
        stiffness: &[Vec<f64>],
        input: &[f64],
        output: usize,
    ) -> Result<LinearPlant, String> {
        use nalgebra::{DMatrix, DVector};
        let m = mass.len();
        let mat = |x: &[Vec<f64>]| DMatrix::from_fn(m, m, |i, j| x[i][j]);
        let minv = mat(mass)
            .try_inverse()
            .ok_or("the mass matrix is singular at these parameter values")?;
        let mc = -&minv * mat(damping);
        let mk = -&minv * mat(stiffness);
        let mb = &minv * DVector::from_column_slice(input);
        let mut a = DMatrix::zeros(2 * m, 2 * m);
        let mut b = DVector::zeros(2 * m);
        for i in 0..m {
            a[(i, m + i)] = 1.0;
            for j in 0..m {
                a[(m + i, j)] = mk[(i, j)];
                a[(m + i, m + j)] = mc[(i, j)];
            }
            b[m + i] = mb[i];
        }
        let mut rows = DMatrix::zeros(2 * m, 2 * m);
        let mut row = DMatrix::<f64>::zeros(1, 2 * m);
        row[(0, output)] = 1.0;
        for k in 0..2 * m {
            rows.set_row(k, &row.row(0));
            row = &row * &a;
        }
        Ok(LinearPlant { a, b, rows, output })
    }
}

impl Plant for LinearPlant {
    fn dim(&self) -> usize {
        self.b.len()
    }
    fn derivative(&self, _t: f64, x: &[f64], u: f64, d: f64, dx: &mut [f64]) {
        for (i, o) in dx.iter_mut().enumerate() {
            let mut acc = self.b[i] * (u + d);
            for (j, xj) in x.iter().enumerate() {
                acc += self.a[(i, j)] * xj;
            }
            *o = acc;
        }
    }
    fn output(&self, x: &[f64]) -> f64 {
        x.get(self.output).copied().unwrap_or(f64::NAN)
    }
    fn normal_state(&self, _t: f64, x: &[f64], out: &mut [f64]) {
        for (k, o) in out.iter_mut().enumerate() {
            *o = (0..x.len()).map(|j| self.rows[(k, j)] * x[j]).sum();
        }
    }
    fn order(&self) -> usize {
        self.b.len()
    }
}

/// The references a scenario can follow.
#[derive(Debug)]
pub enum AnyReference {
    /// A sine.
    Sine(Sine),
    /// A smooth step.
    SmoothStep(SmoothStep),
    /// An expression in t and its symbolic derivatives.
    Expression(FnReference),
}

impl AnyReference {
    /// The reference as a trait object.
    pub fn as_reference(&self) -> &dyn Reference {
        match self {
            AnyReference::Sine(r) => r,
            AnyReference::SmoothStep(r) => r,
            AnyReference::Expression(r) => r,
        }
    }
}

fn err(model: &Model, sc: &Scenario, key: &str, msg: impl Into<String>) -> ModelErrors {
    ModelErrors::from(ModelError::new(
        model.file.clone(),
        sc.name.loc,
        format!(
            "scenarios.{}{}{key}",
            sc.name.value,
            if key.is_empty() { "" } else { "." }
        ),
        msg,
    ))
}

/// Parameter values over time: truth overrides, else nominal values.
#[derive(Clone, Debug)]
struct Truth {
    nominal: BTreeMap<String, f64>,
    overrides: BTreeMap<String, Expr>,
}

impl Truth {
    fn new(model: &Model, sc: &Scenario) -> Truth {
        Truth {
            nominal: model
                .parameters
                .iter()
                .map(|(k, p)| (k.clone(), p.nominal()))
                .collect(),
            overrides: sc
                .truth
                .iter()
                .map(|(k, e)| (k.clone(), e.value.clone()))
                .collect(),
        }
    }
    fn time_varying(&self) -> bool {
        self.overrides.values().any(|e| e.symbols().contains("t"))
    }
    fn value(&self, name: &str, t: f64) -> Option<f64> {
        match self.overrides.get(name) {
            Some(e) => e
                .eval(&|s: &str| {
                    if s == "t" {
                        Some(t)
                    } else {
                        self.nominal.get(s).copied()
                    }
                })
                .ok(),
            None => self.nominal.get(name).copied(),
        }
    }
}

/// The normal form plant with the scenario's true parameters.
fn normal_form_plant(nf: &NormalForm, truth: &Truth) -> Result<NormalFormPlant, String> {
    let truth = Arc::new(truth.clone());
    let coef = |e: &Expr| -> Coef {
        let varying = e.symbols().iter().any(|s| {
            truth
                .overrides
                .get(s)
                .is_some_and(|x| x.symbols().contains("t"))
        });
        if varying {
            let e = e.clone();
            let truth = Arc::clone(&truth);
            Coef::func(move |t| e.eval(&|s: &str| truth.value(s, t)).unwrap_or(f64::NAN))
        } else {
            Coef::Const(e.eval(&|s: &str| truth.value(s, 0.0)).unwrap_or(f64::NAN))
        }
    };
    let f = nf.theta_f.iter().map(|c| coef(&c.expr)).collect();
    NormalFormPlant::new(f, coef(&nf.theta_g.expr)).map_err(|e| e.to_string())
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
    disturbance_gain[train.input] = 1.0;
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

/// The reference of a scenario, with derivatives up to order n.
fn reference(spec: &RefSpec, n: usize) -> Result<AnyReference, String> {
    Ok(match spec {
        RefSpec::Sine {
            amplitude,
            frequency,
        } => AnyReference::Sine(Sine {
            amplitude: *amplitude,
            frequency: *frequency,
        }),
        RefSpec::SmoothStep {
            amplitude,
            start,
            rise_time,
        } => AnyReference::SmoothStep(
            SmoothStep::new(*amplitude, *start, *rise_time, n).map_err(|e| e.to_string())?,
        ),
        RefSpec::Expression(e) => {
            let mut derivs: Vec<Box<dyn Fn(f64) -> f64 + Send + Sync>> = Vec::new();
            let mut cur = e.clone();
            for _ in 0..=n {
                let this = cur.clone();
                derivs.push(Box::new(move |t| {
                    this.eval(&|s: &str| (s == "t").then_some(t))
                        .unwrap_or(f64::NAN)
                }));
                cur = crate::reduce::simplify::simplify_expr(&cur.time_derivative(|_| false));
            }
            AnyReference::Expression(FnReference::new(derivs))
        }
    })
}

/// The scenario's initial state (zeros when not given), which must have `dim` entries.
fn initial_state(
    model: &Model,
    sc: &Scenario,
    dim: usize,
    what: &str,
) -> Result<Vec<f64>, ModelErrors> {
    if sc.initial_state.is_empty() {
        return Ok(vec![0.0; dim]);
    }
    if sc.initial_state.len() != dim {
        return Err(err(
            model,
            sc,
            "initial_state",
            format!(
                "{what}, so the initial state needs {dim} values, not {}",
                sc.initial_state.len()
            ),
        ));
    }
    Ok(sc.initial_state.clone())
}

/// A physical plant takes constant parameter values.
fn constant_truth(model: &Model, sc: &Scenario, truth: &Truth) -> Result<(), ModelErrors> {
    if truth.time_varying() {
        return Err(err(
            model,
            sc,
            "truth",
            "the physical plant takes constant true parameter values; time functions need `plant: normal_form`",
        ));
    }
    Ok(())
}

/// Builds the set-up of scenario `name`.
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
    let (plant, x0) = match sc.plant {
        PlantKind::NormalForm => {
            let p = normal_form_plant(nf, &truth).map_err(|e| err(model, sc, "truth", e))?;
            let x0 = initial_state(model, sc, n, &format!("the normal form has order {n}"))?;
            (AnyPlant::NormalForm(p), x0)
        }
        PlantKind::Physical if d.train.is_none() => {
            let Some(lin) = &d.linear else {
                return Err(err(
                    model,
                    sc,
                    "plant",
                    "`plant: physical` needs equations of at most second order in each coordinate",
                ));
            };
            constant_truth(model, sc, &truth)?;
            let value = |s: &str| truth.value(s, 0.0);
            let ev = |e: &Expr| e.eval(&value).map_err(|x| x.to_string());
            let ev_m = |rows: &Vec<Vec<Expr>>| -> Result<Vec<Vec<f64>>, String> {
                rows.iter().map(|r| r.iter().map(ev).collect()).collect()
            };
            let build = || -> Result<LinearPlant, String> {
                let b: Vec<f64> = lin.input.iter().map(ev).collect::<Result<_, _>>()?;
                LinearPlant::new(
                    &ev_m(&lin.mass)?,
                    &ev_m(&lin.damping)?,
                    &ev_m(&lin.stiffness)?,
                    &b,
                    lin.output,
                )
            };
            let p = build().map_err(|e| err(model, sc, "plant", e))?;
            let dim = 2 * lin.coordinates.len();
            let x0 = initial_state(
                model,
                sc,
                dim,
                &format!(
                    "the equations have {} coordinates (coordinates, then their rates)",
                    dim / 2
                ),
            )?;
            if p.order() != n {
                return Err(err(
                    model,
                    sc,
                    "plant",
                    format!(
                        "the equations have order {} but the normal form has order {n}: the physical plant cannot be measured as the controller expects",
                        p.order()
                    ),
                ));
            }
            (AnyPlant::Linear(p), x0)
        }
        PlantKind::Physical => {
            let Some(train) = &d.train else {
                return Err(err(
                    model,
                    sc,
                    "plant",
                    "`plant: physical` needs a train model",
                ));
            };
            constant_truth(model, sc, &truth)?;
            let mut params = train_params(train, &|s| truth.value(s, 0.0))
                .map_err(|e| err(model, sc, "truth", e))?;
            for b in &sc.backlash {
                match params
                    .links
                    .iter_mut()
                    .zip(&train.links)
                    .find(|(_, rl)| rl.coupling == b.coupling.value)
                {
                    Some((l, _)) => l.backlash = b.width,
                    None => {
                        return Err(err(
                            model,
                            sc,
                            "backlash",
                            format!(
                                "coupling {} is not an elastic coupling of the train",
                                b.coupling.value
                            ),
                        ));
                    }
                }
            }
            for c in &sc.coulomb {
                if let Some((_, k, g)) = train.body_map.iter().find(|(b, _, _)| *b == c.body.value)
                {
                    let g = g.eval(&|s| truth.value(s, 0.0)).unwrap_or(1.0);
                    params.coulomb[*k] += c.torque * g.abs();
                }
            }
            let m = train.coordinates.len();
            let x0 = initial_state(
                model,
                sc,
                2 * m,
                &format!("the physical train has {m} coordinates (angles, then velocities)"),
            )?;
            let p =
                PhysicalTrain::new(params).map_err(|e| err(model, sc, "plant", e.to_string()))?;
            (AnyPlant::Physical(p), x0)
        }
    };
    let reference =
        reference(&sc.reference.value, n).map_err(|e| err(model, sc, "reference", e))?;
    let noise = match &sc.noise {
        Some(nz) => Some(
            Noise::new(nz.seed, nz.bound).map_err(|e| err(model, sc, "noise", e.to_string()))?,
        ),
        None => None,
    };
    let measurement = match &sc.measurement_noise {
        Some(nz) => Some(
            Noise::new(nz.seed, nz.bound)
                .map_err(|e| err(model, sc, "measurement_noise", e.to_string()))?,
        ),
        None => None,
    };
    let jitter = match &sc.jitter {
        Some(nz) => Some(
            Noise::new(nz.seed, nz.bound).map_err(|e| err(model, sc, "jitter", e.to_string()))?,
        ),
        None => None,
    };
    let duration = sc.duration.value;
    let cfg = SimConfig {
        duration,
        sample_time: design.sample_time,
        step: sc.step.as_ref().map_or(design.sample_time, |s| s.value),
        record_every: 1,
        settle_time: 0.5 * duration,
    };
    cfg.validate()
        .map_err(|e| err(model, sc, "", e.to_string()))?;
    Ok(Setup {
        name: name.to_owned(),
        design,
        plant,
        reference,
        x0,
        noise,
        measurement,
        jitter,
        cfg,
    })
}

impl Setup {
    /// Runs the set-up with `ctrl`, keeping every `record_every`-th sample in the trace.
    pub fn run(&mut self, ctrl: &mut dyn Controller, record_every: usize) -> Result<Trace, String> {
        let cfg = SimConfig {
            record_every: record_every.max(1),
            ..self.cfg.clone()
        };
        if let Some(n) = self.noise.as_mut() {
            n.reset();
        }
        if let Some(n) = self.measurement.as_mut() {
            n.reset();
        }
        if let Some(n) = self.jitter.as_mut() {
            n.reset();
        }
        simulate_jittered(
            self.plant.as_plant(),
            ctrl,
            self.reference.as_reference(),
            &self.x0,
            self.noise.as_mut(),
            self.measurement.as_mut(),
            self.jitter.as_mut(),
            &cfg,
        )
        .map_err(|e| e.to_string())
    }

    /// Runs the set-up with the reference controller of its design.
    pub fn run_reference(&mut self, record_every: usize) -> Result<Trace, String> {
        let mut ctrl = ReferenceController::new(self.design.clone());
        self.run(&mut ctrl, record_every)
    }
}
