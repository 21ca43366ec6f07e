//! The pipeline as one type: a model file and every stage computed from it, each at most once.
//!
//! `YAML --load--> Model --derive--> Derivation --design--> Design`, then one
//! [`Setup`](crate::scenario::Setup) per scenario. [`Project`] is what the command line, the
//! `controller!` macro, the tests, the fuzz target and the benches all use; a stage's failure is
//! a [`StageError`] that names the stage and carries the located errors.
//!
//! ```
//! use gearforge_core::Project;
//! let p = Project::from_path("../models/vcm2012.yaml").unwrap();
//! assert_eq!(p.derivation().unwrap().normal_form.order, 4);
//! let report = p.check().unwrap();
//! assert!(report.to_string().starts_with("model vcm2012 (../models/vcm2012.yaml): ok\n"));
//! let mut setup = p.scenario(&report.scenarios[0]).unwrap();
//! assert_eq!(setup.design.order, 4);
//! ```

use crate::control::{self, Design, EstimatorDesign};
use crate::model::{self, Model, ModelError, ModelErrors, Plant, Projection};
use crate::reduce::{self, Derivation};
use crate::scenario::{self, Setup};
use std::fmt;
use std::path::Path;
use std::sync::OnceLock;

/// A pipeline stage, for messages.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Stage {
    /// Reading and validating the YAML.
    Load,
    /// Deriving the normal form.
    Derive,
    /// Designing the controller.
    Design,
    /// Setting up the named scenario.
    Scenario(String),
    /// Selecting scenarios to run, when the model has none.
    NoScenarios,
}

/// A stage failed: which stage, of which model, and every located error it found.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{}", self.cause())]
pub struct StageError {
    /// The stage that failed.
    pub stage: Stage,
    /// The model file as given (for [`Stage::Load`]) or the model's name.
    pub subject: String,
    /// The located errors (at least one).
    pub errors: ModelErrors,
}

impl StageError {
    /// The one-line cause, e.g. "the normal form of model `x` cannot be derived".
    pub fn cause(&self) -> String {
        let s = &self.subject;
        match &self.stage {
            Stage::Load => {
                let n = self.errors.len();
                let plural = if n == 1 { "" } else { "s" };
                format!("{s} is not a valid model ({n} error{plural})")
            }
            Stage::Derive => format!("the normal form of model `{s}` cannot be derived"),
            Stage::Design => format!("the controller of model `{s}` cannot be designed"),
            Stage::Scenario(name) => format!("scenario `{name}` cannot be set up"),
            Stage::NoScenarios => format!("model `{s}` has no scenarios to run"),
        }
    }

    /// The located errors, one line each (`file:line:col: key: message`).
    pub fn details(&self) -> Vec<String> {
        self.errors.iter().map(ModelError::to_string).collect()
    }
}

/// A model and its pipeline. Stages are computed on first use and cached.
#[derive(Debug)]
pub struct Project {
    file: String,
    source: Vec<u8>,
    model: Model,
    derivation: OnceLock<Result<Derivation, StageError>>,
    design: OnceLock<Result<Design, StageError>>,
}

impl Project {
    /// Reads and validates the model file at `path` (named in messages as given).
    pub fn from_path(path: impl AsRef<Path>) -> Result<Project, StageError> {
        crate::timing::span(crate::timing::Stage::Load, || Project::read(path.as_ref()))
    }

    fn read(path: &Path) -> Result<Project, StageError> {
        let file = path.display().to_string();
        match model::read_bounded(path) {
            Ok(bytes) => Project::from_bytes(&bytes, &file),
            Err(e) => Err(load_error(&file, e)),
        }
    }

    /// Validates model text; `file` names it in messages and in the provenance of generated code.
    pub fn from_bytes(bytes: &[u8], file: &str) -> Result<Project, StageError> {
        let text = model::utf8(bytes, file).map_err(|e| StageError {
            stage: Stage::Load,
            subject: file.to_owned(),
            errors: ModelErrors::from(e),
        })?;
        let model = model::load_str(text, file).map_err(|errors| StageError {
            stage: Stage::Load,
            subject: file.to_owned(),
            errors,
        })?;
        Ok(Project {
            file: file.to_owned(),
            source: bytes.to_vec(),
            model,
            derivation: OnceLock::new(),
            design: OnceLock::new(),
        })
    }

