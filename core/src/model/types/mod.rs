//! The validated model: what every later stage reads. Built from the YAML by `load`; every
//! value that a later stage may complain about keeps the [`Loc`] of its YAML node.

use super::keywords::KeywordSet;
use crate::expr::Expr;
use std::collections::BTreeMap;
use std::fmt;

mod scenario;
pub use scenario::*;

/// A 1-based line and column in a model file.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Loc {
    /// 1-based line.
    pub line: u32,
    /// 1-based column (characters).
    pub column: u32,
}

impl fmt::Display for Loc {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}", self.line, self.column)
    }
}

/// A value with the location of the YAML node it came from.
#[derive(Clone, Copy, Debug)]
pub struct Located<T> {
    /// The value.
    pub value: T,
    /// Where it is in the model file.
    pub loc: Loc,
}

impl<T: PartialEq> PartialEq for Located<T> {
    /// Locations do not take part in equality (a round-tripped model moves its nodes).
    fn eq(&self, o: &Self) -> bool {
        self.value == o.value
    }
}

/// An expression from the model with its location (the YAML string's first character).
pub type LocExpr = Located<Expr>;

/// A loaded, validated model.
#[derive(Clone, Debug, PartialEq)]
pub struct Model {
    /// The file it was read from, as given (used in messages and provenance lines).
    pub file: String,
    /// The symbol prefix of generated code: `[a-z][a-z0-9_]*`, at most 64 characters, not a C
    /// or Rust keyword nor `core` or `std` ([`super::prefix_problem`]).
    pub name: Located<String>,
    /// Free text.
    pub description: String,
    /// Parameters by name (sorted).
    pub parameters: BTreeMap<String, Parameter>,
    /// Exactly one plant description.
    pub plant: Plant,
    /// delta_d of (6): a known bound on the lumped disturbance (absent in a plant-only model).
    pub disturbance: Option<Disturbance>,
    /// The controller design (absent in a plant-only model, which derives but does not design).
    pub controller: Option<ControllerSpec>,
    /// What the controller measures: empty for the whole normal-form state (ideal sensors of
    /// every derivative), or one angle sensor on the output, from which the generated code
    /// estimates the state.
    pub sensors: Vec<Sensor>,
    /// Named simulation set-ups (sorted by name).
    pub scenarios: BTreeMap<String, Scenario>,
}

/// A parameter: known (a value) or an unknown constant (nominal and range).
#[derive(Clone, Debug, PartialEq)]
pub struct Parameter {
    /// Its name.
    pub name: Located<String>,
    /// Known or unknown.
    pub kind: ParamKind,
    /// Optional free-text unit.
    pub unit: Option<String>,
}

/// Whether a parameter is known.
#[derive(Clone, Debug, PartialEq)]
pub enum ParamKind {
    /// `{ value: x }`
    Known {
        /// The value.
        value: f64,
    },
    /// `{ nominal: x, range: [lo, hi] }` with lo <= nominal <= hi.
    Unknown {
        /// Nominal value.
        nominal: f64,
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
}

impl Parameter {
    /// The known value or the nominal value.
    pub fn nominal(&self) -> f64 {
        match self.kind {
            ParamKind::Known { value } => value,
            ParamKind::Unknown { nominal, .. } => nominal,
        }
    }
    /// `[value, value]` or `[lo, hi]`.
    pub fn range(&self) -> (f64, f64) {
        match self.kind {
            ParamKind::Known { value } => (value, value),
            ParamKind::Unknown { lo, hi, .. } => (lo, hi),
        }
    }
    /// Whether the parameter is known.
    pub fn is_known(&self) -> bool {
        matches!(self.kind, ParamKind::Known { .. })
    }
}

/// The plant description.
#[derive(Clone, Debug, PartialEq)]
pub enum Plant {
    /// A gear train of bodies and couplings.
    Train(Train),
    /// Equations of motion given as text.
    Equations(Equations),
    /// The normal form (5) given directly.
    NormalForm(NormalFormSpec),
}

/// `train:`
#[derive(Clone, Debug, PartialEq)]
pub struct Train {
    /// Bodies in file order.
    pub bodies: Vec<Body>,
    /// Couplings in file order.
    pub couplings: Vec<Coupling>,
    /// The body the motor torque u acts on.
    pub input: Located<String>,
    /// The body whose angle is tracked.
    pub output: Located<String>,
}

impl Plant {
    /// The state dimension of the physical plant a `plant: physical` scenario integrates:
    /// [`Train::physical_state_dimension`] for a train, 2 per coordinate for equations, `None`
    /// for a normal form (which has no physical plant).
    pub fn physical_state_dimension(&self) -> Option<usize> {
        match self {
            Plant::Train(t) => Some(t.physical_state_dimension()),
            Plant::Equations(e) => Some(2 * e.coordinates.len()),
            Plant::NormalForm(_) => None,
        }
    }
}

impl Train {
    /// The number of independent coordinates: one per group of bodies joined by rigid meshes
    /// (for a train without loops of rigid meshes, bodies - rigid meshes). This is the number
    /// of coordinates the reduction keeps (`ReducedTrain::coordinates`).
    pub fn coordinate_count(&self) -> usize {
        let n = self.bodies.len();
        let index = |name: &str| self.bodies.iter().position(|b| b.name.value == name);
        // Union-find over the bodies, joined by rigid meshes.
        let mut parent: Vec<usize> = (0..n).collect();
        fn root(parent: &mut [usize], mut i: usize) -> usize {
            while parent[i] != i {
                parent[i] = parent[parent[i]];
                i = parent[i];
            }
            i
        }
        let mut groups = n;
        for c in &self.couplings {
            if !c.kind.kind().is_rigid() {
                continue;
            }
            let (Some(a), Some(b)) = (index(&c.from.value), index(&c.to.value)) else {
                continue;
            };
            let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
            if ra != rb {
                parent[ra] = rb;
                groups -= 1;
            }
        }
        groups
    }

