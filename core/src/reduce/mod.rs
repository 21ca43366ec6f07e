//! Symbolic reduction: a model's train or equations -> Euler-Lagrange equations -> elimination of
//! every coordinate but the output -> the uncertain normal form (5), with its unknown-parameter
//! structure (known coefficients, lumped unknowns, nominal values, intervals, signs).
//!
//! The algebra is exact ([`poly`]: Laurent polynomials with rational coefficients over atoms);
//! egg simplifies each coefficient for display and every simplified form is verified against
//! the exact one ([`simplify`]).
//!
//! ```
//! let m = gearforge_core::model::load_str(include_str!("../../../models/two_wheel.yaml"), "two_wheel.yaml").unwrap();
//! let d = gearforge_core::reduce::derive(&m).unwrap();
//! assert_eq!(d.normal_form.order, 4);
//! assert_eq!(d.normal_form.lumped.len(), 1);
//! assert!(d.normal_form.theta_f[0].is_zero());
//! assert!(d.normal_form.theta_f[3].known);
//! ```

mod chain;
mod factor;
mod frac;
mod lagrange;
mod linear;
pub mod poly;
mod report;
pub mod simplify;
mod structure;

pub use frac::Frac;
pub use lagrange::MAX_COORDINATES;
pub use report::{to_json, to_latex, to_text};
pub use structure::{Coefficient, InternalZeros, LumpedUnknown, NormalForm, Zero};

use crate::model::{Loc, Model, ModelError, ModelErrors, Plant};
use thiserror::Error;

/// What went wrong in the algebra, before a model location is attached.
#[derive(Clone, Debug, PartialEq, Eq, Error)]
pub enum ReduceError {
    /// Exact arithmetic left its range.
    #[error("{0}")]
    Arithmetic(String),
    /// A polynomial grew beyond the term limit.
    #[error("an intermediate expression grew beyond {0} terms")]
    TooLarge(usize),
    /// A symbol with no role.
    #[error("`{0}` is not a parameter, a coordinate or the input")]
    UnknownSymbol(String),
    /// The equations are not linear in the coordinates and the input.
    #[error("{0}")]
    Nonlinear(String),
}

/// One Euler-Lagrange equation (or given equation) in operator form.
#[derive(Clone, Debug)]
pub struct MotionEquation {
    /// The coordinate it belongs to.
    pub coordinate: String,
    /// The equation as text, `lhs = rhs`.
    pub text: String,
}

/// One elimination step: a coordinate expressed through the output and its derivatives.
#[derive(Clone, Debug)]
pub struct EliminationStep {
    /// The coordinate eliminated.
    pub coordinate: String,
    /// The equation (of this coordinate's neighbour) that was solved for it.
    pub from_equation_of: String,
    /// `coordinate = sum_k coefficient_k * y^(k)`: (derivative order, coefficient).
    pub terms: Vec<(usize, Frac)>,
}

/// The physical train after rigid meshes are eliminated: numeric-ready expressions.
#[derive(Clone, Debug)]
pub struct ReducedTrain {
    /// Coordinates (the representative body of each rigid group).
    pub coordinates: Vec<String>,
    /// Reflected inertia per coordinate.
    pub inertia: Vec<crate::expr::Expr>,
    /// Viscous damping to ground per coordinate (reflected).
    pub damping: Vec<crate::expr::Expr>,
    /// Elastic links between coordinates.
    pub links: Vec<ReducedLink>,
    /// Coordinate the input acts on, and the gain of u on it.
    pub input: usize,
    /// Gain of u on the input coordinate (1 unless the input body is geared to it).
    pub input_gain: crate::expr::Expr,
    /// The output coordinate.
    pub output: usize,
    /// For each body of the model: (coordinate, gain) with phi_body = gain * q_coordinate.
    pub body_map: Vec<(String, usize, crate::expr::Expr)>,
}

impl ReducedTrain {
    /// The coordinate of the body `name` and its gain (phi_body = gain * q_coordinate);
    /// `None` if it is not a body of the train.
    pub fn body(&self, name: &str) -> Option<(usize, &crate::expr::Expr)> {
        self.body_map
            .iter()
            .find(|(b, _, _)| b == name)
            .map(|(_, k, g)| (*k, g))
    }
}

/// An elastic link: relative displacement `ga*q[a] - gb*q[b]`.
#[derive(Clone, Debug)]
pub struct ReducedLink {
    /// Index of the coupling in the model.
    pub coupling: usize,
    /// First coordinate.
    pub a: usize,
    /// Second coordinate.
    pub b: usize,
    /// Gain on `a`.
    pub ga: crate::expr::Expr,
    /// Gain on `b`.
    pub gb: crate::expr::Expr,
    /// Stiffness.
    pub stiffness: crate::expr::Expr,
    /// Damping (0 if none).
    pub damping: crate::expr::Expr,
}