    /// The model file as given.
    pub fn file(&self) -> &str {
        &self.file
    }

    /// The YAML bytes the model was read from (hashed into generated code's provenance).
    pub fn source(&self) -> &[u8] {
        &self.source
    }

    /// The validated model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The model's name (the symbol prefix of generated code).
    pub fn name(&self) -> &str {
        &self.model.name.value
    }

    /// The scenario names, sorted.
    pub fn scenario_names(&self) -> Vec<String> {
        self.model.scenarios.keys().cloned().collect()
    }

    /// Overrides the projection of every scenario (`Projection::None` is the printed law).
    pub fn set_projection(&mut self, projection: Projection) {
        for s in self.model.scenarios.values_mut() {
            s.projection = Some(projection);
        }
    }

    /// The derivation of the normal form.
    pub fn derivation(&self) -> Result<&Derivation, StageError> {
        self.derivation
            .get_or_init(|| {
                reduce::derive(&self.model).map_err(|e| self.stage_error(Stage::Derive, e))
            })
            .as_ref()
            .map_err(Clone::clone)
    }

    /// The controller design (the model's own projection setting).
    pub fn design(&self) -> Result<&Design, StageError> {
        let d = self.derivation()?;
        self.design
            .get_or_init(|| {
                control::design(&self.model, &d.normal_form, None)
                    .map_err(|e| self.stage_error(Stage::Design, e))
            })
            .as_ref()
            .map_err(Clone::clone)
    }

    /// The set-up of scenario `name` (a fresh one on every call: a set-up is mutable state).
    pub fn scenario(&self, name: &str) -> Result<Setup, StageError> {
        let d = self.derivation()?;
        self.design()?;
        scenario::setup(&self.model, d, name)
            .map_err(|e| self.stage_error(Stage::Scenario(name.to_owned()), e))
    }

    /// The names of the scenarios `only` selects: every scenario for `None`; an unknown name
    /// is refused with the list of scenarios, and a model without scenarios is refused.
    pub fn select(&self, only: Option<&str>) -> Result<Vec<String>, StageError> {
        if self.model.scenarios.is_empty() {
            return Err(self.stage_error(
                Stage::NoScenarios,
                ModelErrors::from(ModelError::new(
                    self.file.clone(),
                    self.model.name.loc,
                    "scenarios",
                    "add `scenarios:` (each a duration and a reference) to simulate or verify",
                )),
            ));
        }
        match only {
            None => Ok(self.scenario_names()),
            Some(n) if self.model.scenarios.contains_key(n) => Ok(vec![n.to_owned()]),
            // The set-up reports the unknown name with the list of scenarios.
            Some(n) => self.scenario(n).map(|_| vec![n.to_owned()]),
        }
    }

    /// Whether the model describes only a plant (no `disturbance`, `controller` or
    /// `scenarios`): it derives, and there is nothing to design.
    pub fn is_plant_only(&self) -> bool {
        let m = &self.model;
        m.controller.is_none() && m.disturbance.is_none() && m.scenarios.is_empty()
    }