    /// The state dimension of the physical train: an angle and a velocity per independent
    /// coordinate, 2 * [`Train::coordinate_count`]. A `plant: physical` scenario's
    /// `initial_state` has this many numbers; it is also the order of the normal form.
    pub fn physical_state_dimension(&self) -> usize {
        2 * self.coordinate_count()
    }
}

/// A rigid body (a wheel, a rotor, a load).
#[derive(Clone, Debug)]
pub struct Body {
    /// Identifier; also the name of its angle coordinate.
    pub name: Located<String>,
    /// Moment of inertia.
    pub inertia: LocExpr,
    /// Viscous damping to ground (optional).
    pub damping: Option<LocExpr>,
    /// How it moves: turning (its coordinate in rad, its torques in N m) or along a line (a
    /// table, a carriage: m and N). The equations are the same; only messages differ.
    pub motion: Motion,
    /// Where the body's entry starts.
    pub loc: Loc,
}

/// How a body moves, for the units messages give its coordinate and its efforts in.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Motion {
    /// It turns: rad, rad/s, N m.
    #[default]
    Rotary,
    /// It moves along a line: m, m/s, N.
    Linear,
}

impl Motion {
    /// The unit of its coordinate: `rad` or `m`.
    pub fn position(self) -> &'static str {
        match self {
            Motion::Rotary => "rad",
            Motion::Linear => "m",
        }
    }

    /// The unit of an effort on it: `N m` or `N`.
    pub fn effort(self) -> &'static str {
        match self {
            Motion::Rotary => "N m",
            Motion::Linear => "N",
        }
    }

    /// The unit of its coordinate's k-th derivative: `rad`, `rad/s`, `rad/s^2`, ...
    pub fn derivative(self, k: usize) -> String {
        match k {
            0 => self.position().to_owned(),
            1 => format!("{}/s", self.position()),
            _ => format!("{}/s^{k}", self.position()),
        }
    }
}

/// A coupling between two bodies.
#[derive(Clone, Debug)]
pub struct Coupling {
    /// The body on the input side.
    pub from: Located<String>,
    /// The body on the output side.
    pub to: Located<String>,
    /// What kind of coupling.
    pub kind: CouplingKind,
    /// The declared backlash of an elastic coupling: the half width of its dead zone, in the
    /// coupling's own displacement (m along the line of action for a mesh, rad at the `to`
    /// side for a shaft), as a scenario's `backlash: [{ coupling, width }]` gives it. The
    /// design then checks the loop where the gap leaves only part of the stiffness.
    pub backlash: Option<Located<f64>>,
    /// Where the coupling's entry starts.
    pub loc: Loc,
}

