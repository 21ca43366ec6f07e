//! The controller IR: one step of [`ReferenceController`](gearforge_core::control::ReferenceController)
//! as straight-line code with fixed sizes, built from a [`Design`].
//!
//! The arithmetic keeps the reference's evaluation order exactly: every sum is a left-associated
//! chain in the reference's accumulation order, so that the f64 code is bit-identical to the
//! reference. Terms with a zero coefficient are skipped and multiplications by exactly 1.0
//! dropped; for finite values this changes at most the sign of a zero result. A coefficient
//! c < 0 in `acc + c*t` is printed as `acc - |c|*t`, which IEEE 754 evaluates identically.

use crate::CodegenError;
use gearforge_core::control::Design;
use gearforge_core::model::SwitchFunction;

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
        }
    }
}

/// A leaf of an expression.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Operand {
    /// w[k] (the reference and its derivatives).
    W(usize),
    /// x[k] (the measured state).
    X(usize),
    /// The current estimate rho[j].
    Rho(usize),
    /// The control input u (after saturation).
    U,
    /// A local.
    Local(Local),
    /// A constant.
    Const(f64),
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
                }
                a.count(c);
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
    /// The estimate rho[j] in the state.
    Rho(usize),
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
    /// The adaptation (gradients, then estimate updates with their projection), run unless the
    /// output saturated.
    pub adaptation: Vec<Assign>,
    /// The switching function (documentation).
    pub switching: SwitchFunction,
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

/// A sum under construction: a left-associated chain `start ± t1 ± t2 ...`.
struct Chain(Option<Expr>);

impl Chain {
    fn new() -> Chain {
        Chain(None)
    }
    fn from(e: Expr) -> Chain {
        Chain(Some(e))
    }
    /// The chain starting at the constant `c` (0 gives an empty chain: 0 + t = t).
    fn constant(c: f64) -> Chain {
        if c == 0.0 {
            Chain(None)
        } else {
            Chain(Some(Expr::op(Operand::Const(c))))
        }
    }
    /// acc + c * t (sub: acc - c * t), skipping c == 0, dropping c == 1, folding the sign of c.
    fn add_scaled(&mut self, c: f64, t: Expr, sub: bool) {
        if c == 0.0 {
            return;
        }
        let neg = (c < 0.0) != sub;
        let mag = c.abs();
        let term = if mag == 1.0 {
            t
        } else {
            Expr::bin(BinOp::Mul, Expr::op(Operand::Const(mag)), t)
        };
        self.push(term, neg);
    }
    /// acc + t (or acc - t).
    fn push(&mut self, term: Expr, neg: bool) {
        self.0 = Some(match self.0.take() {
            None if neg => Expr::Neg(Box::new(term)),
            None => term,
            Some(acc) => Expr::bin(if neg { BinOp::Sub } else { BinOp::Add }, acc, term),
        });
    }
    fn finish(self) -> Option<Expr> {
        self.0
    }
}

fn finite(what: &str, v: f64) -> Result<f64, CodegenError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(CodegenError::NonFinite {
            what: what.to_owned(),
            value: v,
        })
    }
}

/// Rounds a design constant to the target precision (f32 values are stored as the f64 of the
/// nearest f32, which is what the emitters print).
fn round(p: Precision, v: f64) -> f64 {
    match p {
        Precision::F64 => v,
        Precision::F32 => f64::from(v as f32),
    }
}

/// Removes locals that are never read (s is kept: the state stores it), so that generated code
/// has no unused variables whatever the design's zeros.
fn prune(law: &mut Vec<Assign>, adaptation: &mut Vec<Assign>) {
    fn reads(e: &Expr, out: &mut Vec<Local>) {
        match e {
            Expr::Op(Operand::Local(l)) => out.push(*l),
            Expr::Op(_) => {}
            Expr::Bin(_, a, b) => {
                reads(a, out);
                reads(b, out);
            }
            Expr::Neg(a) | Expr::Call(_, a) => reads(a, out),
        }
    }
    loop {
        let mut used = vec![Local::S, Local::Num, Local::Den];
        for a in law.iter().chain(adaptation.iter()) {
            reads(&a.expr, &mut used);
        }
        let keep = |a: &Assign| match a.dst {
            Place::Local(l) => used.contains(&l),
            _ => true,
        };
        let before = law.len() + adaptation.len();
        law.retain(keep);
        adaptation.retain(keep);
        if law.len() + adaptation.len() == before {
            return;
        }
    }
}