    /// Runs every stage of the core (derivation, design, each scenario's set-up; for a
    /// plant-only model, the derivation) and summarises the model.
    pub fn check(&self) -> Result<CheckReport, StageError> {
        let d = self.derivation()?;
        let design = if self.is_plant_only() {
            None
        } else {
            Some(self.design()?)
        };
        for name in self.model.scenarios.keys() {
            self.scenario(name)?;
        }
        let m = &self.model;
        let (known, unknown): (Vec<_>, Vec<_>) = m.parameters.values().partition(|p| p.is_known());
        let names = |v: &[&model::Parameter]| v.iter().map(|p| p.name.value.clone()).collect();
        let plant = match &m.plant {
            Plant::Train(t) => PlantSummary::Train {
                bodies: t.bodies.iter().map(|b| b.name.value.clone()).collect(),
                couplings: t.couplings.len(),
                input: t.input.value.clone(),
                output: t.output.value.clone(),
            },
            Plant::Equations(e) => PlantSummary::Equations {
                coordinates: e.coordinates.len(),
                output: e.output.value.clone(),
            },
            Plant::NormalForm(_) => PlantSummary::NormalForm,
        };
        let nf = &d.normal_form;
        Ok(CheckReport {
            model: m.name.value.clone(),
            file: self.file.clone(),
            known: names(&known),
            unknown: names(&unknown),
            plant,
            order: nf.order,
            lumped: nf
                .lumped
                .iter()
                .map(|l| (l.name.clone(), l.expr.to_string()))
                .collect(),
            zeros: nf
                .zeros
                .iter()
                .map(|z| {
                    format!(
                        "{} in [{:.4e}, {:.4e}] rad/s",
                        z.expr,
                        z.interval.lo(),
                        z.interval.hi()
                    )
                })
                .chain(nf.internal.as_ref().map(|z| {
                    format!(
                        "the roots of the part of the chain beyond the output ({}), degree {}",
                        z.bodies.join(", "),
                        z.coefficients.len().saturating_sub(1)
                    )
                }))
                .collect(),
            relative_degree: nf.relative_degree(),
            controller: design.map(|design| ControllerSummary {
                estimates: design.estimates.iter().map(|e| e.name.clone()).collect(),
                sample_time: design.sample_time,
                warnings: design.warnings.iter().map(ToString::to_string).collect(),
                backlash: design
                    .rationale
                    .iter()
                    .find(|c| c.quantity == "backlash")
                    .map(|c| c.value.clone()),
                gap_plan: design
                    .gap_plan
                    .as_ref()
                    .map(|g| self.gap_plan_line(design, g)),
                measured: match design.gap_plan {
                    Some(_) => Some(self.gap_plan_reading()),
                    None => design
                        .estimator
                        .as_ref()
                        .map(|e| self.estimator_reading(design, e)),
                },
            }),
            scenarios: self.scenario_names(),
        })
    }

    /// An encoder as messages name it, in the unit of its body's motion.
    fn describe(&self, s: &crate::model::Sensor) -> String {
        s.describe(self.model().motion_of(&s.body.value))
    }

    /// The gap plan's line of `check`.
    fn gap_plan_line(&self, design: &Design, g: &control::gap_plan::GapPlan) -> String {
        let sensors = &self.model().sensors;
        let contact = design
            .rationale
            .iter()
            .find(|c| c.quantity == "motor loop in contact")
            .map_or_else(String::new, |c| format!(" ({})", c.value));
        format!(
            "the step runs it in place of the adaptive law: the motor placed on the \
             flank the load's torque presses (ratio {}, half gap {} rad at the load), \
             its loop at {} rad/s on `{}`'s encoder, stable with the link in contact \
             over the box{contact}; at rest the coasting load (`{}`) is caught by \
             planned knocks",
            control::round3(g.ratio),
            control::round3(g.half_gap),
            control::round3(g.loop_bandwidth),
            sensors.get(1).map_or("", |s| s.body.value.as_str()),
            sensors.first().map_or("", |s| s.body.value.as_str()),
        )
    }

    /// What the gap plan reads, as `check` states it.
    fn gap_plan_reading(&self) -> String {
        let m = self.model();
        let read: Vec<String> = m
            .sensors
            .iter()
            .map(|s| format!("`{}` ({})", s.body.value, self.describe(s)))
            .collect();
        format!(
            "{}, read by the gap plan's filters (the motor's Kalman filter, the \
             free load's); the readings' frame is fixed (the gap plan stores the \
             motor's and the load's angles)",
            read.join(" and ")
        )
    }