/// The kinds of coupling.
#[derive(Clone, Debug, PartialEq)]
pub enum CouplingKind {
    /// Elastic gear mesh: V = 1/2 k (r_from phi_from - r_to phi_to)^2.
    Mesh {
        /// `[r_from, r_to]`.
        radii: [LocExpr; 2],
        /// Mesh stiffness k.
        stiffness: LocExpr,
    },
    /// Elastic shaft, optionally behind a gear stage of ratio i (1 without):
    /// V = 1/2 k (phi_from / i - phi_to)^2, D = 1/2 b (phi_from' / i - phi_to')^2.
    Shaft {
        /// Gear ratio i = phi_from / phi_to at rest, as for a rigid mesh (optional).
        ratio: Option<LocExpr>,
        /// Torsional stiffness k.
        stiffness: LocExpr,
        /// Torsional damping b (optional).
        damping: Option<LocExpr>,
    },
    /// Rigid mesh: phi_to = phi_from / ratio (a holonomic constraint).
    RigidMesh {
        /// Gear ratio i = phi_from / phi_to.
        ratio: LocExpr,
    },
}

impl CouplingKind {
    /// `mesh`, `shaft` or `rigid_mesh`.
    pub fn keyword(&self) -> &'static str {
        self.kind().keyword()
    }

    /// Which kind of coupling this is, without its data.
    pub fn kind(&self) -> CouplingKeyword {
        match self {
            CouplingKind::Mesh { .. } => CouplingKeyword::Mesh,
            CouplingKind::Shaft { .. } => CouplingKeyword::Shaft,
            CouplingKind::RigidMesh { .. } => CouplingKeyword::RigidMesh,
        }
    }
}

/// The `kind:` of a coupling, as a keyword (see [`CouplingKind`] for the data of each kind).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CouplingKeyword {
    /// `mesh`: an elastic gear mesh.
    Mesh,
    /// `shaft`: an elastic shaft.
    Shaft,
    /// `rigid_mesh`: a rigid gear mesh (a holonomic constraint).
    RigidMesh,
}

impl CouplingKeyword {
    /// Whether the coupling is rigid (a holonomic constraint that merges two bodies into one
    /// coordinate) rather than elastic (a spring, with or without damping, between two
    /// coordinates).
    pub fn is_rigid(self) -> bool {
        match self {
            CouplingKeyword::RigidMesh => true,
            CouplingKeyword::Mesh | CouplingKeyword::Shaft => false,
        }
    }
}

keywords!(CouplingKeyword {
    Mesh => "mesh",
    Shaft => "shaft",
    RigidMesh => "rigid_mesh",
});

/// `equations:`
#[derive(Clone, Debug, PartialEq)]
pub struct Equations {
    /// Coordinate names.
    pub coordinates: Vec<Located<String>>,
    /// The input symbol (usually `u`).
    pub input: Located<String>,
    /// The tracked coordinate.
    pub output: Located<String>,
    /// Each equation `lhs = rhs`, parsed.
    pub equations: Vec<Equation>,
}

/// One equation of motion.
#[derive(Clone, Debug)]
pub struct Equation {
    /// Left-hand side.
    pub lhs: Expr,
    /// Right-hand side.
    pub rhs: Expr,
    /// The equation's text as written.
    pub text: String,
    /// Location of the YAML string.
    pub loc: Loc,
}

/// `normal_form:`
#[derive(Clone, Debug, PartialEq)]
pub struct NormalFormSpec {
    /// Order n.
    pub order: Located<usize>,
    /// n expressions: the coefficients of x1..xn.
    pub theta_f: Vec<LocExpr>,
    /// The input gain.
    pub theta_g: LocExpr,
}

/// `disturbance:`, the bound delta_d of (6) on the lumped disturbance d of the normal form.
#[derive(Clone, Debug, PartialEq)]
pub enum Disturbance {
    /// `{ bound: delta_d }`: delta_d >= 0 given in normal-form units.
    Bound(Located<f64>),
    /// `{ torque, at }` or `{ torques: [...] }`: bounds on unmodelled torques (N m) acting on
    /// bodies; the design refers them to the input and through theta_g to delta_d.
    Torques(Vec<DisturbanceTorque>),
}

/// One bounded unmodelled torque (friction, load) on a body.
#[derive(Clone, Debug, PartialEq)]
pub struct DisturbanceTorque {
    /// The bound |tau| <= torque (N m), > 0.
    pub torque: Located<f64>,
    /// The body it acts on (a train's body; `None`: the input).
    pub at: Option<Located<String>>,
}

