//! Lowering the gap plan (`gearforge_core::control::gap_plan`) to the IR: the step of
//! `GapPlan::read`, `GapPlan::law` and `GapPlan::applied` in their order of evaluation, each
//! branch of the reference a [`Expr::Select`] over values computed the reference's way.
//!
//! The plan's state is the array `gap` (indices [`Slot`]); every new value is a local first and
//! stored at the end of the law, so that each expression reads the state as the sample began.

use super::{
    Assign, BinOp, CmpOp, Cond, EstimatorIr, Expr, Func, Local, Operand, Place, Precision, StateVar,
};
use crate::CodegenError;
use gearforge_core::control::gap_plan::{self, GapPlan, catch, phase};

/// The entries of the state `gap`, in `GapState`'s order.
#[derive(Clone, Copy)]
#[repr(usize)]
enum Slot {
    Z0,
    Z1,
    Z2,
    Sigma,
    From,
    To,
    Count,
    Load0,
    Load1,
    P00,
    P01,
    P11,
    Firm,
    Phase,
    Since,
    KnockSamples,
    Decay,
    /// The knock's seven entries start here.
    Knock,
    Kappa = 24,
    Knocked,
}

/// The length of `gap`.
const SLOTS: usize = Slot::Knocked as usize + 1;

fn st(s: Slot) -> Expr {
    Expr::op(Operand::State(StateVar::Gap(s as usize)))
}
fn knock(i: usize) -> Expr {
    Expr::op(Operand::State(StateVar::Gap(Slot::Knock as usize + i)))
}
fn l(name: &'static str) -> Expr {
    Expr::op(Operand::Local(Local::Named(name)))
}
fn k(v: f64) -> Expr {
    Expr::op(Operand::Const(v))
}
fn w(i: usize) -> Expr {
    Expr::op(Operand::W(i))
}
fn meas(i: usize) -> Expr {
    Expr::op(Operand::Meas(i))
}
fn add(a: Expr, b: Expr) -> Expr {
    Expr::bin(BinOp::Add, a, b)
}
fn sub(a: Expr, b: Expr) -> Expr {
    Expr::bin(BinOp::Sub, a, b)
}
fn mul(a: Expr, b: Expr) -> Expr {
    Expr::bin(BinOp::Mul, a, b)
}
fn div(a: Expr, b: Expr) -> Expr {
    Expr::bin(BinOp::Div, a, b)
}
fn abs(a: Expr) -> Expr {
    Expr::Call(Func::Abs, Box::new(a))
}
fn sel(c: Cond, a: Expr, b: Expr) -> Expr {
    Expr::Select(Box::new(c), Box::new(a), Box::new(b))
}
fn cmp(op: CmpOp, a: Expr, b: Expr) -> Cond {
    Cond::cmp(op, a, b)
}
/// A flag local (1 or 0) is set.
fn is(name: &'static str) -> Cond {
    cmp(CmpOp::Eq, l(name), k(1.0))
}
/// 1, -1 or 0 as `v` > `band`, < -`band` or neither (`gap_plan::flank`).
fn flank(v: Expr, band: f64) -> Expr {
    sel(
        cmp(CmpOp::Gt, v.clone(), k(band)),
        k(1.0),
        // (-0 compares as 0: printed as 0)
        sel(
            cmp(CmpOp::Lt, v, k(if band == 0.0 { 0.0 } else { -band })),
            k(-1.0),
            k(0.0),
        ),
    )
}

/// The statements of one section.
#[derive(Default)]
struct Code(Vec<Assign>);

impl Code {
    fn let_(&mut self, name: &'static str, e: Expr) {
        self.0.push(Assign {
            dst: Place::Local(Local::Named(name)),
            expr: e,
        });
    }
    /// A flag local: 1 where `c` holds, else 0.
    fn flag(&mut self, name: &'static str, c: Cond) {
        self.let_(name, sel(c, k(1.0), k(0.0)));
    }
    fn set(&mut self, s: Slot, e: Expr) {
        self.set_at(s as usize, e);
    }
    fn set_at(&mut self, i: usize, e: Expr) {
        self.0.push(Assign {
            dst: Place::State(StateVar::Gap(i)),
            expr: e,
        });
    }
    /// The quintic of `gap_plan::quintic` at the local `t` into `p`, `dp`, `ddp`.
    fn quintic(&mut self, t: &'static str, names: [&'static str; 4]) {
        let [t2, p, dp, ddp] = names;
        self.let_(t2, mul(l(t), l(t)));
        let poly = |a: f64, b: f64, c: f64| add(mul(sub(mul(k(a), l(t)), k(b)), l(t)), k(c));
        self.let_(p, mul(mul(poly(6.0, 15.0, 10.0), l(t2)), l(t)));
        self.let_(dp, mul(poly(30.0, 60.0, 30.0), l(t2)));
        self.let_(ddp, mul(poly(120.0, 180.0, 60.0), l(t)));
    }
}