    /// What the adaptive law's estimator `e` reads, as `check` states it.
    fn estimator_reading(&self, design: &Design, e: &EstimatorDesign) -> String {
        let sensor = &self.model().sensors[0];
        let model = self.model();
        let what = self.describe(sensor);
        // Where the loop with the filters narrowed the estimates' box.
        let narrowed = design
            .rationale
            .iter()
            .find_map(|c| match c.quantity.as_str() {
                control::NARROWED_ESTIMATE_BOX => {
                    Some(format!("; the estimates' box narrowed: {}", c.value))
                }
                control::HELD_ESTIMATE_BOX => Some(
                    "; the estimates held at their start \
                     (controller.adaptation.hold)"
                        .to_owned(),
                ),
                _ => None,
            })
            .unwrap_or_default();
        // With zeros the state is the reduced output's.
        let state = if design.relative_degree < design.order {
            match design.zero_filter.as_ref() {
                Some(z) if !z.reading.is_empty() => {
                    let damped = z.reading.iter().any(|st| {
                        matches!(st, control::zero_filter::ReadingStage::Pair { c1, .. } if *c1 != 0.0)
                    });
                    format!(
                        "the reduced output y / q(s) and its derivatives, the reading \
                         fed through the nominal 1 / q(s){}",
                        if damped {
                            format!(
                                ", its lightly damped zeros inverted with poles damped to {}",
                                control::zero_filter::PAIR_DAMPING
                            )
                        } else {
                            String::new()
                        }
                    )
                }
                _ => "the reduced output and its derivatives, estimated from y".to_owned(),
            }
        } else {
            "y and its derivatives".to_owned()
        };
        // Whether firmware far from zero can keep the angles it hands over small.
        let frame = match design.rebase_refusal() {
            None if design.output_motion == crate::model::Motion::Linear => format!(
                "; the readings' frame may move (`{}_rebase`: far from zero, firmware \
                 hands over the positions less an origin it moves in whole steps)",
                design.model
            ),
            None => format!(
                "; the readings' frame may move (`{}_rebase`: far from zero, firmware \
                 hands over the angles less an origin it moves by whole turns)",
                design.model
            ),
            Some(_) => "; the readings' frame is fixed (the law depends on the \
                        output's absolute angle)"
                .to_owned(),
        };
        let second = match (e, self.model().sensors.get(1)) {
            (EstimatorDesign::KFilter(k), Some(s2)) if k.second.is_some() => Some(s2),
            _ => None,
        };
        if let (Some(s2), EstimatorDesign::KFilter(k)) = (second, e) {
            let off = k.second.as_ref().map_or(0.0, |s| s.mismatch);
            return format!(
                "`{}` ({what}) and `{}` ({}), the state estimated by the Kalman \
                 filter of the nominal train with both readings (disturbance pole {} \
                 rad/s); observable for every parameter in the box (the state is \
                 {state}); the second reading trusted to {} {}, what its map leaves \
                 unknown{narrowed}{frame}",
                sensor.body.value,
                s2.body.value,
                self.describe(s2),
                control::round3(k.disturbance_pole),
                control::round3(off),
                model.motion_of(&s2.body.value).position(),
            );
        }
        format!(
            "`{}` alone ({what}), the state estimated by the {}; observable for every \
             parameter in the box (the state is {state}){narrowed}{frame}",
            sensor.body.value,
            match e {
                EstimatorDesign::KFilter(k) => format!(
                    "K-filters (disturbance pole {} rad/s, {} x the bandwidth{})",
                    control::round3(k.disturbance_pole),
                    control::round3(k.disturbance_pole / k.bandwidth),
                    if k.noise_scale == 1.0 {
                        String::new()
                    } else {
                        format!(
                            "; the sensor's noise raised {} x in their Kalman poles",
                            k.noise_scale
                        )
                    }
                ),
                EstimatorDesign::Observer(_) => "nominal observer".to_owned(),
            }
        )
    }

    fn stage_error(&self, stage: Stage, errors: ModelErrors) -> StageError {
        StageError {
            stage,
            subject: self.model.name.value.clone(),
            errors,
        }
    }
}

/// A load failure with one unlocated message about the file itself.
fn load_error(file: &str, message: impl Into<String>) -> StageError {
    StageError {
        stage: Stage::Load,
        subject: file.to_owned(),
        errors: ModelErrors::from(ModelError::new(file, model::Loc::default(), "", message)),
    }
}

/// What kind of plant a model describes, for the summary.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum PlantSummary {
    /// A gear train.
    Train {
        /// The bodies, in order.
        bodies: Vec<String>,
        /// The number of couplings.
        couplings: usize,
        /// The input body.
        input: String,
        /// The output body.
        output: String,
    },
    /// Equations of motion.
    Equations {
        /// The number of coordinates.
        coordinates: usize,
        /// The output coordinate.
        output: String,
    },
    /// A normal form given directly.
    NormalForm,
}