/// `controller:`
#[derive(Clone, Debug)]
pub struct ControllerSpec {
    /// The sliding surface (`surface:` or `bandwidth:`).
    pub surface: Located<Surface>,
    /// The switching term.
    pub switching: Switching,
    /// The adaptive law.
    pub adaptation: Adaptation,
    /// Controller sample time Ts > 0 (s).
    pub sample_time: Located<f64>,
    /// Optional symmetric limit |u| <= limit.
    pub actuator_limit: Option<Located<f64>>,
    /// What u is on a sample whose inputs or result are not finite.
    pub fault_output: FaultOutput,
    /// Raise a fault flag when u stays clamped at the actuator limit longer than this (s).
    pub saturation_fault_after: Option<Located<f64>>,
    /// Raise a fault flag when the sliding surface stays outside the boundary layer longer
    /// than this (s): the law no longer slides.
    pub layer_fault_after: Option<Located<f64>>,
    /// How the state is estimated when the model has `sensors`.
    pub estimator: EstimatorSpec,
    /// `reference_filter: { bandwidth }` (rad/s): the generated code also gets an (n+1)-th
    /// order filter that turns a set-point into w, w', .., w^(n).
    pub reference_filter: Option<Located<f64>>,
    /// `zeros: neglect`: with damped couplings (zeros in y / u, relative degree below the
    /// order), design on the reduced form that keeps the poles and the static gain and drops
    /// the zeros. Without it such a train is refused by the design, with the zeros and the
    /// reason.
    pub zeros: Option<Located<ZeroHandling>>,
    /// `backlash: plan`: on a motor and a load coupled by a backlashed link and read by an
    /// encoder each, the step plans the gap (the motor placed on the flank the load's torque
    /// presses, [`crate::control::gap_plan`]) instead of running the adaptive law through it.
    pub backlash: Option<Located<BacklashLaw>>,
    /// Where `controller:` is.
    pub loc: Loc,
}

/// A sensor of an angle.
#[derive(Clone, Debug, PartialEq)]
pub struct Sensor {
    /// The body (or coordinate) whose angle it measures.
    pub body: Located<String>,
    /// Its kind.
    pub kind: SensorKind,
    /// Counts per revolution of an encoder (a positive whole number).
    pub counts_per_rev: Option<Located<f64>>,
    /// An encoder's count in its body's unit (a linear scale's 1e-6 m), given in place of
    /// `counts_per_rev`.
    pub step: Option<Located<f64>>,
    /// A second sensor: the lost motion between its body and the output (rad at the output,
    /// a gearbox's backlash as its data sheet gives it); the estimator then trusts its reading
    /// no closer than that.
    pub backlash: Option<Located<f64>>,
    /// An encoder's travel: the largest |reading| it gives (a linear scale's stroke, m);
    /// `None`: one revolution.
    pub travel: Option<Located<f64>>,
}

impl Sensor {
    /// The largest |reading|: the `travel` given, else one revolution (2 pi rad).
    pub fn travel(&self) -> f64 {
        self.travel
            .as_ref()
            .map_or(std::f64::consts::TAU, |t| t.value)
    }

    /// The quantisation step in the body's unit (2 pi / counts, or the `resolution` given),
    /// 0 for an ideal angle sensor.
    pub fn resolution(&self) -> f64 {
        match (&self.step, &self.counts_per_rev) {
            (Some(s), _) => s.value,
            (None, Some(c)) => std::f64::consts::TAU / c.value,
            (None, None) => 0.0,
        }
    }

    /// The encoder as messages name it: its counts per revolution or its step, in the unit of
    /// `motion`, how the body it reads moves.
    pub fn describe(&self, motion: Motion) -> String {
        match (&self.step, &self.counts_per_rev) {
            (Some(s), _) => format!("an encoder of step {:e} {}", s.value, motion.position()),
            (None, Some(c)) => format!("an encoder of {} counts per revolution", c.value),
            (None, None) => "an ideal angle sensor".to_owned(),
        }
    }
}

/// `sensors[].kind`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SensorKind {
    /// An incremental encoder: the angle quantised to `counts_per_rev`.
    Encoder,
    /// An ideal angle sensor (no quantisation).
    Angle,
}

keywords!(SensorKind {
    Encoder => "encoder",
    Angle => "angle",
});

