//! The controller IR: one step of [`ReferenceController`](gearforge_core::control::ReferenceController)
//! as straight-line code with fixed sizes, built from a
//! [`Design`](gearforge_core::control::Design) (the lowering is in `ir/lower.rs`).
//!
//! The arithmetic keeps the reference's evaluation order exactly: every sum is a left-associated
//! chain in the reference's accumulation order, so that the f64 code is bit-identical to the
//! reference. Terms with a zero coefficient are skipped and multiplications by exactly 1.0
//! dropped; for finite values this changes at most the sign of a zero result. A coefficient
//! c < 0 in `acc + c*t` is printed as `acc - |c|*t`, which IEEE 754 evaluates identically.

use crate::CodegenError;
use gearforge_core::model::SwitchFunction;

mod gap;
mod lower;

/// The floating-point type of the generated code.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Precision {
    /// `float` / `f32`.
    F32,
    /// `double` / `f64`.
    F64,
}

impl Precision {
    /// `f32` or `f64`.
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::F64 => "f64",
        }
    }
}

/// A local variable of the step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Local {
    /// e_k = w_k - x_k.
    E(usize),
    /// The surface s.
    S,
    /// The switching function psi(s).
    Psi,
    /// v = a1 e' + ... + w^(n) + beta psi.
    V,
    /// phi_j . x.
    Px(usize),
    /// The numerator of u.
    Num,
    /// The denominator of u.
    Den,
    /// The adaptation gradient of estimate l: Phi_l s + sigma (rho_l - nominal_l).
    G(usize),
    /// K-filter: the updated (modal, deviation) filter of y, entry i.
    EtaNext(usize),
    /// K-filter: the updated filter of u, entry i.
    LambdaNext(usize),
    /// theta_f[i] at the current estimates.
    ThetaF(usize),
    /// theta_g at the current estimates (projected like the law's denominator).
    ThetaG,
    /// (M lambda)_i, M the K-filter's modal dynamics.
    A0Lambda(usize),
    /// (M^p eta)_i: `Power(p, i)`.
    Power(usize, usize),
    /// The observer-form estimate zhat_i / omega^i (scaled; zhat_n is the disturbance's).
    Zhat(usize),
    /// The K-filter's estimate in modal coordinates, entry i (zs = V w).
    Wm(usize),
    /// The estimated state entry y^(i) in the K-filter's scaled coordinates, y^(i) / omega^i.
    XScaled(usize),
    /// The estimated state entry y^(i).
    Xhat(usize),
    /// The disturbance estimate (normal-form units).
    Dhat,
    /// The scaled disturbance estimate, zs_n - theta_f[0] y.
    Dz,
    /// The reading's increment over the sample: y - y_prev, or through 1 / q(s) the sum of
    /// the stages' increments.
    Dy,
    /// The applied input's change, u_prev - u.
    Du,
    /// The filter of u at rest at the applied u, entry i.
    LambdaAtU(usize),
    /// The reference filter's updated state, entry i.
    QNext(usize),
    /// The zero compensation's wz^(i), the reference the law tracks.
    Wz(usize),
    /// The updated estimate rho_j, committed only when every update is finite.
    RhoNext(usize),
    /// The raw reading's increment over the sample, meas - y_read.
    Dr,
    /// The reading's filter: stage j's updated deviation.
    ZdNext(usize),
    /// The reading's filter: the increment of stage j's input (j >= 1; stage 0's is `dr`).
    ZIn(usize),
    /// The reading through 1 / q(s), which the K-filters are fed.
    Yz,
    /// Held estimates (`gearforge_core::control::kfilter::Held`): the updated estimate, entry i.
    XsNext(usize),
    /// Held estimates: the estimate moved by the applied u, entry i.
    XsAtU(usize),
    /// A second sensor: its reading's innovation against the estimate.
    E2,
    /// A second sensor: the estimate corrected by it, entry i.
    XsCorr(usize),
    /// A named local of the gap plan (`gearforge_core::control::gap_plan`): its name is a
    /// fixed identifier of the lowering.
    Named(&'static str),
    /// The gap plan: the value a select chooses where its condition holds, hoisted out of it
    /// when it is a binary operation (`cond ? (a + b) : c` reads as a precedence question to
    /// MISRA C checkers), number i.
    Then(usize),
}