/// What `check` found: a model that passed every stage, summarised.
#[derive(Clone, Debug, PartialEq)]
pub struct CheckReport {
    /// The model's name.
    pub model: String,
    /// The model file as given.
    pub file: String,
    /// The known parameters.
    pub known: Vec<String>,
    /// The unknown parameters.
    pub unknown: Vec<String>,
    /// The plant.
    pub plant: PlantSummary,
    /// The order n of the normal form.
    pub order: usize,
    /// The lumped unknowns: name and expression.
    pub lumped: Vec<(String, String)>,
    /// The zeros of y / u (damped couplings, the part beyond an inner output), as text.
    pub zeros: Vec<String>,
    /// The relative degree of y / u.
    pub relative_degree: usize,
    /// The designed controller (`None` for a plant-only model).
    pub controller: Option<ControllerSummary>,
    /// The scenarios.
    pub scenarios: Vec<String>,
}

/// The designed controller, for the summary.
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerSummary {
    /// The adapted estimates.
    pub estimates: Vec<String>,
    /// The sample time, s.
    pub sample_time: f64,
    /// The design's warnings, located (`file:line:column: key: message`).
    pub warnings: Vec<String>,
    /// With `sensors:`, what the controller measures and how it estimates the state.
    pub measured: Option<String>,
    /// With a coupling's declared `backlash`: where the design checked the loop (its
    /// `backlash` line; a warning instead where it did not).
    pub backlash: Option<String>,
    /// With `controller.backlash: plan`: what the step runs in place of the adaptive law.
    pub gap_plan: Option<String>,
}

fn plural(n: usize) -> &'static str {
    if n == 1 { "" } else { "s" }
}

impl fmt::Display for CheckReport {
    /// The summary `gearforge check` prints.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "model {} ({}): ok", self.model, self.file)?;
        writeln!(
            f,
            "  parameters: {} known ({}), {} unknown ({})",
            self.known.len(),
            self.known.join(", "),
            self.unknown.len(),
            self.unknown.join(", ")
        )?;
        match &self.plant {
            PlantSummary::Train {
                bodies,
                couplings,
                input,
                output,
            } => writeln!(
                f,
                "  train: {} bodies ({}), {couplings} coupling{}, input {input}, output {output}",
                bodies.len(),
                bodies.join(", "),
                plural(*couplings),
            )?,
            PlantSummary::Equations {
                coordinates,
                output,
            } => writeln!(f, "  equations: {coordinates} coordinates, output {output}")?,
            PlantSummary::NormalForm => writeln!(f, "  normal form given directly")?,
        }
        let lumped: Vec<String> = self
            .lumped
            .iter()
            .map(|(n, e)| format!("{n} = {e}"))
            .collect();
        writeln!(
            f,
            "  normal form: order {}, {} lumped unknown{} ({})",
            self.order,
            self.lumped.len(),
            plural(self.lumped.len()),
            lumped.join(", ")
        )?;
        if !self.zeros.is_empty() {
            writeln!(
                f,
                "  zeros: {} (relative degree {} < {}; stable over the whole box: the internal dynamics are stable)",
                self.zeros.join(", "),
                self.relative_degree,
                self.order
            )?;
        }
        match &self.controller {
            Some(c) => {
                writeln!(
                    f,
                    "  controller: {} estimate{} ({}), sample time {} s",
                    c.estimates.len(),
                    plural(c.estimates.len()),
                    c.estimates.join(", "),
                    c.sample_time
                )?;
                if let Some(m) = &c.measured {
                    writeln!(f, "  measured: {m}")?;
                }
                if let Some(b) = &c.backlash {
                    writeln!(f, "  backlash: {b}")?;
                }
                if let Some(g) = &c.gap_plan {
                    writeln!(f, "  gap plan: {g}")?;
                }
                for w in &c.warnings {
                    writeln!(f, "  warning: {w}")?;
                }
            }
            None => writeln!(
                f,
                "  controller: none (a plant-only model; add `disturbance` and `controller` to design one)"
            )?,
        }
        writeln!(
            f,
            "  scenarios: {} ({})",
            self.scenarios.len(),
            self.scenarios.join(", ")
        )
    }
}