/// `controller.estimator:` how the state is estimated from the sensor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EstimatorSpec {
    /// The method.
    pub kind: EstimatorKind,
    /// The observer's bandwidth (rad/s); `None`: 3 times the tracking bandwidth.
    pub bandwidth: Option<f64>,
    /// The K-filters' disturbance pole (rad/s); `None`: the design's choice (5 times the
    /// tracking bandwidth, or faster where that leaves the sampled loop unstable in the box).
    pub disturbance_bandwidth: Option<Located<f64>>,
    /// How many times the sensor's own rounding noise (step^2 / 12) the K-filters' Kalman
    /// design takes the reading's noise to be (`None`: the design's choice, 1 or more where
    /// the loop with the filters is unstable somewhere in the box or u hums).
    pub noise_factor: Option<Located<f64>>,
}

/// `controller.estimator.kind`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EstimatorKind {
    /// Kreisselmeier filters of y and u on the disturbance-absorbing model: the estimate is
    /// affine in the adapted coefficients, and its error decays with the filter's poles for
    /// every coefficient in the box.
    KFilter,
    /// A current-estimator observer of the nominal normal form (the comparison method: its
    /// error equation depends on how far the true coefficients are from nominal).
    Observer,
}

keywords!(EstimatorKind {
    KFilter => "kfilter",
    Observer => "observer",
});

/// `fault_output:`, what the controller outputs on a sample whose inputs (or result) are not
/// finite: a broken sensor must not keep the drive at its last, possibly full, torque.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FaultOutput {
    /// u = 0 (the default): the drive is released.
    Zero,
    /// The last good u is held.
    Hold,
}

/// `controller.zeros:`, what the design does with the zeros of y / u.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ZeroHandling {
    /// Design on the reduced form (the zeros dropped, the static gain kept), allowed when every
    /// zero lies far beyond the bandwidth.
    Neglect,
    /// Design on the reduced form and pass the reference through the inverse of the nominal
    /// zero polynomial, so that y itself tracks w (exact at the nominal zeros), at any distance
    /// of the zeros from the bandwidth.
    Compensate,
}

/// `controller.backlash:`, how the step meets a declared backlash.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BacklashLaw {
    /// The adaptive law tracks through the gap (the default).
    Through,
    /// The gap plan: the motor is placed on the flank the load's torque presses
    /// ([`crate::control::gap_plan`]).
    Plan,
}

keywords!(BacklashLaw {
    Through => "through",
    Plan => "plan",
});

keywords!(ZeroHandling {
    Neglect => "neglect",
    Compensate => "compensate",
});

keywords!(FaultOutput {
    Zero => "zero",
    Hold => "hold",
});

/// `surface:` either poles of p(lambda) or its coefficients a1..a(n-1), or `bandwidth:`.
#[derive(Clone, Debug, PartialEq)]
pub enum Surface {
    /// `controller.bandwidth` (rad/s): all n-1 poles at -bandwidth.
    Bandwidth(f64),
    /// n-1 real poles (complex poles are given as coefficients).
    Poles(Vec<f64>),
    /// a1..a(n-1) (the leading coefficient is 1).
    Coefficients(Vec<f64>),
}

/// `switching:` (every key optional: the design chooses what is not given).
#[derive(Clone, Debug, PartialEq)]
pub struct Switching {
    /// beta (default: `margin` times delta_d).
    pub gain: Option<Located<f64>>,
    /// beta / delta_d when beta is chosen (default [`crate::control::SWITCHING_MARGIN`]).
    pub margin: Option<Located<f64>>,
    /// sign, saturation or tanh (default: sign when `gain` is given, saturation otherwise).
    pub function: SwitchFunction,
    /// Boundary-layer width phi of saturation and tanh (default: chosen from beta and T_s).
    pub width: Option<Located<f64>>,
}

/// The switching function.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SwitchFunction {
    /// sgn(s), as printed.
    Sign,
    /// sat(s / width).
    Saturation,
    /// tanh(s / width).
    Tanh,
}

keywords!(SwitchFunction {
    Sign => "sign",
    Saturation => "saturation",
    Tanh => "tanh",
});

