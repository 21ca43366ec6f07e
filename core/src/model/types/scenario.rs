//! The validated `scenarios:` section.

use super::*;

/// A named simulation set-up.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// Its name.
    pub name: Located<String>,
    /// Simulated time (s), > 0.
    pub duration: Located<f64>,
    /// Integration step (s); defaults to the sample time; must divide it.
    pub step: Option<Located<f64>>,
    /// The reference signal w(t).
    pub reference: Located<Reference>,
    /// Initial state: n values (normal_form plant) or 2 per independent coordinate (angles then
    /// velocities; [`Train::physical_state_dimension`]).
    /// Empty when not given and n is only known after derivation (an `equations` model
    /// simulated in normal form): zeros of the plant's dimension.
    pub initial_state: Vec<f64>,
    /// Lumped disturbance d(t) injected into the plant.
    pub noise: Option<Noise>,
    /// Noise added to each measured state.
    pub measurement_noise: Option<Noise>,
    /// True values of parameters, numbers or expressions in t, overriding the nominal ones.
    pub truth: BTreeMap<String, LocExpr>,
    /// Which plant to integrate.
    pub plant: PlantKind,
    /// Overrides the controller's projection for this scenario.
    pub projection: Option<Projection>,
    /// Dead-zone backlash in couplings of the physical train: coupling index -> half width (in
    /// the coupling's displacement units, see [`Backlash`]).
    pub backlash: Vec<Backlash>,
    /// Coulomb friction on bodies of the physical train.
    pub coulomb: Vec<Coulomb>,
    /// Rigid meshes of the model simulated elastic (the design takes them as rigid).
    pub compliance: Vec<Compliance>,
    /// Sample-time jitter: each sample interval lasts Ts (1 + j), j uniform in
    /// [-bound, bound] (a fraction of the sample time, < 1); the controller still assumes Ts.
    pub jitter: Option<Noise>,
    /// With `sensors:`, the controller reads the sensor this many samples late (0 to 10): a
    /// latched encoder or a slow bus.
    pub sensor_delay: u32,
    /// With `sensors:`, the simulated firmware hands the controller its readings and w
    /// relative to an origin that it moves by whole multiples of this many rad whenever a
    /// reading is farther than that from it, telling the controller (the generated
    /// `rebase`): how firmware that counts turns keeps the angles small enough for f32.
    pub rebase_every: Option<Located<f64>>,
    /// Overrides the controller's actuator limit for this scenario.
    pub actuator_limit: Option<Located<f64>>,
    /// `reference_filter: true`: the reference's value is the firmware's set-point, and the
    /// controller is given w .. w^(n) by the model's reference filter (`controller.reference_filter`),
    /// run once per sample as the generated code runs it.
    pub reference_filter: bool,
    /// What the run must show to pass.
    pub expect: Expect,
}

/// A scenario's acceptance: what its closed-loop run must show.
#[derive(Clone, Debug)]
pub enum Expect {
    /// Tracking: after `after` seconds (default: half the duration), |e| stays at most
    /// `max_error` (default: 1 % of the larger of the reference's excursion max |w - w(0)| and
    /// the initial error).
    Track {
        /// The bound on |e| after settling, in the output's unit (rad).
        max_error: Option<Located<f64>>,
        /// The settling time, s.
        after: Option<Located<f64>>,
        /// `allow_limit_cycle: true` (where written): a limit cycle is reported, not
        /// failed (a known hum, such as a load rattling in a gap the law cannot close).
        allow_limit_cycle: Option<Loc>,
    },
    /// The run is meant to lose tracking (a design shown to fail, such as the printed law from
    /// a zero start); it passes only if it does.
    Diverges(Loc),
}

/// Equal when they expect the same, wherever they are written (as for [`Located`]).
impl PartialEq for Expect {
    fn eq(&self, other: &Expect) -> bool {
        match (self, other) {
            (
                Expect::Track {
                    max_error,
                    after,
                    allow_limit_cycle,
                },
                Expect::Track {
                    max_error: m,
                    after: a,
                    allow_limit_cycle: c,
                },
            ) => max_error == m && after == a && allow_limit_cycle.is_some() == c.is_some(),
            (Expect::Diverges(_), Expect::Diverges(_)) => true,
            _ => false,
        }
    }
}