impl Local {
    /// The variable's name in generated code.
    pub fn name(self) -> String {
        match self {
            Local::E(k) => format!("e{k}"),
            Local::S => "s".into(),
            Local::Psi => "psi".into(),
            Local::V => "v".into(),
            Local::Px(j) => format!("px{j}"),
            Local::Num => "num".into(),
            Local::Den => "den".into(),
            Local::G(l) => format!("g{l}"),
            Local::EtaNext(i) => format!("eta_next{i}"),
            Local::LambdaNext(i) => format!("lambda_next{i}"),
            Local::ThetaF(i) => format!("theta_f{i}"),
            Local::ThetaG => "theta_g".into(),
            Local::A0Lambda(i) => format!("a0_lambda{i}"),
            Local::Power(p, i) => format!("pow{p}_{i}"),
            Local::Zhat(i) => format!("zhat{i}"),
            Local::Wm(i) => format!("zm{i}"),
            Local::XScaled(i) => format!("xs{i}"),
            Local::Xhat(i) => format!("xhat{i}"),
            Local::Dhat => "d_hat".into(),
            Local::Dz => "d_scaled".into(),
            Local::Dy => "dy".into(),
            Local::Du => "du".into(),
            Local::LambdaAtU(i) => format!("lambda_at_u{i}"),
            Local::QNext(i) => format!("q_next{i}"),
            Local::Wz(i) => format!("wz{i}"),
            Local::RhoNext(j) => format!("rho_next{j}"),
            Local::Dr => "dr".into(),
            Local::ZdNext(j) => format!("zd_next{j}"),
            Local::ZIn(j) => format!("zin{j}"),
            Local::Yz => "yz".into(),
            Local::XsNext(i) => format!("xs_next{i}"),
            Local::XsAtU(i) => format!("xs_at_u{i}"),
            Local::E2 => "innov2".into(),
            Local::XsCorr(i) => format!("xs_corr{i}"),
            Local::Named(n) => n.to_owned(),
            Local::Then(i) => format!("then{i}"),
        }
    }
}

/// A leaf of an expression.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Operand {
    /// `w[k]` (the reference and its derivatives).
    W(usize),
    /// `x[k]` (the measured state).
    X(usize),
    /// `meas[k]` (a sensor reading, with an estimator).
    Meas(usize),
    /// A variable of the estimator's or the reference filter's state.
    State(StateVar),
    /// The reference filter's set-point `r`.
    SetPoint,
    /// `shift[k]`: how far the frame of reading k moves (`rebase`).
    Shift(usize),
    /// `shift`: how far the set-point's frame moves (`reference_rebase`).
    SetPointShift,
    /// The current estimate `rho[j]`.
    Rho(usize),
    /// The control input u (after saturation).
    U,
    /// A local.
    Local(Local),
    /// A constant.
    Const(f64),
}

/// A variable of the estimator's state (besides the estimates).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum StateVar {
    /// The filter of y, entry i.
    Eta(usize),
    /// The filter of u, entry i.
    Lambda(usize),
    /// The last reading.
    YPrev,
    /// The last applied u.
    UPrev,
    /// The reference filter's state, entry i.
    Q(usize),
    /// The reading's filter 1 / q(s) (`controller.zeros: compensate`): stage j's deviation from
    /// its input.
    Zd(usize),
    /// The reading's filter: the last raw reading.
    YRead,
    /// Held estimates: the estimate (xs_0 .. xs_(n-1), zs_n), entry i.
    Xs(usize),
    /// A second sensor: its reading less the first's image at the first sample.
    Y2Offset,
    /// The gap plan's state, entry i (`gearforge_core::control::gap_plan::GapState`).
    Gap(usize),
}