/// The one owner of the switching functions: the keyword (in `keywords.rs`), whether a
/// boundary layer is needed, and the evaluation the reference controller uses. Generated code
/// lowers each variant in `gearforge-codegen`'s `ir/lower.rs` to the same arithmetic.
impl SwitchFunction {
    /// Whether the function is continuous with a boundary-layer `width` (saturation and tanh
    /// are; sign is discontinuous and has no width).
    pub fn needs_width(self) -> bool {
        match self {
            SwitchFunction::Sign => false,
            SwitchFunction::Saturation | SwitchFunction::Tanh => true,
        }
    }

    /// psi(s) for boundary-layer width `width` (ignored by sign; sign(0) = 0).
    ///
    /// ```
    /// use gearforge_core::model::SwitchFunction;
    /// assert_eq!(SwitchFunction::Sign.eval(-3.0, 1.0), -1.0);
    /// assert_eq!(SwitchFunction::Saturation.eval(0.5, 2.0), 0.25);
    /// assert_eq!(SwitchFunction::Saturation.eval(5.0, 2.0), 1.0);
    /// assert_eq!(SwitchFunction::Tanh.eval(0.0, 2.0), 0.0);
    /// ```
    pub fn eval(self, s: f64, width: f64) -> f64 {
        match self {
            SwitchFunction::Sign => {
                if s > 0.0 {
                    1.0
                } else if s < 0.0 {
                    -1.0
                } else {
                    0.0
                }
            }
            SwitchFunction::Saturation => (s / width).clamp(-1.0, 1.0),
            SwitchFunction::Tanh => (s / width).tanh(),
        }
    }
}

/// `adaptation:`
#[derive(Clone, Debug, PartialEq)]
pub struct Adaptation {
    /// lumped (default) or per_coefficient.
    pub structure: Structure,
    /// F (per_coefficient) or the normalised gain Gamma (lumped); default: chosen from
    /// `convergence_time`.
    pub gain: Option<Located<Gain>>,
    /// The time constant (s) of the estimates' convergence on the design motion, from which
    /// the gains are chosen when `gain` (or `gamma`) is not given.
    pub convergence_time: Option<Located<f64>>,
    /// gamma, the theta_g gain of per_coefficient (ignored by lumped).
    pub gamma: Option<Located<f64>>,
    /// Initial estimates by estimate name (default: nominal values).
    pub initial: BTreeMap<String, Located<f64>>,
    /// Projection onto the bounds from the parameter ranges.
    pub projection: Projection,
    /// Optional sigma-modification (0 or absent: none).
    pub sigma: Option<Located<f64>>,
    /// `hold: true`: the estimates stay at their start (the projection box is that point).
    pub hold: Option<Located<bool>>,
}

/// Adaptation structure.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Structure {
    /// One estimate per lumped unknown.
    Lumped,
    /// The paper's law: one estimate per unknown coefficient.
    PerCoefficient,
}

keywords!(Structure {
    Lumped => "lumped",
    PerCoefficient => "per_coefficient",
});

/// Projection policy.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Projection {
    /// Project onto the box the parameter ranges give.
    Auto,
    /// No projection: the printed law.
    None,
}

keywords!(Projection {
    Auto => "auto",
    None => "none",
});

/// A gain: scalar, diagonal or full matrix (row-major).
#[derive(Clone, Debug, PartialEq)]
pub enum Gain {
    /// `50`: 50 I.
    Scalar(f64),
    /// `[1, 2, 3]`: diag(1, 2, 3).
    Diagonal(Vec<f64>),
    /// `[[..], [..]]`: a full matrix (checked symmetric positive definite at design).
    Matrix(Vec<Vec<f64>>),
}

impl PartialEq for Body {
    fn eq(&self, o: &Self) -> bool {
        self.name == o.name
            && self.inertia == o.inertia
            && self.damping == o.damping
            && self.motion == o.motion
    }
}

impl PartialEq for Coupling {
    fn eq(&self, o: &Self) -> bool {
        self.from == o.from
            && self.to == o.to
            && self.kind == o.kind
            && self.backlash.as_ref().map(|b| b.value) == o.backlash.as_ref().map(|b| b.value)
    }
}

impl PartialEq for Equation {
    fn eq(&self, o: &Self) -> bool {
        self.lhs == o.lhs && self.rhs == o.rhs && self.text == o.text
    }
}

impl PartialEq for ControllerSpec {
    fn eq(&self, o: &Self) -> bool {
        self.surface == o.surface
            && self.switching == o.switching
            && self.adaptation == o.adaptation
            && self.sample_time == o.sample_time
            && self.actuator_limit == o.actuator_limit
    }
}