/// Reference signals.
#[derive(Clone, Debug, PartialEq)]
pub enum Reference {
    /// `amplitude * sin(frequency * t)`, frequency in rad/s.
    Sine {
        /// Amplitude.
        amplitude: f64,
        /// Angular frequency (rad/s).
        frequency: f64,
    },
    /// A smooth (C-infinity-like, 7th order polynomial) step of `amplitude` over `rise_time`
    /// starting at `start`.
    SmoothStep {
        /// Final value.
        amplitude: f64,
        /// Start time.
        start: f64,
        /// Rise time, > 0.
        rise_time: f64,
    },
    /// An expression in `t`.
    Expression(Expr),
    /// A point-to-point move of `distance` from `start`: the smooth step of the plant's order
    /// whose rise time is the shortest that keeps the velocity, acceleration and jerk within the limits.
    Move {
        /// Distance (rad), not 0.
        distance: f64,
        /// Start time.
        start: f64,
        /// Velocity limit (rad/s), > 0.
        max_velocity: f64,
        /// Acceleration limit (rad/s^2), > 0 if given.
        max_acceleration: Option<f64>,
        /// Jerk limit (rad/s^3), > 0 if given.
        max_jerk: Option<f64>,
    },
    /// A piecewise-constant set-point: `(time, value)` pairs with increasing times; 0 before the
    /// first. It has no derivatives, so it is only given through the reference filter.
    Steps(Vec<(f64, f64)>),
}

impl Reference {
    /// Which kind of reference this is, without its data.
    pub fn kind(&self) -> ReferenceKeyword {
        match self {
            Reference::Sine { .. } => ReferenceKeyword::Sine,
            Reference::SmoothStep { .. } => ReferenceKeyword::SmoothStep,
            Reference::Expression(_) => ReferenceKeyword::Expression,
            Reference::Move { .. } => ReferenceKeyword::Move,
            Reference::Steps(_) => ReferenceKeyword::Steps,
        }
    }
}

/// The `kind:` of a reference, as a keyword (see [`Reference`] for the data of each kind).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReferenceKeyword {
    /// `sine`: `amplitude * sin(frequency * t)`.
    Sine,
    /// `smooth_step`: a smooth step of `amplitude` over `rise_time`.
    SmoothStep,
    /// `expression`: an expression in `t`.
    Expression,
    /// `move`: a point-to-point move within velocity, acceleration and jerk limits.
    Move,
    /// `steps`: a piecewise-constant set-point, for the reference filter.
    Steps,
}

keywords!(ReferenceKeyword {
    Sine => "sine",
    SmoothStep => "smooth_step",
    Expression => "expression",
    Move => "move",
    Steps => "steps",
});

/// Bounded random noise.
#[derive(Clone, Debug, PartialEq)]
pub struct Noise {
    /// Only `uniform` for now: uniform on [-bound, bound].
    pub kind: NoiseKind,
    /// >= 0.
    pub bound: f64,
    /// Seed of the generator.
    pub seed: u64,
}

/// Noise distributions.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NoiseKind {
    /// Uniform on [-bound, bound].
    Uniform,
}

keywords!(NoiseKind {
    Uniform => "uniform",
});

/// Which plant a scenario integrates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlantKind {
    /// The normal form (5) with true parameter values.
    NormalForm,
    /// The physical train in its own coordinates (train and equations models only).
    Physical,
}

keywords!(PlantKind {
    NormalForm => "normal_form",
    Physical => "physical",
});

/// `backlash: [{ coupling: 0, width: 0.001 }]`: dead zone of half-width `width` in an elastic
/// coupling, in the units of its relative displacement: metres along the line of action for a
/// mesh (r_from phi_from - r_to phi_to), radians at the `to` side for a shaft
/// (phi_from / i - phi_to).
#[derive(Clone, Debug, PartialEq)]
pub struct Backlash {
    /// Index of the coupling in `train.couplings`.
    pub coupling: Located<usize>,
    /// Half-width of the dead zone, >= 0.
    pub width: f64,
}

/// `compliance: [{ coupling: 0, stiffness: 2.0e3 }]`: a `rigid_mesh` of the model, which the
/// design takes as rigid, simulated as an elastic shaft behind its ratio, V = 1/2 k
/// (phi_from / i - phi_to)^2 (k in N m/rad at its `to` side): the mode the design neglects,
/// in the plant the controller runs on.
#[derive(Clone, Debug, PartialEq)]
pub struct Compliance {
    /// Index of the rigid mesh in `train.couplings`.
    pub coupling: Located<usize>,
    /// Its stiffness, > 0.
    pub stiffness: f64,
}

/// `coulomb: [{ body: wheel1, torque: 0.01 }]`: Coulomb friction torque on a body.
#[derive(Clone, Debug, PartialEq)]
pub struct Coulomb {
    /// The body.
    pub body: Located<String>,
    /// Friction torque magnitude, >= 0.
    pub torque: f64,
}

// Entries with a `loc` of their own compare without it, like [`Located`]: a round-tripped model
// moves its nodes.