impl StateVar {
    /// The field of the state it lives in (`eta[2]`, `y_prev`).
    pub fn field(self) -> String {
        match self {
            StateVar::Eta(i) => format!("eta[{i}]"),
            StateVar::Lambda(i) => format!("lambda[{i}]"),
            StateVar::YPrev => "y_prev".into(),
            StateVar::UPrev => "u_prev".into(),
            StateVar::Q(i) => format!("q[{i}]"),
            StateVar::Zd(j) => format!("zd[{j}]"),
            StateVar::YRead => "y_read".into(),
            StateVar::Xs(i) => format!("xs[{i}]"),
            StateVar::Y2Offset => "y2_offset".into(),
            StateVar::Gap(i) => format!("gap[{i}]"),
        }
    }
}

/// A binary operator.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BinOp {
    /// +
    Add,
    /// -
    Sub,
    /// *
    Mul,
    /// /
    Div,
}

/// A function of the generated code.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Func {
    /// sgn: 1, -1 or 0 (NaN gives 0, as in the reference).
    Sign,
    /// clamp(v, lo, hi), a NaN going to lo (the semantics of `gearforge_core::control::project`).
    Clamp(f64, f64),
    /// tanh.
    Tanh,
    /// |x|.
    Abs,
}

/// A comparison of a [`Cond`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CmpOp {
    /// <
    Lt,
    /// <=
    Le,
    /// >
    Gt,
    /// >=
    Ge,
    /// ==
    Eq,
    /// !=
    Ne,
}

impl CmpOp {
    /// The operator's spelling (the same in C and Rust).
    pub fn symbol(self) -> &'static str {
        match self {
            CmpOp::Lt => "<",
            CmpOp::Le => "<=",
            CmpOp::Gt => ">",
            CmpOp::Ge => ">=",
            CmpOp::Eq => "==",
            CmpOp::Ne => "!=",
        }
    }
}

/// A condition of a [`Expr::Select`] (IEEE comparisons: any comparison with NaN but `!=` is
/// false).
#[derive(Clone, Debug, PartialEq)]
pub enum Cond {
    /// a op b.
    Cmp(CmpOp, Box<Expr>, Box<Expr>),
    /// Both (the second evaluated only when the first holds; no expression has side effects).
    And(Box<Cond>, Box<Cond>),
    /// Either.
    Or(Box<Cond>, Box<Cond>),
    /// Not.
    Not(Box<Cond>),
}

impl Cond {
    /// a op b.
    pub fn cmp(op: CmpOp, a: Expr, b: Expr) -> Cond {
        Cond::Cmp(op, Box::new(a), Box::new(b))
    }
    /// self && other.
    pub fn and(self, other: Cond) -> Cond {
        Cond::And(Box::new(self), Box::new(other))
    }
    /// self || other.
    pub fn or(self, other: Cond) -> Cond {
        Cond::Or(Box::new(self), Box::new(other))
    }
    /// !self.
    pub fn not(self) -> Cond {
        Cond::Not(Box::new(self))
    }
    fn exprs(&self) -> Vec<&Expr> {
        match self {
            Cond::Cmp(_, a, b) => vec![a, b],
            Cond::And(a, b) | Cond::Or(a, b) => {
                let mut v = a.exprs();
                v.extend(b.exprs());
                v
            }
            Cond::Not(a) => a.exprs(),
        }
    }
    fn count(&self, c: &mut OpCount) {
        match self {
            Cond::Cmp(_, a, b) => {
                c.compare += 1;
                a.count(c);
                b.count(c);
            }
            Cond::And(a, b) | Cond::Or(a, b) => {
                a.count(c);
                b.count(c);
            }
            Cond::Not(a) => a.count(c),
        }
    }
}

/// An expression tree; evaluation order is the tree's.
#[derive(Clone, Debug, PartialEq)]
pub enum Expr {
    /// A leaf.
    Op(Operand),
    /// A binary operation.
    Bin(BinOp, Box<Expr>, Box<Expr>),
    /// Negation (exact).
    Neg(Box<Expr>),
    /// A function call.
    Call(Func, Box<Expr>),
    /// `cond ? a : b` (only the chosen value is evaluated).
    Select(Box<Cond>, Box<Expr>, Box<Expr>),
}

