//! Lowering a [`Design`] to the IR: [`ControllerIr::new`] and the sum chains it builds.

use super::{
    Assign, BinOp, ControllerIr, EstimateIr, EstimatorIr, Expr, Func, Local, Operand, Place,
    Precision, StateVar, ZeroFilterIr, check_name, check_prefix,
};
use crate::CodegenError;
use gearforge_core::control::{
    Design, EstimatorDesign, kfilter::KFilter, zero_filter::ReadingStage,
};
use gearforge_core::model::SwitchFunction;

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

/// A design constant in `precision`, refused when NaN or infinite, or when `precision` cannot
/// represent it ([`representable`]).
pub(super) fn constant(precision: Precision, what: &str, v: f64) -> Result<f64, CodegenError> {
    representable(precision, what, finite(what, v)?)
}

/// A finite `v` rounded to `precision`, refused when the rounding overflows to infinity or
/// flushes a nonzero value to zero (f32: beyond 3.4e38 or below 1.4e-45 in magnitude).
fn representable(precision: Precision, what: &str, v: f64) -> Result<f64, CodegenError> {
    let r = round(precision, v);
    if r.is_infinite() || (r == 0.0 && v != 0.0) {
        return Err(CodegenError::OutOfRange {
            what: what.to_owned(),
            value: v,
            precision,
        });
    }
    Ok(r)
}

/// An interval's bounds in `precision`, refused when NaN or reversed (infinite bounds are
/// allowed: a projection may be one-sided).
fn bounds(precision: Precision, what: &str, lo: f64, hi: f64) -> Result<(f64, f64), CodegenError> {
    if lo.is_nan() || hi.is_nan() || lo > hi {
        return Err(CodegenError::NonFinite {
            what: format!("{what} [{lo}, {hi}]"),
            value: f64::NAN,
        });
    }
    let one = |v: f64| {
        if v.is_infinite() {
            Ok(v)
        } else {
            representable(precision, what, v)
        }
    };
    Ok((one(lo)?, one(hi)?))
}