/// A left-associated sum of `c_i v_i`, zero coefficients skipped and ones dropped (the order of
/// `GapPlan::applied`).
fn dot(terms: &[(f64, Expr)]) -> Expr {
    let mut acc: Option<Expr> = None;
    for (c, v) in terms {
        if *c == 0.0 {
            continue;
        }
        let t = if *c == 1.0 {
            v.clone()
        } else {
            mul(k(*c), v.clone())
        };
        acc = Some(match acc {
            None => t,
            Some(a) => add(a, t),
        });
    }
    acc.unwrap_or_else(|| k(0.0))
}

/// `stmts` with every select's first value that is a binary operation computed into a local
/// before its statement (`Local::Then`, numbered from `next`); the values are pure, so the
/// results are the same.
fn hoist(stmts: Vec<Assign>, next: &mut usize) -> Vec<Assign> {
    fn lift(e: Expr, out: &mut Vec<Assign>, next: &mut usize) -> Expr {
        match e {
            Expr::Op(_) => e,
            Expr::Bin(op, a, b) => Expr::bin(op, lift(*a, out, next), lift(*b, out, next)),
            Expr::Neg(a) => Expr::Neg(Box::new(lift(*a, out, next))),
            Expr::Call(f, a) => Expr::Call(f, Box::new(lift(*a, out, next))),
            Expr::Select(c, a, b) => {
                let c = lift_cond(*c, out, next);
                let a = lift(*a, out, next);
                let b = lift(*b, out, next);
                let a = if matches!(a, Expr::Bin(..)) {
                    let local = Local::Then(*next);
                    *next += 1;
                    out.push(Assign {
                        dst: Place::Local(local),
                        expr: a,
                    });
                    Expr::op(Operand::Local(local))
                } else {
                    a
                };
                Expr::Select(Box::new(c), Box::new(a), Box::new(b))
            }
        }
    }
    fn lift_cond(c: Cond, out: &mut Vec<Assign>, next: &mut usize) -> Cond {
        match c {
            Cond::Cmp(op, a, b) => Cond::cmp(op, lift(*a, out, next), lift(*b, out, next)),
            Cond::And(a, b) => lift_cond(*a, out, next).and(lift_cond(*b, out, next)),
            Cond::Or(a, b) => lift_cond(*a, out, next).or(lift_cond(*b, out, next)),
            Cond::Not(a) => lift_cond(*a, out, next).not(),
        }
    }
    let mut out = Vec::new();
    for a in stmts {
        let expr = lift(a.expr, &mut out, next);
        out.push(Assign { dst: a.dst, expr });
    }
    out
}