impl Expr {
    fn op(o: Operand) -> Expr {
        Expr::Op(o)
    }
    fn bin(op: BinOp, a: Expr, b: Expr) -> Expr {
        Expr::Bin(op, Box::new(a), Box::new(b))
    }
    fn count(&self, c: &mut OpCount) {
        match self {
            Expr::Op(_) => {}
            Expr::Bin(op, a, b) => {
                match op {
                    BinOp::Add | BinOp::Sub => c.add += 1,
                    BinOp::Mul => c.mul += 1,
                    BinOp::Div => c.div += 1,
                }
                a.count(c);
                b.count(c);
            }
            Expr::Neg(a) => {
                c.neg += 1;
                a.count(c);
            }
            Expr::Call(f, a) => {
                match f {
                    Func::Sign => c.compare += 2,
                    Func::Clamp(..) => c.compare += 2,
                    Func::Tanh => c.tanh += 1,
                    Func::Abs => {}
                }
                a.count(c);
            }
            // Both sides counted: an upper bound of the path taken.
            Expr::Select(k, a, b) => {
                k.count(c);
                a.count(c);
                b.count(c);
            }
        }
    }
}

/// Where an assignment stores its value.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Place {
    /// A new local (`let` / a declaration).
    Local(Local),
    /// A local assigned again (C: plain assignment; Rust: shadowing `let`).
    Reassign(Local),
    /// The estimate `rho[j]` in the state.
    Rho(usize),
    /// A variable of the estimator's state.
    State(StateVar),
}

/// One statement of straight-line code.
#[derive(Clone, Debug, PartialEq)]
pub struct Assign {
    /// The destination.
    pub dst: Place,
    /// The value.
    pub expr: Expr,
}

/// One adapted estimate as the generated code sees it.
#[derive(Clone, Debug, PartialEq)]
pub struct EstimateIr {
    /// Its name (a validated identifier; appears in comments and Rust string literals).
    pub name: String,
    /// Initial value.
    pub initial: f64,
}

/// The K-filter estimator of an output-feedback design, as straight-line code: the step reads
/// one sensor value `meas[0]` instead of the state.
#[derive(Clone, Debug, PartialEq)]
pub struct EstimatorIr {
    /// The filter order n_a = n + 1 (the length of `eta` and `lambda`).
    pub order: usize,
    /// Run once, on the first sample (the filters start at rest at the first reading).
    pub start: Vec<Assign>,
    /// The filters' update, the coefficients at the current estimates, the estimate zhat and the
    /// state estimate xhat (at the start of the law).
    pub update: Vec<Assign>,
    /// After the law, with `u` the applied input: the filter of u moved to rest at it, and
    /// `u_prev`.
    pub applied: Vec<Assign>,
    /// The states of the reading's filter 1 / q(s), one per zero (`zd` and `y_read` in the
    /// state; 0 without one).
    pub reading_stages: usize,
    /// Its lightly damped pairs of zeros, inverted with damped poles (0: none).
    pub reading_pairs: usize,
    /// Whether the estimates are held and the filters realised as one filter of the estimate
    /// (`xs` in the state instead of `eta` and `lambda`).
    pub held: bool,
    /// Whether the state keeps the last reading `y_prev` (not with the reading's filter, whose
    /// stages give the increment).
    pub y_prev: bool,
    /// Whether a second sensor corrects the held filter (`meas[1]`, and `y2_offset` in the
    /// state).
    pub second: bool,
    /// The gap plan in place of the K-filters and the law: the initial values of its state
    /// `gap` (`start`, `update` and `applied` are then the plan's; the step reads the load's
    /// `meas[0]` and the motor's `meas[1]`).
    pub gap: Option<Vec<f64>>,
}

/// The zero compensation of `controller.zeros: compensate`: w in, the law's reference
/// wz = w / q(s) out, as the series of 1 / q(s) (`gearforge_core::control::zero_filter`).
#[derive(Clone, Debug, PartialEq)]
pub struct ZeroFilterIr {
    /// The number of zeros m.
    pub zeros: usize,
    /// wz .. wz^(n) (at the start of the law).
    pub update: Vec<Assign>,
}