/// The equations of motion as second-order matrices, `M q'' + C q' + K q = b u` (when every
/// operator entry has degree at most 2 in the time derivative).
#[derive(Clone, Debug)]
pub struct LinearSystem {
    /// Coordinates.
    pub coordinates: Vec<String>,
    /// M (row = equation, column = coordinate).
    pub mass: Vec<Vec<crate::expr::Expr>>,
    /// C.
    pub damping: Vec<Vec<crate::expr::Expr>>,
    /// K.
    pub stiffness: Vec<Vec<crate::expr::Expr>>,
    /// b.
    pub input: Vec<crate::expr::Expr>,
    /// The output coordinate.
    pub output: usize,
}

/// Everything the derivation found.
#[derive(Clone, Debug)]
pub struct Derivation {
    /// Model name.
    pub model: String,
    /// Which plant description it started from: `train`, `equations` or `normal_form`.
    pub source: &'static str,
    /// The equations of motion (Euler-Lagrange, or as given).
    pub equations: Vec<MotionEquation>,
    /// The elimination, far end first.
    pub steps: Vec<EliminationStep>,
    /// The normal form (5).
    pub normal_form: NormalForm,
    /// The physical train (train models only).
    pub train: Option<ReducedTrain>,
    /// The equations of motion as matrices (train and equations models, second order).
    pub linear: Option<LinearSystem>,
}

/// A located error for `model` at `loc`.
pub(crate) fn located(
    model: &Model,
    loc: Loc,
    key: &str,
    message: impl Into<String>,
) -> ModelErrors {
    ModelErrors::from(ModelError::new(model.file.clone(), loc, key, message))
}

/// The reduced train of `model` with each rigid mesh of `elastic` (coupling index,
/// stiffness) an elastic shaft of that stiffness behind its ratio: the train a scenario's
/// `compliance` simulates, where the design takes those couplings as rigid. `Err` with the
/// reason where the model has no train or the train does not reduce.
pub(crate) fn compliant_train(
    model: &Model,
    elastic: &[(usize, f64)],
) -> Result<ReducedTrain, String> {
    let Plant::Train(t) = &model.plant else {
        return Err("compliance needs a `train`".to_owned());
    };
    let mut t = t.clone();
    for &(i, k) in elastic {
        let c = t
            .couplings
            .get_mut(i)
            .ok_or_else(|| format!("no coupling {i}"))?;
        let crate::model::CouplingKind::RigidMesh { ratio } = &c.kind else {
            return Err(format!("coupling {i} is not a rigid mesh"));
        };
        let stiffness = crate::expr::Expr::parse(&format!("{k:e}"))
            .map_err(|e| format!("the stiffness {k}: {e}"))?;
        c.kind = crate::model::CouplingKind::Shaft {
            ratio: Some(ratio.clone()),
            stiffness: crate::model::Located {
                value: stiffness,
                loc: c.loc,
            },
            damping: None,
        };
    }
    lagrange::from_train(model, &t)
        .map(|(_, train)| train)
        .map_err(|e| e.to_string())
}

/// Derives the normal form of a model.
///
/// Errors carry the location of the body, coupling or equation they concern.
pub fn derive(model: &Model) -> Result<Derivation, ModelErrors> {
    use crate::timing::{Stage, span};
    let (source, system, train) = match &model.plant {
        Plant::Train(t) => {
            let (sys, reduced) = span(Stage::Lagrangian, || lagrange::from_train(model, t))?;
            ("train", sys, Some(reduced))
        }
        Plant::Equations(eqs) => (
            "equations",
            span(Stage::Lagrangian, || linear::from_equations(model, eqs))?,
            None,
        ),
        Plant::NormalForm(nf) => {
            let normal_form = span(Stage::Structure, || structure::from_spec(model, nf))?;
            return Ok(Derivation {
                model: model.name.value.clone(),
                source: "normal_form",
                equations: Vec::new(),
                steps: Vec::new(),
                normal_form,
                train: None,
                linear: None,
            });
        }
    };
    let (equations, linear) = span(Stage::Lagrangian, || {
        (system.equations_text(), system.matrices())
    });
    let elim = span(Stage::Elimination, || chain::eliminate(model, &system))?;
    let mut normal_form = span(Stage::Structure, || structure::build(model, &system, &elim))?;
    normal_form.train.clone_from(&train);
    Ok(Derivation {
        model: model.name.value.clone(),
        source,
        equations,
        steps: elim.steps,
        normal_form,
        train,
        linear,
    })
}