/// The plan's step as the estimator's sections and the law: (estimator, law).
pub(super) fn lower(
    plan: &GapPlan,
    precision: Precision,
) -> Result<(EstimatorIr, Vec<Assign>), CodegenError> {
    let c = |what: &str, v: f64| super::lower::constant(precision, what, v);
    let ratio = c("the gap plan's ratio", plan.ratio)?;
    let j1 = c("the motor's inertia", plan.motor_inertia)?;
    let b1 = c("the motor's damping", plan.motor_damping)?;
    let j2 = c("the load's inertia", plan.load_inertia)?;
    let b2 = c("the load's damping", plan.load_damping)?;
    let gain = c("the input's gain", plan.input_gain)?;
    let g = c("the half gap", plan.half_gap)?;
    let compliance = c("the compliance", plan.compliance)?;
    let coulomb = c("the Coulomb torque", plan.coulomb)?;
    let q = plan.load_resolution;
    let ts = c("the sample time", plan.sample_time)?;
    let kk = f64::from(plan.crossing_samples);
    let tau = plan.free_time();
    let a = plan.free_decay;
    let bw = plan.loop_bandwidth;
    let v0 = catch::RELEASE_VELOCITY;
    let h = plan.lookahead;
    let t = gap_plan::CROSSING_TIME;
    let rep = catch::REPOSITION;

    // The first sample: the filters start at the readings.
    let mut start = Code::default();
    start.set(Slot::Z0, meas(1));
    start.set(Slot::Z1, k(0.0));
    start.set(Slot::Z2, k(0.0));
    start.set(Slot::Load0, meas(0));
    start.set(Slot::Load1, k(0.0));
    start.set(Slot::P00, k(c("q^2", q * q)?));
    start.set(Slot::P01, k(0.0));
    start.set(Slot::P11, k(c("v0^2", v0 * v0)?));

    // The readings: the motor's filter, then the load's.
    let mut up = Code::default();
    up.let_("innov2", sub(meas(1), st(Slot::Z0)));
    let z = ["z0", "z1", "z2"];
    let zs = [Slot::Z0, Slot::Z1, Slot::Z2];
    for ((name, slot), gain) in z.iter().zip(zs).zip(&plan.gain) {
        let li = c("the motor filter's gain", *gain)?;
        up.let_(name, add(st(slot), mul(k(li), l("innov2"))));
    }
    up.let_("ls", add(st(Slot::P00), k(c("q^2 / 12", q * q / 12.0)?)));
    up.let_("lg0", div(st(Slot::P00), l("ls")));
    up.let_("lg1", div(st(Slot::P01), l("ls")));
    up.let_("le", sub(meas(0), st(Slot::Load0)));
    let firm = || cmp(CmpOp::Eq, st(Slot::Firm), k(1.0));
    // Where the last sample pressed a flank, the load's filter restarts at the reading and the
    // motor's velocity; otherwise it takes the reading.
    let q2 = k(c("q^2", q * q)?);
    let v02 = k(c("v0^2", v0 * v0)?);
    let load_filter = [
        (
            "load0",
            meas(0),
            add(st(Slot::Load0), mul(l("lg0"), l("le"))),
        ),
        (
            "load1",
            div(l("z1"), k(ratio)),
            add(st(Slot::Load1), mul(l("lg1"), l("le"))),
        ),
        ("p00", q2, sub(st(Slot::P00), mul(l("lg0"), st(Slot::P00)))),
        (
            "p01",
            k(0.0),
            sub(st(Slot::P01), mul(l("lg0"), st(Slot::P01))),
        ),
        ("p11", v02, sub(st(Slot::P11), mul(l("lg1"), st(Slot::P01)))),
    ];
    for (name, restart, update) in load_filter {
        up.let_(name, sel(firm(), restart, update));
    }

    // The phase at rest.
    let mut law = Code::default();
    let rest = (1..5)
        .map(|i| cmp(CmpOp::Lt, abs(w(i)), k(catch::REST)))
        .reduce(Cond::and)
        .unwrap_or_else(|| cmp(CmpOp::Eq, k(0.0), k(0.0)));
    law.flag("rest", rest);
    law.flag(
        "to_watch",
        cmp(CmpOp::Eq, st(Slot::Phase), k(phase::MOVE))
            .and(cmp(CmpOp::Lt, st(Slot::Count), k(kk)).not())
            .and(cmp(CmpOp::Eq, st(Slot::Sigma), k(0.0))),
    );
    law.flag(
        "knock_over",
        cmp(CmpOp::Eq, st(Slot::Phase), k(phase::KNOCK)).and(cmp(
            CmpOp::Ge,
            mul(st(Slot::KnockSamples), k(ts)),
            knock(5),
        )),
    );
    law.flag(
        "released",
        is("rest").and(is("to_watch").not()).and(is("knock_over")),
    );
    law.let_(
        "phase1",
        sel(
            is("rest").not(),
            k(phase::MOVE),
            sel(
                is("to_watch").or(is("knock_over")),
                k(phase::WATCH),
                st(Slot::Phase),
            ),
        ),
    );
    law.let_(
        "since1",
        sel(
            is("rest").and(is("to_watch").or(is("knock_over"))),
            k(0.0),
            st(Slot::Since),
        ),
    );
    law.let_("knocked1", sel(is("released"), k(1.0), st(Slot::Knocked)));
    law.let_("p01r", sel(is("released"), k(0.0), l("p01")));
    law.let_(
        "p11r",
        sel(is("released"), k(c("v0^2", v0 * v0)?), l("p11")),
    );
    // The judgement of the watched load, and the knock's gain the last knock measured.
    law.flag(
        "judge",
        cmp(CmpOp::Eq, l("phase1"), k(phase::WATCH)).and(cmp(
            CmpOp::Ge,
            l("since1"),
            k(plan.watch_samples),
        )),
    );
    law.flag("measure", is("judge").and(is("knocked1")));
    law.let_("given", sub(l("load1"), mul(knock(1), st(Slot::Decay))));
    let (glo, ghi) = catch::KNOCK_GAINS;
    law.let_(
        "kappa",
        sel(
            is("measure"),
            Expr::Call(
                Func::Clamp(glo, ghi),
                Box::new(div(abs(l("given")), knock(3))),
            ),
            st(Slot::Kappa),
        ),
    );
    law.let_("knocked2", sel(is("measure"), k(0.0), l("knocked1")));
    law.let_("stop", add(l("load0"), mul(l("load1"), k(tau))));
    law.let_("miss", sub(l("stop"), w(0)));
    law.flag(
        "far",
        cmp(
            CmpOp::Gt,
            abs(l("miss")),
            k(c("the catch's band", catch::BAND * q)?),
        ),
    );
    law.flag("begin", is("judge").and(is("far")));
    law.let_("dv", div(sub(w(0), l("stop")), k(tau)));
    let (vlo, vhi) = catch::APPROACH;
    law.let_(
        "v_rel",
        Expr::Call(
            Func::Clamp(vlo, vhi),
            Box::new(div(abs(l("dv")), l("kappa"))),
        ),
    );
    law.let_(
        "t2",
        add(
            k(rep),
            div(
                k(c("the approach", (catch::STANDOFF + catch::OVERRUN) * q)?),
                l("v_rel"),
            ),
        ),
    );
    let knock_start = [
        l("load0"),
        l("load1"),
        flank(l("dv"), 0.0),
        l("v_rel"),
        l("t2"),
        add(add(l("t2"), k(rep)), k(0.01)),
        mul(st(Slot::Sigma), k(g)),
    ];
    let kn = ["k0", "k1", "k2", "k3", "k4", "k5", "k6"];
    for (i, e) in knock_start.into_iter().enumerate() {
        law.let_(kn[i], sel(is("begin"), e, knock(i)));
    }
    law.let_("phase2", sel(is("begin"), k(phase::KNOCK), l("phase1")));
    law.let_("kt", sel(is("begin"), k(0.0), st(Slot::KnockSamples)));
    law.let_("decay", sel(is("begin"), k(1.0), st(Slot::Decay)));
    law.let_(
        "since2",
        sel(is("judge").and(is("far").not()), k(0.0), l("since1")),
    );
    law.flag("knocking", cmp(CmpOp::Eq, l("phase2"), k(phase::KNOCK)));

    // The knock's flank: to the standoff, the approach, back to the gap's middle.
    law.let_("kt_s", mul(l("kt"), k(ts)));
    law.let_(
        "yp",
        add(l("k0"), mul(mul(l("k1"), k(tau)), sub(k(1.0), l("decay")))),
    );
    law.let_("vp", mul(l("k1"), l("decay")));
    law.let_(
        "stand",
        mul(l("k2"), k(c("the standoff", g - catch::STANDOFF * q)?)),
    );
    law.let_(
        "d_end",
        add(l("stand"), mul(mul(l("k2"), l("k3")), sub(l("k4"), k(rep)))),
    );
    let seg1 = || cmp(CmpOp::Lt, l("kt_s"), k(rep));
    let seg2 = || cmp(CmpOp::Lt, l("kt_s"), l("k4"));
    law.let_("back", div(sub(l("kt_s"), l("k4")), k(rep)));
    law.let_(
        "ka",
        sel(
            seg1(),
            div(l("kt_s"), k(rep)),
            sel(
                seg2(),
                k(0.0),
                sel(cmp(CmpOp::Gt, l("back"), k(1.0)), k(1.0), l("back")),
            ),
        ),
    );
    law.quintic("ka", ["ka2", "kp", "kdp", "kddp"]);
    law.let_("span_k", sub(l("stand"), l("k6")));
    law.let_(
        "d",
        sel(
            seg1(),
            add(l("k6"), mul(l("span_k"), l("kp"))),
            sel(
                seg2(),
                add(
                    l("stand"),
                    mul(mul(l("k2"), l("k3")), sub(l("kt_s"), k(rep))),
                ),
                mul(l("d_end"), sub(k(1.0), l("kp"))),
            ),
        ),
    );
    law.let_(
        "dd",
        sel(
            seg1(),
            div(mul(l("span_k"), l("kdp")), k(rep)),
            sel(
                seg2(),
                mul(l("k2"), l("k3")),
                Expr::Neg(Box::new(div(mul(l("d_end"), l("kdp")), k(rep)))),
            ),
        ),
    );
    law.let_(
        "ddd",
        sel(
            seg1(),
            div(mul(l("span_k"), l("kddp")), k(rep * rep)),
            sel(
                seg2(),
                k(0.0),
                Expr::Neg(Box::new(div(mul(l("d_end"), l("kddp")), k(rep * rep)))),
            ),
        ),
    );

    // The flank plan.
    law.let_("f", add(mul(k(j2), w(2)), mul(k(b2), w(1))));
    let hh = 0.5 * h * h;
    law.let_(
        "ahead",
        add(
            mul(k(j2), add(add(w(2), mul(k(h), w(3))), mul(k(hh), w(4)))),
            mul(k(b2), add(add(w(1), mul(k(h), w(2))), mul(k(hh), w(3)))),
        ),
    );
    law.let_("want", flank(l("ahead"), gap_plan::REST_TORQUE));
    law.flag(
        "cross",
        cmp(CmpOp::Ne, l("want"), st(Slot::To)).and(cmp(CmpOp::Ge, st(Slot::Count), k(kk))),
    );
    law.let_("from1", sel(is("cross"), st(Slot::Sigma), st(Slot::From)));
    law.let_("to1", sel(is("cross"), l("want"), st(Slot::To)));
    law.let_("count1", sel(is("cross"), k(0.0), st(Slot::Count)));
    law.let_("tc", div(l("count1"), k(kk)));
    law.let_("tc1", sel(cmp(CmpOp::Gt, l("tc"), k(1.0)), k(1.0), l("tc")));
    law.quintic("tc1", ["tc2", "cp", "cdp", "cddp"]);
    law.let_("span", sub(l("to1"), l("from1")));
    law.let_("sig1", add(l("from1"), mul(l("span"), l("cp"))));
    law.flag(
        "pressed",
        cmp(CmpOp::Ge, l("count1"), k(kk))
            .and(cmp(CmpOp::Gt, mul(l("f"), l("sig1")), k(0.0)))
            .and(cmp(CmpOp::Gt, abs(l("f")), k(catch::FIRM_TORQUE))),
    );
    let knocking = || is("knocking");
    law.let_(
        "th",
        sel(
            knocking(),
            add(l("yp"), l("d")),
            add(add(w(0), mul(l("sig1"), k(g))), mul(l("f"), k(compliance))),
        ),
    );
    law.let_(
        "dth",
        sel(
            knocking(),
            add(l("vp"), l("dd")),
            add(w(1), mul(div(mul(l("span"), l("cdp")), k(t)), k(g))),
        ),
    );
    law.let_(
        "ddth",
        sel(
            knocking(),
            sub(l("ddd"), div(l("vp"), k(tau))),
            add(w(2), mul(div(mul(l("span"), l("cddp")), k(t * t)), k(g))),
        ),
    );
    law.let_("fs", sel(knocking(), k(0.0), l("f")));
    // The motor's loop.
    law.let_("r0", mul(k(ratio), l("th")));
    law.let_("r1", mul(k(ratio), l("dth")));
    law.let_("r2", mul(k(ratio), l("ddth")));
    law.let_(
        "known",
        add(
            div(l("fs"), k(ratio)),
            mul(flank(l("r1"), gap_plan::STILL), k(coulomb)),
        ),
    );
    law.0.push(Assign {
        dst: Place::Local(Local::S),
        expr: sub(l("r0"), l("z0")),
    });
    let s = || Expr::op(Operand::Local(Local::S));
    law.let_(
        "pd",
        add(
            mul(k(2.0 * bw), sub(l("r1"), l("z1"))),
            mul(k(bw * bw), s()),
        ),
    );
    law.0.push(Assign {
        dst: Place::Local(Local::Num),
        expr: add(
            sub(
                add(add(mul(k(j1), l("r2")), mul(k(b1), l("r1"))), l("known")),
                l("z2"),
            ),
            mul(k(j1), l("pd")),
        ),
    });
    law.0.push(Assign {
        dst: Place::Local(Local::Den),
        expr: k(gain),
    });
    // The new state.
    for (i, name) in z.iter().enumerate() {
        law.set(zs[i], l(name));
    }
    law.set(Slot::Sigma, sel(knocking(), k(0.0), l("sig1")));
    law.set(Slot::From, sel(knocking(), k(0.0), l("from1")));
    law.set(Slot::To, sel(knocking(), k(0.0), l("to1")));
    law.set(Slot::Count, sel(knocking(), k(kk), l("count1")));
    law.set(Slot::Load0, l("load0"));
    law.set(Slot::Load1, l("load1"));
    law.set(Slot::P00, l("p00"));
    law.set(Slot::P01, l("p01r"));
    law.set(Slot::P11, l("p11r"));
    law.set(Slot::Firm, sel(knocking(), k(0.0), l("pressed")));
    law.set(Slot::Phase, l("phase2"));
    law.set(Slot::Since, l("since2"));
    law.set(Slot::KnockSamples, l("kt"));
    law.set(Slot::Decay, l("decay"));
    for (i, name) in kn.iter().enumerate() {
        law.set_at(Slot::Knock as usize + i, l(name));
    }
    law.set(Slot::Kappa, l("kappa"));
    law.set(Slot::Knocked, l("knocked2"));

    // After the law, u applied: the filters over the sample, and the clocks.
    let mut ap = Code::default();
    let u = Expr::op(Operand::U);
    let applied_torque = if gain == 1.0 { u } else { mul(k(gain), u) };
    ap.let_("torque", sub(applied_torque, l("known")));
    let za = ["za0", "za1", "za2"];
    for ((name, row), input) in za.iter().zip(&plan.transition).zip(&plan.input) {
        let mut terms = Vec::new();
        for (a, slot) in row.iter().zip(zs) {
            terms.push((c("the motor filter's transition", *a)?, st(slot)));
        }
        terms.push((c("the motor filter's input", *input)?, l("torque")));
        ap.let_(name, dot(&terms));
    }
    for (i, name) in za.iter().enumerate() {
        ap.set(zs[i], l(name));
    }
    let free = || cmp(CmpOp::Ne, st(Slot::Firm), k(1.0));
    let cf = tau * (1.0 - a);
    let keep = |s: Slot, e: Expr| sel(free(), e, st(s));
    ap.set(
        Slot::Load0,
        keep(
            Slot::Load0,
            add(st(Slot::Load0), mul(k(cf), st(Slot::Load1))),
        ),
    );
    ap.set(Slot::Load1, keep(Slot::Load1, mul(k(a), st(Slot::Load1))));
    ap.set(
        Slot::P00,
        keep(
            Slot::P00,
            add(
                add(st(Slot::P00), mul(k(2.0 * cf), st(Slot::P01))),
                mul(k(cf * cf), st(Slot::P11)),
            ),
        ),
    );
    ap.set(
        Slot::P01,
        keep(
            Slot::P01,
            mul(k(a), add(st(Slot::P01), mul(k(cf), st(Slot::P11)))),
        ),
    );
    ap.set(Slot::P11, keep(Slot::P11, mul(k(a * a), st(Slot::P11))));
    ap.set(
        Slot::Count,
        sel(
            cmp(CmpOp::Lt, st(Slot::Count), k(kk)),
            add(st(Slot::Count), k(1.0)),
            st(Slot::Count),
        ),
    );
    ap.set(Slot::Since, add(st(Slot::Since), k(1.0)));
    ap.set(Slot::KnockSamples, add(st(Slot::KnockSamples), k(1.0)));
    ap.set(Slot::Decay, mul(st(Slot::Decay), k(a)));

    let mut initial = vec![0.0; SLOTS];
    initial[Slot::Count as usize] = kk;
    initial[Slot::Decay as usize] = 1.0;
    initial[Slot::Kappa as usize] = catch::KNOCK_GAIN;
    let mut next = 0;
    let update = hoist(up.0, &mut next);
    let law = hoist(law.0, &mut next);
    let applied = hoist(ap.0, &mut next);
    Ok((
        EstimatorIr {
            order: 0,
            start: start.0,
            update,
            applied,
            reading_stages: 0,
            reading_pairs: 0,
            held: false,
            y_prev: false,
            second: false,
            gap: Some(initial),
        },
        law,
    ))
}