/// Floating-point operation counts of one step (the path without faults, saturation off).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct OpCount {
    /// Additions and subtractions.
    pub add: usize,
    /// Multiplications.
    pub mul: usize,
    /// Divisions.
    pub div: usize,
    /// Negations.
    pub neg: usize,
    /// Comparisons (switching, clamps, actuator limit; not the finiteness checks).
    pub compare: usize,
    /// tanh calls.
    pub tanh: usize,
    /// Finiteness checks (inputs, u and s).
    pub finite_checks: usize,
}

impl OpCount {
    /// add + mul + div (the arithmetic flops; negations, comparisons and tanh not included).
    pub fn flops(&self) -> usize {
        self.add + self.mul + self.div
    }
}

/// The controller of one design, ready for the emitters.
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerIr {
    /// Symbol prefix (the model name).
    pub prefix: String,
    /// How the output moves: the unit of the reading `meas[0]` and of the rebase's shift
    /// (documentation).
    pub output_motion: gearforge_core::model::Motion,
    /// Floating-point type.
    pub precision: Precision,
    /// Order n (x has n entries, w n+1).
    pub n: usize,
    /// Number of estimates m.
    pub m: usize,
    /// The estimates.
    pub estimates: Vec<EstimateIr>,
    /// Sample time Ts (documentation only; the arithmetic has it inlined).
    pub sample_time: f64,
    /// Surface, switching, numerator and denominator (with its projection), in order.
    pub law: Vec<Assign>,
    /// Symmetric actuator limit.
    pub actuator_limit: Option<f64>,
    /// On a faulted sample, hold the last good u (else output 0).
    pub fault_hold: bool,
    /// Raise the long-saturation fault after this many consecutive clamped samples.
    pub saturation_fault_samples: Option<u32>,
    /// Raise the off-layer fault after this many consecutive samples with |s| above the
    /// layer's width (the count, the width).
    pub layer_fault: Option<(u32, f64)>,
    /// The adaptation (gradients, then the updated estimates with their projection, into
    /// [`Local::RhoNext`]), run unless the output saturated.
    pub adaptation: Vec<Assign>,
    /// The updated estimates' commit, `rho[j] = rho_next_j`, run only when every updated
    /// estimate is finite (else the estimates are kept and a fault is raised).
    pub commit: Vec<Assign>,
    /// The switching function (documentation).
    pub switching: SwitchFunction,
    /// The design's numbers as `quantity: value` lines (documentation, printable ASCII without
    /// comment delimiters).
    pub design_notes: Vec<String>,
    /// The estimator, when the design measures only y: the step then takes `meas` (one entry).
    pub estimator: Option<EstimatorIr>,
    /// The reference filter's update (its order is n + 1), when the design has one.
    pub reference_filter: Option<Vec<Assign>>,
    /// `rebase`: the stored angles moved with the readings' frame (`None` where the law
    /// depends on the absolute angle, or without an estimator: the state is then given).
    pub rebase: Option<Vec<Assign>>,
    /// `reference_rebase`: the reference filter's angle moved with the set-point's frame.
    pub reference_rebase: Option<Vec<Assign>>,
    /// Whether the design neglects zeros of y / u (`controller.zeros: neglect`): the state the
    /// step takes is then the reduced form's (documentation).
    pub reduced: bool,
    /// The zero compensation, with `controller.zeros: compensate`.
    pub zero_filter: Option<ZeroFilterIr>,
}

/// Checks that `name` is a symbol prefix the generated code may use: `[a-z][a-z0-9_]*`, at
/// most 64 characters, not a C or Rust keyword nor a name the generated code itself uses (the
/// model-name rule of [`gearforge_core::model::prefix_problem`]).
///
/// ```
/// use gearforge_codegen::check_prefix;
/// assert!(check_prefix("two_wheel").is_ok());
/// assert!(check_prefix("x; system(\"rm\")").is_err());
/// assert!(check_prefix("int").is_err());
/// assert!(check_prefix("core").is_err());
/// ```
pub fn check_prefix(name: &str) -> Result<(), CodegenError> {
    match gearforge_core::model::prefix_problem(name) {
        Some(why) => Err(CodegenError::BadIdentifier {
            name: name.to_owned(),
            why,
        }),
        None => Ok(()),
    }
}