impl ControllerIr {
    /// Builds the IR of `design` in `precision`.
    ///
    /// Refuses a prefix that is not a valid symbol prefix ([`check_prefix`]), NaN or infinite
    /// constants (NaN or reversed projection bounds; infinite bounds are allowed), mismatched
    /// dimensions, and an order below 1.
    pub fn new(design: &Design, precision: Precision) -> Result<ControllerIr, CodegenError> {
        let d = design;
        check_prefix(&d.model)?;
        let n = d.order;
        let m = d.estimates.len();
        let dim = |what: &str, ok: bool| {
            if ok {
                Ok(())
            } else {
                Err(CodegenError::Dimension(what.to_owned()))
            }
        };
        dim("order must be at least 1", n >= 1)?;
        dim("surface needs n-1 coefficients", d.surface.len() + 1 == n)?;
        dim("known_f needs n entries", d.known_f.len() == n)?;
        dim(
            "regressor needs m rows of n",
            d.regressor.len() == m && d.regressor.iter().all(|r| r.len() == n),
        )?;
        dim(
            "input_regressor needs m entries",
            d.input_regressor.len() == m,
        )?;
        dim(
            "gain needs m rows of m",
            d.gain.len() == m && d.gain.iter().all(|r| r.len() == m),
        )?;
        let r = |v: f64| round(precision, v);
        let c = |what: &str, v: f64| finite(what, v).map(r);
        let interval = |what: &str, lo: f64, hi: f64| -> Result<(f64, f64), CodegenError> {
            if lo.is_nan() || hi.is_nan() || lo > hi {
                return Err(CodegenError::NonFinite {
                    what: format!("{what} [{lo}, {hi}]"),
                    value: f64::NAN,
                });
            }
            Ok((r(lo), r(hi)))
        };

        let mut law = Vec::new();
        let let_ = |l: Local, e: Expr| Assign {
            dst: Place::Local(l),
            expr: e,
        };
        // e_k = w_k - x_k (shared by s and v).
        for k in 0..n {
            law.push(let_(
                Local::E(k),
                Expr::bin(BinOp::Sub, Expr::op(Operand::W(k)), Expr::op(Operand::X(k))),
            ));
        }
        let e = |k: usize| Expr::op(Operand::Local(Local::E(k)));
        // s = e_(n-1) + sum_k a_k e_k.
        let mut s = Chain::from(e(n - 1));
        for (k, a) in d.surface.iter().enumerate() {
            s.add_scaled(c("surface coefficient", *a)?, e(k), false);
        }
        law.push(let_(
            Local::S,
            s.finish().unwrap_or(Expr::op(Operand::Const(0.0))),
        ));
        // psi = switch(s).
        let sv = Expr::op(Operand::Local(Local::S));
        let width = c("switching width", d.width)?;
        let psi = match d.switching {
            SwitchFunction::Sign => Expr::Call(Func::Sign, Box::new(sv)),
            SwitchFunction::Saturation => Expr::Call(
                Func::Clamp(-1.0, 1.0),
                Box::new(Expr::bin(BinOp::Div, sv, Expr::op(Operand::Const(width)))),
            ),
            SwitchFunction::Tanh => Expr::Call(
                Func::Tanh,
                Box::new(Expr::bin(BinOp::Div, sv, Expr::op(Operand::Const(width)))),
            ),
        };
        law.push(let_(Local::Psi, psi));
        // v = w_n + sum_k a_k e_(k+1) + beta psi.
        let mut v = Chain::from(Expr::op(Operand::W(n)));
        for (k, a) in d.surface.iter().enumerate() {
            v.add_scaled(c("surface coefficient", *a)?, e(k + 1), false);
        }
        v.add_scaled(
            c("switching gain", d.beta)?,
            Expr::op(Operand::Local(Local::Psi)),
            false,
        );
        law.push(let_(
            Local::V,
            v.finish().unwrap_or(Expr::op(Operand::Const(0.0))),
        ));
        // px_j = phi_j . x (a bare x_i is used directly, without a local).
        let mut px: Vec<Option<Expr>> = Vec::new();
        for (j, row) in d.regressor.iter().enumerate() {
            let mut ch = Chain::new();
            for (i, rv) in row.iter().enumerate() {
                ch.add_scaled(c("regressor entry", *rv)?, Expr::op(Operand::X(i)), false);
            }
            px.push(match ch.finish() {
                None => None,
                Some(e @ Expr::Op(_)) => Some(e),
                Some(e) => {
                    law.push(let_(Local::Px(j), e));
                    Some(Expr::op(Operand::Local(Local::Px(j))))
                }
            });
        }
        // num = v - c0.x - sum_j rho_j px_j;  den = g0 + sum_j rho_j gamma_j.
        let mut num = Chain::from(Expr::op(Operand::Local(Local::V)));
        for (i, kf) in d.known_f.iter().enumerate() {
            num.add_scaled(c("known theta_f", *kf)?, Expr::op(Operand::X(i)), true);
        }
        let mut den = Chain::constant(c("known theta_g", d.known_g)?);
        for (j, pxj) in px.iter().enumerate() {
            if let Some(p) = pxj {
                num.push(
                    Expr::bin(BinOp::Mul, Expr::op(Operand::Rho(j)), p.clone()),
                    true,
                );
            }
            den.add_scaled(
                c("input regressor entry", d.input_regressor[j])?,
                Expr::op(Operand::Rho(j)),
                false,
            );
        }
        law.push(let_(
            Local::Num,
            num.finish().unwrap_or(Expr::op(Operand::Const(0.0))),
        ));
        law.push(let_(
            Local::Den,
            den.finish().unwrap_or(Expr::op(Operand::Const(0.0))),
        ));
        if d.projection {
            let (lo, hi) = interval("theta_g bounds", d.g_bounds.0, d.g_bounds.1)?;
            law.push(Assign {
                dst: Place::Reassign(Local::Den),
                expr: Expr::Call(
                    Func::Clamp(lo, hi),
                    Box::new(Expr::op(Operand::Local(Local::Den))),
                ),
            });
        }

        let actuator_limit = match d.actuator_limit {
            Some(l) if l.is_nan() || l < 0.0 => {
                return Err(CodegenError::NonFinite {
                    what: "actuator limit (must be >= 0)".into(),
                    value: l,
                });
            }
            Some(l) => Some(r(l)),
            None => None,
        };

        // Adaptation: g_l = (px_l + gamma_l u) s + sigma (rho_l - nominal_l), then
        // rho_j = clamp(rho_j - Ts sum_l Gamma_jl g_l).
        let mut adaptation = Vec::new();
        let sigma = c("sigma", d.sigma)?;
        let mut g: Vec<bool> = Vec::new();
        for (l, pxl) in px.iter().enumerate() {
            let mut regress = match pxl {
                Some(p) => Chain::from(p.clone()),
                None => Chain::new(),
            };
            regress.add_scaled(
                c("input regressor entry", d.input_regressor[l])?,
                Expr::op(Operand::U),
                false,
            );
            let mut gl = Chain::new();
            if let Some(reg) = regress.finish() {
                gl.push(
                    Expr::bin(BinOp::Mul, reg, Expr::op(Operand::Local(Local::S))),
                    false,
                );
            }
            if sigma != 0.0 {
                let nominal = c("nominal estimate", d.estimates[l].nominal)?;
                let mut diff = Chain::from(Expr::op(Operand::Rho(l)));
                if nominal != 0.0 {
                    // rho - c, or rho + |c| for c < 0 (identical in IEEE 754).
                    diff.push(Expr::op(Operand::Const(nominal.abs())), nominal > 0.0);
                }
                let diff = diff.finish().unwrap_or(Expr::op(Operand::Const(0.0)));
                gl.add_scaled(sigma, diff, false);
            }
            match gl.finish() {
                Some(e) => {
                    adaptation.push(let_(Local::G(l), e));
                    g.push(true);
                }
                None => g.push(false),
            }
        }
        let ts = c("sample time", d.sample_time)?;
        let mut estimates = Vec::new();
        for j in 0..m {
            let est = &d.estimates[j];
            check_name(&est.name)?;
            estimates.push(EstimateIr {
                name: est.name.clone(),
                initial: c("initial estimate", est.initial)?,
            });
            let mut acc = Chain::new();
            for (l, gl) in g.iter().enumerate() {
                if *gl {
                    acc.add_scaled(
                        c("adaptation gain", d.gain[j][l])?,
                        Expr::op(Operand::Local(Local::G(l))),
                        false,
                    );
                }
            }
            let mut next = Chain::from(Expr::op(Operand::Rho(j)));
            if let Some(a) = acc.finish() {
                next.add_scaled(ts, a, true);
            }
            let next = next.finish().unwrap_or(Expr::op(Operand::Rho(j)));
            let expr = if d.projection {
                let (lo, hi) = interval(&format!("bounds of {}", est.name), est.lo, est.hi)?;
                Expr::Call(Func::Clamp(lo, hi), Box::new(next))
            } else {
                next
            };
            if expr != Expr::op(Operand::Rho(j)) {
                adaptation.push(Assign {
                    dst: Place::Rho(j),
                    expr,
                });
            }
        }
        prune(&mut law, &mut adaptation);
        Ok(ControllerIr {
            prefix: d.model.clone(),
            precision,
            n,
            m,
            estimates,
            sample_time: ts,
            law,
            actuator_limit,
            adaptation,
            switching: d.switching,
        })
    }

    /// Floating-point operation counts of one step without faults and saturation.
    pub fn op_count(&self) -> OpCount {
        let mut c = OpCount::default();
        for a in self.law.iter().chain(&self.adaptation) {
            a.expr.count(&mut c);
        }
        c.div += 1; // u = num / den
        c.finite_checks = 2 * self.n + 3; // the inputs, u and s
        if self.actuator_limit.is_some() {
            c.compare += 2;
        }
        c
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
            }
        }
        self.law
            .iter()
            .chain(&self.adaptation)
            .any(|a| walk(&a.expr, f))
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
            }
        }
        self.law
            .iter()
            .chain(&self.adaptation)
            .any(|a| walk(&a.expr))
    }
}