/// Removes locals that are never read (s is kept: the state stores it), so that generated code
/// has no unused variables whatever the design's zeros.
fn prune(
    estimator: Option<&mut EstimatorIr>,
    law: &mut Vec<Assign>,
    adaptation: &mut Vec<Assign>,
    commit: &[Assign],
) {
    fn reads(e: &Expr, out: &mut Vec<Local>) {
        match e {
            Expr::Op(Operand::Local(l)) => out.push(*l),
            Expr::Op(_) => {}
            Expr::Bin(_, a, b) => {
                reads(a, out);
                reads(b, out);
            }
            Expr::Neg(a) | Expr::Call(_, a) => reads(a, out),
            Expr::Select(c, a, b) => {
                cond_reads(c, out);
                reads(a, out);
                reads(b, out);
            }
        }
    }
    fn cond_reads(c: &super::Cond, out: &mut Vec<Local>) {
        match c {
            super::Cond::Cmp(_, a, b) => {
                reads(a, out);
                reads(b, out);
            }
            super::Cond::And(a, b) | super::Cond::Or(a, b) => {
                cond_reads(a, out);
                cond_reads(b, out);
            }
            super::Cond::Not(a) => cond_reads(a, out),
        }
    }
    let mut estimator = estimator;
    let mut none = Vec::new();
    let update = match estimator.as_mut() {
        Some(e) => &mut e.update,
        None => &mut none,
    };
    loop {
        let mut used = vec![Local::S, Local::Num, Local::Den];
        for a in update
            .iter()
            .chain(law.iter())
            .chain(adaptation.iter())
            .chain(commit)
        {
            reads(&a.expr, &mut used);
        }
        let keep = |a: &Assign| match a.dst {
            Place::Local(l) => used.contains(&l),
            _ => true,
        };
        let before = update.len() + law.len() + adaptation.len();
        update.retain(keep);
        law.retain(keep);
        adaptation.retain(keep);
        if update.len() + law.len() + adaptation.len() == before {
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
        if let Some(e @ EstimatorDesign::Observer(_)) = &d.estimator {
            return Err(CodegenError::Unsupported(format!(
                "model `{}` uses `estimator: {{ kind: {} }}`, which runs in `simulate` with the \
                 reference controller only; the generated code carries the K-filter \
                 (`kind: kfilter`, the default)",
                d.model,
                e.kind().keyword()
            )));
        }
        if precision == Precision::F32 && d.gap_plan.is_some() {
            return Err(CodegenError::Unsupported(format!(
                "model `{}` in f32: {}; generate it with `--precision f64` (on a target without a \
                 double-precision FPU, f64 runs in software)",
                d.model,
                gearforge_core::control::gap_plan::F32_REFUSAL
            )));
        }
        if precision == Precision::F32
            && let Some(EstimatorDesign::KFilter(kf)) = &d.estimator
            && let Some(why) = gearforge_core::control::kfilter::f32_limit(kf)
        {
            return Err(CodegenError::Unsupported(format!(
                "model `{}` in f32: {why}; generate it with `--precision f64` (on a target \
                 without a double-precision FPU, f64 runs in software)",
                d.model
            )));
        }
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
        let c = |what: &str, v: f64| constant(precision, what, v);
        let interval = |what: &str, lo: f64, hi: f64| bounds(precision, what, lo, hi);

        let let_ = |l: Local, e: Expr| Assign {
            dst: Place::Local(l),
            expr: e,
        };
        let estimator = match &d.estimator {
            Some(EstimatorDesign::KFilter(kf)) => Some(lower_kfilter(d, kf, precision)?),
            _ => None,
        };
        // The law reads the measured state, or the estimate.
        let xop = |i: usize| {
            if estimator.is_some() {
                Operand::Local(Local::Xhat(i))
            } else {
                Operand::X(i)
            }
        };
        let zero_filter = match &d.zero_filter {
            Some(zf) => Some(lower_zero_filter(zf, n, precision)?),
            None => None,
        };
        // The law's reference: w, or the zero filter's wz.
        let wop = |k: usize| {
            if zero_filter.is_some() {
                Operand::Local(Local::Wz(k))
            } else {
                Operand::W(k)
            }
        };
        let mut law = Vec::new();
        // e_k = w_k - x_k (shared by s and v).
        for k in 0..n {
            law.push(let_(
                Local::E(k),
                Expr::bin(BinOp::Sub, Expr::op(wop(k)), Expr::op(xop(k))),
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
        let mut v = Chain::from(Expr::op(wop(n)));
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
                ch.add_scaled(c("regressor entry", *rv)?, Expr::op(xop(i)), false);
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
        if estimator.is_some() {
            // The disturbance estimate zhat_n.
            num.push(Expr::op(Operand::Local(Local::Dhat)), true);
        }
        for (i, kf) in d.known_f.iter().enumerate() {
            num.add_scaled(c("known theta_f", *kf)?, Expr::op(xop(i)), true);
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
            Some(l) => Some(representable(precision, "actuator limit", l)?),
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
        let mut commit = Vec::new();
        for j in 0..m {
            let est = &d.estimates[j];
            check_name(&est.name)?;
            let initial = c("initial estimate", est.initial)?;
            estimates.push(EstimateIr {
                name: est.name.clone(),
                initial,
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
                if lo == hi && lo == initial {
                    // A box that is a point (the design holds the estimate at its start): the
                    // clamp gives that point back whatever the update, so none is emitted.
                    Expr::op(Operand::Rho(j))
                } else {
                    Expr::Call(Func::Clamp(lo, hi), Box::new(next))
                }
            } else {
                next
            };
            if expr != Expr::op(Operand::Rho(j)) {
                adaptation.push(let_(Local::RhoNext(j), expr));
                commit.push(Assign {
                    dst: Place::Rho(j),
                    expr: Expr::op(Operand::Local(Local::RhoNext(j))),
                });
            }
        }
        let mut estimator = estimator;
        prune(estimator.as_mut(), &mut law, &mut adaptation, &commit);
        // The gap plan runs in place of the law and its estimator: no adaptation, no frame to
        // move (the plan stores angles the rebase does not know), no layer.
        let mut layer_fault = d.layer_fault_samples.map(|n| (n, d.width));
        if let Some(plan) = &d.gap_plan {
            let (gap_estimator, gap_law) = super::gap::lower(plan, precision)?;
            estimator = Some(gap_estimator);
            law = gap_law;
            adaptation.clear();
            commit.clear();
            layer_fault = None;
        }
        let reference_filter = match &d.reference_filter {
            Some(rf) => Some(lower_reference_filter(rf, precision)?),
            None => None,
        };
        // The gap plan's frame is fixed (its filters store angles the rebase does not move):
        // neither the readings' frame nor the reference filter's may move with it.
        let frame_free = d.frame_free() && d.gap_plan.is_none();
        let rebase = match &estimator {
            Some(e) if frame_free => Some(lower_rebase(d, e, precision)?),
            _ => None,
        };
        let reference_rebase = (frame_free && reference_filter.is_some())
            .then(|| vec![moved_by(StateVar::Q(0), Expr::op(Operand::SetPointShift))]);
        let design_notes = d
            .rationale
            .iter()
            .map(|c| {
                format!("{}: {}", c.quantity, c.value)
                    .chars()
                    .map(|ch| {
                        if ch.is_ascii_graphic() || ch == ' ' {
                            ch
                        } else {
                            '?'
                        }
                    })
                    .collect::<String>()
                    .replace("*/", "* /")
                    .replace("/*", "/ *")
            })
            .collect();
        Ok(ControllerIr {
            design_notes,
            reduced: d.relative_degree < d.order,
            prefix: d.model.clone(),
            output_motion: d.output_motion,
            precision,
            n,
            m,
            estimates,
            sample_time: ts,
            law,
            actuator_limit,
            fault_hold: d.fault_output == gearforge_core::model::FaultOutput::Hold,
            saturation_fault_samples: d
                .saturation_fault_samples
                .filter(|_| d.actuator_limit.is_some()),
            layer_fault,
            adaptation,
            commit,
            switching: d.switching,
            estimator,
            reference_filter,
            rebase,
            reference_rebase,
            zero_filter,
        })
    }
}

/// `v = v - by`.
fn moved_by(v: StateVar, by: Expr) -> Assign {
    Assign {
        dst: Place::State(v),
        expr: Expr::bin(BinOp::Sub, Expr::op(Operand::State(v)), by),
    }
}

/// The stored angles moved with the readings' frame, in the order of
/// `gearforge_core::control::ReferenceController::rebase`: the last reading (or the reading
/// filter's last raw reading) less shift[0], and a second encoder's offset less
/// (shift[1] - h_0 shift[0]).
fn lower_rebase(
    d: &Design,
    e: &EstimatorIr,
    precision: Precision,
) -> Result<Vec<Assign>, CodegenError> {
    let shift = |k| Expr::op(Operand::Shift(k));
    let mut out = Vec::new();
    if e.y_prev {
        out.push(moved_by(StateVar::YPrev, shift(0)));
    }
    if e.reading_stages > 0 {
        out.push(moved_by(StateVar::YRead, shift(0)));
    }
    if e.second
        && let Some(h0) = d.second_reading_map()
    {
        let image = Expr::bin(
            BinOp::Mul,
            Expr::op(Operand::Const(constant(
                precision,
                "second sensor map",
                h0,
            )?)),
            shift(0),
        );
        out.push(moved_by(
            StateVar::Y2Offset,
            Expr::bin(BinOp::Sub, shift(1), image),
        ));
    }
    Ok(out)
}

/// The zero compensation's statements (the order of
/// `gearforge_core::control::zero_filter::ZeroFilterDesign::apply`): wz_k = sum_(j=0..n-k)
/// a_j w_(k+j).
fn lower_zero_filter(
    zf: &gearforge_core::control::zero_filter::ZeroFilterDesign,
    n: usize,
    precision: Precision,
) -> Result<ZeroFilterIr, CodegenError> {
    let mut update = Vec::new();
    for k in 0..=n {
        let mut ch = Chain::new();
        for j in 0..=n - k {
            ch.add_scaled(
                constant(precision, "zero compensation", zf.series[j])?,
                Expr::op(Operand::W(k + j)),
                false,
            );
        }
        update.push(Assign {
            dst: Place::Local(Local::Wz(k)),
            expr: ch.finish().unwrap_or(Expr::op(Operand::Const(0.0))),
        });
    }
    Ok(ZeroFilterIr {
        zeros: zf.zeros(),
        update,
    })
}

/// The reference filter's update: q_next_i = sum_j phi_ij q_j + gamma_i r, then q = q_next
/// (the order of `gearforge_core::control::reference_filter::ReferenceFilter::step`).
fn lower_reference_filter(
    rf: &gearforge_core::control::reference_filter::ReferenceFilterDesign,
    precision: Precision,
) -> Result<Vec<Assign>, CodegenError> {
    let c = |what: &str, v: f64| constant(precision, what, v);
    let order = rf.order();
    let mut out = Vec::new();
    for i in 0..order {
        let mut ch = Chain::new();
        for j in 0..order {
            ch.add_scaled(
                c("reference filter transition", rf.phi[i][j])?,
                Expr::op(Operand::State(StateVar::Q(j))),
                false,
            );
        }
        ch.add_scaled(
            c("reference filter input", rf.gamma[i])?,
            Expr::op(Operand::SetPoint),
            false,
        );
        out.push(Assign {
            dst: Place::Local(Local::QNext(i)),
            expr: ch.finish().unwrap_or(Expr::op(Operand::Const(0.0))),
        });
    }
    for i in 0..order {
        out.push(Assign {
            dst: Place::State(StateVar::Q(i)),
            expr: Expr::op(Operand::Local(Local::QNext(i))),
        });
    }
    Ok(out)
}

/// The K-filter's statements, in the reference controller's order of evaluation
/// (`gearforge_core::control::kfilter`): start at rest, advance the filters, theta at the
/// current estimates, zhat, then xhat.
fn lower_kfilter(
    d: &Design,
    kf: &KFilter,
    precision: Precision,
) -> Result<EstimatorIr, CodegenError> {
    let n = d.order;
    let na = kf.order();
    let c = |what: &str, v: f64| constant(precision, what, v);
    let op = Expr::op;
    let local = |l: Local| Expr::op(Operand::Local(l));
    let state = |v: StateVar| Expr::op(Operand::State(v));
    let let_ = |l: Local, e: Expr| Assign {
        dst: Place::Local(l),
        expr: e,
    };
    let store = |v: StateVar, e: Expr| Assign {
        dst: Place::State(v),
        expr: e,
    };
    let zero = || Expr::op(Operand::Const(0.0));
    // `v` times a scale (a copy for omega^0 = 1, which multiplies exactly).
    let unscaled = |v: Local, scale: f64| -> Result<Expr, CodegenError> {
        Ok(if scale == 1.0 {
            local(v)
        } else {
            Expr::bin(
                BinOp::Mul,
                local(v),
                op(Operand::Const(c("filter scale", scale)?)),
            )
        })
    };
    // Delta form: x + (phi x + ..).
    // (x + -t is printed x - t: the same IEEE result.)
    let plus = |x: StateVar, ch: Chain| match ch.finish().unwrap_or_else(zero) {
        Expr::Neg(t) => Expr::bin(BinOp::Sub, state(x), *t),
        e => Expr::bin(BinOp::Add, state(x), e),
    };
    // Held estimates: one filter whose state is the estimate (`kfilter::Held`).
    let held = d.held_filter();
    // Start at rest at the first reading: the deviation filter of y (or the estimate) at 0.
    let rest = |i| match held {
        Some(_) => StateVar::Xs(i),
        None => StateVar::Eta(i),
    };
    let mut start: Vec<Assign> = (0..na).map(|i| store(rest(i), zero())).collect();
    let mut update = Vec::new();
    // With the zeros compensated, the filters are fed the reading through 1 / q(s)
    // (`gearforge_core::control::zero_filter::read`), each stage on its deviation from its input.
    let stages = d.zero_filter.as_ref().map_or(&[][..], |z| &z.reading[..]);
    let reading = if stages.is_empty() {
        // The increment of the raw reading: y_prev holds the last.
        start.push(store(StateVar::YPrev, op(Operand::Meas(0))));
        update.push(let_(
            Local::Dy,
            Expr::bin(BinOp::Sub, op(Operand::Meas(0)), state(StateVar::YPrev)),
        ));
        op(Operand::Meas(0))
    } else {
        let states: usize = stages.iter().map(|st| st.states()).sum();
        for j in 0..states {
            start.push(store(StateVar::Zd(j), zero()));
        }
        start.push(store(StateVar::YRead, op(Operand::Meas(0))));
        update.push(let_(
            Local::Dr,
            Expr::bin(BinOp::Sub, op(Operand::Meas(0)), state(StateVar::YRead)),
        ));
        let mut out = Chain::from(op(Operand::Meas(0)));
        // `at`: the stage's first state; a pair's second is its rate over wn.
        let mut at = 0;
        for (j, st) in stages.iter().enumerate() {
            let din = if j == 0 { Local::Dr } else { Local::ZIn(j) };
            // Each state's next value: its row of Phi - I over the stage's states, and the
            // input's weight (a lag's row is [phi - 1], its weight -beta).
            let (pole, weight, c1) = match *st {
                ReadingStage::Lag { phi_m1, beta } => {
                    ([[phi_m1, 0.0], [0.0, 0.0]], [-beta, 0.0], 0.0)
                }
                ReadingStage::Pair { phi_m1, g, c1 } => (phi_m1, g, c1),
            };
            let k = st.states();
            for r in 0..k {
                let mut ch = Chain::new();
                for (q, p) in pole[r].iter().enumerate().take(k) {
                    ch.add_scaled(
                        c("reading filter pole", *p)?,
                        state(StateVar::Zd(at + q)),
                        false,
                    );
                }
                ch.add_scaled(c("reading filter input", weight[r])?, local(din), false);
                update.push(let_(Local::ZdNext(at + r), plus(StateVar::Zd(at + r), ch)));
            }
            // A pair's output weighs its rate too: x = in + d0 + c1 d1.
            let moved =
                |i: usize| Expr::bin(BinOp::Sub, local(Local::ZdNext(i)), state(StateVar::Zd(i)));
            // The next stage's input moves by this one's and by this stage's deviation; the
            // last stage's output by the increment the filters are driven by.
            let mut next = Expr::bin(BinOp::Add, local(din), moved(at));
            if c1 != 0.0 {
                let rate = Expr::bin(
                    BinOp::Mul,
                    op(Operand::Const(c("reading filter rate", c1)?)),
                    moved(at + 1),
                );
                next = Expr::bin(BinOp::Add, next, rate);
            }
            if j + 1 < stages.len() {
                update.push(let_(Local::ZIn(j + 1), next));
            } else {
                update.push(let_(Local::Dy, next));
            }
            out.push(local(Local::ZdNext(at)), false);
            out.add_scaled(
                c("reading filter rate", c1)?,
                local(Local::ZdNext(at + 1)),
                false,
            );
            at += st.states();
        }
        update.push(let_(Local::Yz, out.finish().unwrap_or_else(zero)));
        for j in 0..states {
            update.push(store(StateVar::Zd(j), local(Local::ZdNext(j))));
        }
        update.push(store(StateVar::YRead, op(Operand::Meas(0))));
        local(Local::Yz)
    };
    // Advance, held: r += phi r + g_dy dy.
    if let Some(h) = held {
        for (i, row) in h.phi.iter().enumerate() {
            let mut e = Chain::new();
            for (j, p) in row.iter().enumerate() {
                e.add_scaled(c("filter transition", *p)?, state(StateVar::Xs(j)), false);
            }
            e.add_scaled(c("filter input", h.g_dy[i])?, local(Local::Dy), false);
            update.push(let_(Local::XsNext(i), plus(StateVar::Xs(i), e)));
        }
        for i in 0..na {
            update.push(store(StateVar::Xs(i), local(Local::XsNext(i))));
        }
    }
    // A second sensor (held): the innovation e2 = (meas[1] - y2_offset) - (h_0 y + sum_i h_i
    // xs_i) of its reading against the estimate's image, and xs += L_2 e2
    // (`gearforge_core::control::second_reading`). The offset is taken at the first reading.
    let second = held.and_then(|h| h.second.as_ref());
    if let Some(s2) = second {
        start.push(store(
            StateVar::Y2Offset,
            Expr::bin(
                BinOp::Sub,
                op(Operand::Meas(1)),
                Expr::bin(
                    BinOp::Mul,
                    op(Operand::Const(c("second sensor map", s2.read[0])?)),
                    op(Operand::Meas(0)),
                ),
            ),
        ));
        let mut image = Chain::new();
        image.add_scaled(c("second sensor map", s2.read[0])?, reading.clone(), false);
        for (i, h) in s2.read.iter().enumerate() {
            image.add_scaled(c("second sensor map", *h)?, local(Local::XsNext(i)), false);
        }
        let e2 = Expr::bin(
            BinOp::Sub,
            Expr::bin(BinOp::Sub, op(Operand::Meas(1)), state(StateVar::Y2Offset)),
            image.finish().unwrap_or_else(zero),
        );
        update.push(let_(Local::E2, e2));
        for (i, l) in s2.gain.iter().enumerate().filter(|(_, l)| **l != 0.0) {
            let corrected = Expr::bin(
                BinOp::Add,
                local(Local::XsNext(i)),
                Expr::bin(
                    BinOp::Mul,
                    op(Operand::Const(c("second sensor gain", *l)?)),
                    local(Local::E2),
                ),
            );
            update.push(let_(Local::XsCorr(i), corrected));
            update.push(store(StateVar::Xs(i), local(Local::XsCorr(i))));
        }
    }
    // The held estimate as the readout sees it: corrected by the second sensor where it is.
    let held_at = |i: usize| match second {
        Some(s2) if s2.gain.get(i).is_some_and(|l| *l != 0.0) => Local::XsCorr(i),
        _ => Local::XsNext(i),
    };
    // Advance: etad += phi etad + g_dy dy, lambda += phi lambda + g_u u_prev.
    for i in (0..na).filter(|_| held.is_none()) {
        let mut e = Chain::new();
        let mut l = Chain::new();
        for j in 0..na {
            let p = c("filter transition", kf.phi[i][j])?;
            e.add_scaled(p, state(StateVar::Eta(j)), false);
            l.add_scaled(p, state(StateVar::Lambda(j)), false);
        }
        e.add_scaled(c("filter input", kf.g_dy[i])?, local(Local::Dy), false);
        update.push(let_(Local::EtaNext(i), plus(StateVar::Eta(i), e)));
        update.push(let_(Local::LambdaNext(i), plus(StateVar::Lambda(i), l)));
    }
    for i in (0..na).filter(|_| held.is_none()) {
        update.push(store(StateVar::Eta(i), local(Local::EtaNext(i))));
        update.push(store(StateVar::Lambda(i), local(Local::LambdaNext(i))));
    }
    if stages.is_empty() {
        update.push(store(StateVar::YPrev, reading.clone()));
    }
    // theta_f, theta_g at the current estimates (held: theta_f[0] alone enters the estimate).
    for i in 0..if held.is_some() { 1 } else { n } {
        let mut t = Chain::constant(c("known theta_f", d.known_f[i])?);
        for (l, row) in d.regressor.iter().enumerate() {
            t.add_scaled(c("regressor entry", row[i])?, op(Operand::Rho(l)), false);
        }
        // In the filters' scaled coordinates: theta_f[i] omega^(i-n) (a zero stays 0).
        let t = match t.finish() {
            Some(t) => Expr::bin(
                BinOp::Mul,
                t,
                op(Operand::Const(c("filter scale", kf.f_scale[i])?)),
            ),
            None => zero(),
        };
        update.push(let_(Local::ThetaF(i), t));
    }
    let mut g = Chain::constant(c("known theta_g", d.known_g)?);
    for (l, ir) in d.input_regressor.iter().enumerate() {
        g.add_scaled(c("input regressor entry", *ir)?, op(Operand::Rho(l)), false);
    }
    let mut g = g.finish().unwrap_or_else(zero);
    if d.projection {
        let (lo, hi) = bounds(precision, "theta_g bounds", d.g_bounds.0, d.g_bounds.1)?;
        g = Expr::Call(Func::Clamp(lo, hi), Box::new(g));
    }
    let g = Expr::bin(
        BinOp::Mul,
        g,
        op(Operand::Const(c("filter scale", kf.g_scale)?)),
    );
    update.push(let_(Local::ThetaG, g));
    // Modal: the estimate zs formed from the filters at the current estimates (held, it is the
    // filter's state).
    if held.is_none() {
        modal_estimate(kf, precision, &mut update)?;
    }
    // xs_i = zs_i + sum_(j=1..i) theta_f[n-j] xs_(i-j) (scaled; held: the filter's r_i),
    // xhat_i = omega^i xs_i.
    for i in 0..n {
        let xs = if held.is_some() {
            held_at(i)
        } else {
            let mut x = Chain::from(local(Local::Zhat(i)));
            for j in 1..=i {
                x.push(
                    Expr::bin(
                        BinOp::Mul,
                        local(Local::ThetaF(n - j)),
                        local(Local::XScaled(i - j)),
                    ),
                    false,
                );
            }
            update.push(let_(Local::XScaled(i), x.finish().unwrap_or_else(zero)));
            Local::XScaled(i)
        };
        // y^(0) = y + xs_0 (the rest part), y^(i) = omega^i xs_i.
        let xhat = if i == 0 {
            Expr::bin(BinOp::Add, reading.clone(), local(xs))
        } else {
            unscaled(xs, kf.x_scale[i])?
        };
        update.push(let_(Local::Xhat(i), xhat));
    }
    // The disturbance estimate omega^n (zs_n - theta_f[0] y; held, r_n for zs_n).
    let zn = if held.is_some() {
        held_at(n)
    } else {
        Local::Zhat(n)
    };
    let mut dz = Chain::from(local(zn));
    dz.push(
        Expr::bin(BinOp::Mul, local(Local::ThetaF(0)), reading.clone()),
        true,
    );
    dz.push(
        Expr::bin(BinOp::Mul, local(Local::ThetaG), state(StateVar::UPrev)),
        true,
    );
    update.push(let_(Local::Dz, dz.finish().unwrap_or_else(zero)));
    update.push(let_(Local::Dhat, unscaled(Local::Dz, kf.x_scale[n])?));
    // After the law: the filter of u moved to rest at the applied u (held: the estimate moved
    // by g_du (u_prev - u)).
    let mut applied = vec![let_(
        Local::Du,
        Expr::bin(BinOp::Sub, state(StateVar::UPrev), op(Operand::U)),
    )];
    let weights = held.map_or(&kf.u_rest[..], |h| &h.g_du[..]);
    let shifted = |i| match held {
        Some(_) => StateVar::Xs(i),
        None => StateVar::Lambda(i),
    };
    let at_u = |i| match held {
        Some(_) => Local::XsAtU(i),
        None => Local::LambdaAtU(i),
    };
    for (i, r) in weights.iter().enumerate().filter(|(_, r)| **r != 0.0) {
        let mut l = Chain::from(state(shifted(i)));
        l.add_scaled(c("filter rest state", *r)?, local(Local::Du), false);
        applied.push(let_(at_u(i), l.finish().unwrap_or_else(zero)));
        applied.push(store(shifted(i), local(at_u(i))));
    }
    applied.push(store(StateVar::UPrev, op(Operand::U)));
    Ok(EstimatorIr {
        order: na,
        start,
        update,
        applied,
        reading_stages: stages.iter().map(|st| st.states()).sum(),
        reading_pairs: reading_pairs(stages),
        held: held.is_some(),
        y_prev: stages.is_empty(),
        second: second.is_some(),
        gap: None,
    })
}

/// The modal K-filters' estimate zs = V w at the current estimates (`KFilter::estimate`):
/// w = theta_g M lambda + sum_p theta_f[p-1] M^p eta - M^na eta, M^p eta by powers.
fn modal_estimate(
    kf: &KFilter,
    precision: Precision,
    update: &mut Vec<Assign>,
) -> Result<(), CodegenError> {
    let na = kf.order();
    let c = |what: &str, v: f64| constant(precision, what, v);
    let local = |l: Local| Expr::op(Operand::Local(l));
    let zero = || Expr::op(Operand::Const(0.0));
    let let_ = |l: Local, e: Expr| Assign {
        dst: Place::Local(l),
        expr: e,
    };
    // (A0 v)_i = v_(i+1) - k_i v_0, the last -(k v_0).
    // (modes v)_i, the row's nonzero entries left to right (block diagonal: one or two).
    let a0 = |v: &dyn Fn(usize) -> Expr, i: usize| -> Result<Expr, CodegenError> {
        let mut ch = Chain::new();
        for (j, m) in kf.modes[i].iter().enumerate() {
            ch.add_scaled(c("filter mode", *m)?, v(j), false);
        }
        Ok(ch.finish().unwrap_or_else(zero))
    };
    for i in 0..na {
        let e = a0(&|j| local(Local::LambdaNext(j)), i)?;
        update.push(let_(Local::A0Lambda(i), e));
    }
    for p in 1..=na {
        for i in 0..na {
            let e = if p == 1 {
                a0(&|j| local(Local::EtaNext(j)), i)?
            } else {
                a0(&|j| local(Local::Power(p - 1, j)), i)?
            };
            update.push(let_(Local::Power(p, i), e));
        }
    }
    // zhat_i = theta_g (A0 lambda)_i + sum_p theta_f[p-1] (A0^p eta)_i - (A0^na eta)_i.
    for i in 0..na {
        let mut z = Chain::from(Expr::bin(
            BinOp::Mul,
            local(Local::ThetaG),
            local(Local::A0Lambda(i)),
        ));
        for p in 1..na {
            z.push(
                Expr::bin(
                    BinOp::Mul,
                    local(Local::ThetaF(p - 1)),
                    local(Local::Power(p, i)),
                ),
                false,
            );
        }
        z.push(local(Local::Power(na, i)), true);
        update.push(let_(Local::Wm(i), z.finish().unwrap_or_else(zero)));
    }
    // zs = V w: back from the modal coordinates.
    for (i, row) in kf.basis.iter().enumerate() {
        let mut z = Chain::new();
        for (j, b) in row.iter().enumerate() {
            z.add_scaled(c("filter basis", *b)?, local(Local::Wm(j)), false);
        }
        update.push(let_(Local::Zhat(i), z.finish().unwrap_or_else(zero)));
    }
    Ok(())
}

/// The reading's lightly damped pairs of zeros inverted with damped poles.
fn reading_pairs(stages: &[ReadingStage]) -> usize {
    stages
        .iter()
        .filter(|st| matches!(st, ReadingStage::Pair { c1, .. } if *c1 != 0.0))
        .count()
}