/// Checks a name that reaches comments and string literals: `[A-Za-z][A-Za-z0-9_]*`, at most
/// 64 characters, not a keyword ([`gearforge_core::model::symbol_problem`]).
fn check_name(name: &str) -> Result<(), CodegenError> {
    match gearforge_core::model::symbol_problem(name) {
        Some(why) => Err(CodegenError::BadIdentifier {
            name: name.to_owned(),
            why,
        }),
        None => Ok(()),
    }
}

impl ControllerIr {
    /// Floating-point operation counts of one step without faults and saturation.
    pub fn op_count(&self) -> OpCount {
        let mut c = OpCount::default();
        let update = self.estimator.iter().flat_map(|e| &e.update);
        let zf = self.zero_filter.iter().flat_map(|z| &z.update);
        for a in zf.chain(update).chain(&self.law).chain(&self.adaptation) {
            a.expr.count(&mut c);
        }
        c.div += 1; // u = num / den
        // The inputs, u and s, and the updated estimates before their commit.
        c.finite_checks = self.n + 1 + self.inputs() + 2 + self.commit.len();
        if self.actuator_limit.is_some() {
            c.compare += 2;
        }
        c
    }

    /// Every statement: the estimator's, the law's and the adaptation's.
    fn statements(&self) -> impl Iterator<Item = &Assign> {
        let est = self
            .estimator
            .iter()
            .flat_map(|e| e.start.iter().chain(&e.update));
        let rf = self
            .reference_filter
            .iter()
            .chain(&self.rebase)
            .chain(&self.reference_rebase)
            .flatten();
        let zf = self.zero_filter.iter().flat_map(|z| &z.update);
        zf.chain(est)
            .chain(&self.law)
            .chain(&self.adaptation)
            .chain(&self.commit)
            .chain(rf)
    }

    /// The length of the step's measurement: n (the state), or with an estimator the sensor
    /// readings (1, or 2 with a second sensor).
    pub fn inputs(&self) -> usize {
        match &self.estimator {
            Some(e) => 1 + usize::from(e.second || e.gap.is_some()),
            None => self.n,
        }
    }

    /// Whether the step calls tanh.
    pub fn uses_tanh(&self) -> bool {
        self.switching == SwitchFunction::Tanh
    }

    /// Whether any expression uses the given function kind.
    pub fn uses(&self, f: fn(&Func) -> bool) -> bool {
        fn walk(e: &Expr, f: fn(&Func) -> bool) -> bool {
            match e {
                Expr::Op(_) => false,
                Expr::Bin(_, a, b) => walk(a, f) || walk(b, f),
                Expr::Neg(a) => walk(a, f),
                Expr::Call(g, a) => f(g) || walk(a, f),
                Expr::Select(k, a, b) => {
                    k.exprs().into_iter().any(|e| walk(e, f)) || walk(a, f) || walk(b, f)
                }
            }
        }
        self.statements().any(|a| walk(&a.expr, f))
    }

    /// Whether a constant anywhere is infinite (projection bounds may be).
    pub fn has_infinite_constant(&self) -> bool {
        fn walk(e: &Expr) -> bool {
            match e {
                Expr::Op(Operand::Const(c)) => c.is_infinite(),
                Expr::Op(_) => false,
                Expr::Bin(_, a, b) => walk(a) || walk(b),
                Expr::Neg(a) => walk(a),
                Expr::Call(Func::Clamp(lo, hi), a) => {
                    lo.is_infinite() || hi.is_infinite() || walk(a)
                }
                Expr::Call(_, a) => walk(a),
                Expr::Select(k, a, b) => k.exprs().into_iter().any(walk) || walk(a) || walk(b),
            }
        }
        self.statements().any(|a| walk(&a.expr))
    }
}
