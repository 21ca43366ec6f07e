//! Simplification of coefficients: factoring, cancellation, constant folding.
//!
//! A coefficient's exact form (a [`Frac`]) is printed over placeholder atoms (so that nothing
//! looks inside an opaque atom, and the printing order is the atoms' own) and factored by the
//! greedy multivariate Horner scheme of [`super::factor`]: monomial content, then the atom
//! whose common factor saves the most, then shared sum factors. Every factored form is
//! converted back to a fraction and checked equal to the exact one; a form that cannot be
//! verified is an error, never a silent wrong answer. Coefficients with more than
//! [`MAX_TERMS_FOR_FACTORING`] terms keep the exact form with its monomial content factored.
//!
//! egg (an e-graph over [`rules`], bounded by [`NODE_LIMIT`] and [`ITER_LIMIT`], never by
//! time) simplifies standalone expressions ([`simplify_expr`]). It used to factor the
//! coefficients too: on the 777 coefficients of the shipped models and of chains of 2-8 bodies
//! its forms are 0.35 % smaller in total than the greedy ones (52 smaller by 2-6 nodes, 23
//! larger), at 1-7 ms a coefficient against microseconds; `tests/simplify.rs` keeps the
//! comparison.
//!
//! ```
//! use gearforge_core::expr::Expr;
//! use gearforge_core::reduce::simplify::simplify_expr;
//! let e = Expr::parse("a*b*c + a*b*d").unwrap();
//! assert_eq!(simplify_expr(&e).to_string(), "a*b*(c + d)");
//! ```

use super::ReduceError;
use super::frac::Frac;
use super::poly::{AtomId, Atoms, Poly, atom_expr};
use crate::expr::{Expr, Math, Number};
use egg::{Analysis, DidMerge, EGraph, Extractor, Id, Rewrite, Runner, rewrite};

/// The e-graph stops growing at this many e-nodes.
pub const NODE_LIMIT: usize = 4_000;
/// ... or after this many iterations.
pub const ITER_LIMIT: usize = 10;
/// Coefficients with more terms than this are not factored (the factoring's cost grows with the
/// square of the terms; the exact form with its monomial content factored is kept).
pub const MAX_TERMS_FOR_FACTORING: usize = 40;
/// Expressions with more nodes than this are not given to egg by [`egg_form`] (the e-graph of
/// a long sum under associativity and commutativity grows exponentially).
pub const MAX_NODES_FOR_EGG: usize = 64;

/// Constant folding: the exact value of an e-class, when it is a number.
#[derive(Default, Debug, Clone, Copy)]
pub struct ConstantFold;

impl Analysis<Math> for ConstantFold {
    type Data = Option<Number>;

    fn make(egraph: &mut EGraph<Math, Self>, enode: &Math, _id: Id) -> Self::Data {
        let c = |i: &Id| egraph[*i].data;
        match enode {
            Math::Num(n) => Some(*n),
            Math::Add([a, b]) => c(a)?.checked_add(&c(b)?),
            Math::Sub([a, b]) => c(a)?.checked_sub(&c(b)?),
            Math::Mul([a, b]) => c(a)?.checked_mul(&c(b)?),
            Math::Div([a, b]) => c(a)?.checked_div(&c(b)?),
            Math::Neg([a]) => c(a)?.checked_neg(),
            Math::Pow([a, b]) => {
                let k = i32::try_from(c(b)?.to_integer()?).ok()?;
                if k.abs() > 64 {
                    return None;
                }
                c(a)?.checked_powi(k)
            }
            _ => None,
        }
    }

    fn merge(&mut self, to: &mut Self::Data, from: Self::Data) -> DidMerge {
        egg::merge_option(to, from, |a, b| {
            debug_assert_eq!(*a, b, "constant folding merged different values");
            DidMerge(false, false)
        })
    }

    fn modify(egraph: &mut EGraph<Math, Self>, id: Id) {
        if let Some(n) = egraph[id].data {
            let added = egraph.add(Math::Num(n));
            egraph.union(id, added);
        }
    }
}

/// The rewrite rules (all sound over the reals where the expressions are defined).
pub fn rules() -> Vec<Rewrite<Math, ConstantFold>> {
    vec![
        rewrite!("comm-add"; "(+ ?a ?b)" => "(+ ?b ?a)"),
        rewrite!("comm-mul"; "(* ?a ?b)" => "(* ?b ?a)"),
        rewrite!("assoc-add"; "(+ ?a (+ ?b ?c))" => "(+ (+ ?a ?b) ?c)"),
        rewrite!("assoc-add-rev"; "(+ (+ ?a ?b) ?c)" => "(+ ?a (+ ?b ?c))"),
        rewrite!("assoc-mul"; "(* ?a (* ?b ?c))" => "(* (* ?a ?b) ?c)"),
        rewrite!("assoc-mul-rev"; "(* (* ?a ?b) ?c)" => "(* ?a (* ?b ?c))"),
        rewrite!("sub-as-add"; "(- ?a ?b)" => "(+ ?a (neg ?b))"),
        rewrite!("add-neg-as-sub"; "(+ ?a (neg ?b))" => "(- ?a ?b)"),
        rewrite!("neg-mul"; "(neg (* ?a ?b))" => "(* (neg ?a) ?b)"),
        rewrite!("mul-neg"; "(* (neg ?a) ?b)" => "(neg (* ?a ?b))"),
        rewrite!("neg-neg"; "(neg (neg ?a))" => "?a"),
        rewrite!("factor"; "(+ (* ?a ?b) (* ?a ?c))" => "(* ?a (+ ?b ?c))"),
        rewrite!("factor-sub"; "(- (* ?a ?b) (* ?a ?c))" => "(* ?a (- ?b ?c))"),
        rewrite!("mul-one"; "(* ?a 1)" => "?a"),
        rewrite!("add-zero"; "(+ ?a 0)" => "?a"),
        rewrite!("mul-zero"; "(* ?a 0)" => "0"),
        rewrite!("square"; "(* ?a ?a)" => "(^ ?a 2)"),
        rewrite!("div-as-mul"; "(/ ?a ?b)" => "(* ?a (/ 1 ?b))"),
        rewrite!("mul-as-div"; "(* ?a (/ 1 ?b))" => "(/ ?a ?b)"),
        rewrite!("div-mul"; "(* (/ ?a ?b) ?c)" => "(/ (* ?a ?c) ?b)"),
    ]
}

thread_local! {
    /// The rules, built once per thread (their patterns are parsed when built).
    static RULES: std::rc::Rc<Vec<Rewrite<Math, ConstantFold>>> = std::rc::Rc::new(rules());
}

/// Simplifies a standalone expression (no verification; for display only).
pub fn simplify_expr(e: &Expr) -> Expr {
    run_egg(e).unwrap_or_else(|| e.clone())
}

fn run_egg(e: &Expr) -> Option<Expr> {
    let runner = Runner::<Math, ConstantFold, ()>::default()
        .with_node_limit(NODE_LIMIT)
        .with_iter_limit(ITER_LIMIT)
        .with_time_limit(std::time::Duration::from_secs(3600))
        .with_expr(e.rec())
        .run(RULES.with(|r| r.clone()).iter());
    let root = *runner.roots.first()?;
    let extractor = Extractor::new(&runner.egraph, Readable);
    let (_, best) = extractor.find_best(root);
    Expr::from_rec(best)
}

/// Expression size, with small penalties that pick the most readable of equally small forms:
/// left-nested products (`a*b*c`, not `a*(b*c)`), a fraction last (`a*b/c`, not `a*(b/c)`),
/// and signs outside products (`-(a*b)`, not `a*-b`).
#[derive(Debug)]
struct Readable;

/// A cost: the size with penalties, and the kind of the root (for the parent's penalties).
#[derive(Debug, Clone, Copy)]
struct Cost {
    size: f64,
    kind: u8,
}

impl PartialEq for Cost {
    fn eq(&self, o: &Self) -> bool {
        self.size == o.size
    }
}

impl PartialOrd for Cost {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        self.size.partial_cmp(&o.size)
    }
}

const MUL: u8 = 1;
const DIV: u8 = 2;
const NEG: u8 = 3;

impl egg::CostFunction<Math> for Readable {
    type Cost = Cost;
    fn cost<C>(&mut self, enode: &Math, mut costs: C) -> Cost
    where
        C: FnMut(Id) -> Cost,
    {
        use egg::Language;
        let kids: Vec<Cost> = enode.children().iter().map(|c| costs(*c)).collect();
        let mut size = 1.0 + kids.iter().map(|k| k.size).sum::<f64>();
        let kind = match enode {
            Math::Mul([_, _]) => {
                if kids[1].kind == MUL {
                    size += 0.01;
                }
                if kids[0].kind == DIV || kids[1].kind == DIV {
                    size += 0.01;
                }
                if kids[0].kind == NEG || kids[1].kind == NEG {
                    size += 0.01;
                }
                MUL
            }
            Math::Div(_) => DIV,
            Math::Neg(_) => NEG,
            _ => 0,
        };
        Cost { size, kind }
    }
}

/// The simplified expression of `f` (the greedy factored form), verified equal to it.
pub fn simplify(f: &Frac, atoms: &Atoms) -> Result<Expr, ReduceError> {
    crate::timing::span(crate::timing::Stage::Simplification, || {
        if f.num.0.len() + f.den.0.len() > MAX_TERMS_FOR_FACTORING {
            // The printed exact form (what the placeholders would give, without them).
            return Ok(f.to_expr(atoms));
        }
        verified(f, atoms, &|pf, ph| {
            Some(super::factor::factored(&pf.num, &pf.den, ph))
        })
    })
}

/// egg's simplified expression of `f`, verified equal to it (the method [`simplify`] replaced,
/// kept for comparison): `f` as printed when it has more than [`MAX_NODES_FOR_EGG`] nodes.
pub fn egg_form(f: &Frac, atoms: &Atoms) -> Result<Expr, ReduceError> {
    verified(f, atoms, &|pf, ph| {
        let start = pf.to_expr(ph);
        (start.rec().as_ref().len() <= MAX_NODES_FOR_EGG).then(|| run_egg(&start))?
    })
}

/// `method`'s form of `f` over placeholder atoms, products sorted, verified equal to `f`, the
/// atoms put back; the printed exact form where `method` gives none.
fn verified(
    f: &Frac,
    atoms: &Atoms,
    method: &dyn Fn(&Frac, &Atoms) -> Option<Expr>,
) -> Result<Expr, ReduceError> {
    // Work on placeholders so that nothing looks inside an opaque atom.
    let mut ph = Atoms::default();
    let mut map: Vec<(AtomId, AtomId)> = Vec::new();
    // Placeholder names sort like the atoms' own names, so printing order is kept.
    let mut ids: Vec<AtomId> = f.atoms().into_iter().collect();
    ids.sort_by(|a, b| atoms.sort_key(*a).cmp(&atoms.sort_key(*b)));
    for (i, a) in ids.iter().enumerate() {
        let id = ph.intern(
            &format!("atom_{i:04}"),
            super::poly::AtomKind::Param { known: true },
        );
        map.push((*a, id));
    }
    let remap = |p: &Poly| -> Poly {
        let mut out = Poly::zero();
        for (m, c) in &p.0 {
            let mut mm: Vec<(AtomId, i32)> =
                m.0.iter()
                    .map(|(a, e)| (map.iter().find(|x| x.0 == *a).map_or(*a, |x| x.1), *e))
                    .collect();
            mm.sort();
            out.0.insert(super::poly::Mono(mm), *c);
        }
        out
    };
    let pf = Frac::new(remap(&f.num), remap(&f.den))?;
    let best = match method(&pf, &ph) {
        Some(e) => {
            let best = sorted_products(&e);
            // Verify: the form, read back exactly, equals the input.
            let back = frac_from_expr(&best, &ph)?;
            if !back.same_as(&pf)? {
                return Err(ReduceError::Arithmetic(format!(
                    "the simplified form `{best}` of `{}` could not be verified equal to it",
                    pf.to_expr(&ph)
                )));
            }
            best
        }
        // The exact form, factored by its monomial content, as it is.
        None => pf.to_expr(&ph),
    };
    // Put the atoms back.
    Ok(best.substitute(&|s: &str| {
        let id = ph.get(s)?;
        let orig = map.iter().find(|x| x.1 == id)?.0;
        Some(atom_expr(atoms, orig))
    }))
}

/// The same expression with the factors of every product in a canonical order (numbers first,
/// sums last, otherwise by printed form, which for placeholders is the atoms' name order): egg's extraction
/// picks among equally small forms arbitrarily, and `c*r1*r2` reads better than `r2*c*r1`.
fn sorted_products(e: &Expr) -> Expr {
    fn go(e: &Expr, id: Id) -> Expr {
        match e.node(id) {
            Math::Mul(_) => {
                let mut factors = Vec::new();
                let mut stack = vec![id];
                while let Some(i) = stack.pop() {
                    match e.node(i) {
                        Math::Mul([a, b]) => {
                            stack.push(*b);
                            stack.push(*a);
                        }
                        _ => factors.push(go(e, i)),
                    }
                }
                factors.sort_by_cached_key(|f| {
                    let rank = match f.node(f.root()) {
                        Math::Num(_) => 0,
                        Math::Add(_) | Math::Sub(_) => 2,
                        _ => 1,
                    };
                    (rank, f.to_string())
                });
                let mut it = factors.into_iter();
                let first = it.next().unwrap_or_else(|| Expr::num(Number::one()));
                it.fold(first, |acc, f| acc.mul(&f))
            }
            node => {
                use egg::Language;
                let kids: Vec<Expr> = node.children().iter().map(|c| go(e, *c)).collect();
                match (node, kids.as_slice()) {
                    (Math::Add(_), [a, b]) => a.add(b),
                    (Math::Sub(_), [a, b]) => a.sub(b),
                    (Math::Div(_), [a, b]) => a.div(b),
                    (Math::Pow(_), [a, b]) => a.pow(b),
                    (Math::Neg(_), [a]) => a.neg(),
                    (Math::Dt(_), [a]) => a.unary(Math::Dt),
                    (f, [a]) => a.unary(super::poly::fn_ctor(f)),
                    _ => e.subexpr(id),
                }
            }
        }
    }
    go(e, e.root())
}

/// Reads an expression over placeholder atoms back into an exact fraction.
fn frac_from_expr(e: &Expr, atoms: &Atoms) -> Result<Frac, ReduceError> {
    let nodes = e.rec().as_ref();
    let mut vals: Vec<Frac> = Vec::with_capacity(nodes.len());
    let unsupported = || ReduceError::Arithmetic(format!("cannot verify `{e}`"));
    for node in nodes {
        let v = |i: &Id| &vals[usize::from(*i)];
        let f = match node {
            Math::Num(n) => Frac::poly(Poly::constant(*n)),
            Math::Symbol(s) => {
                let a = atoms.get(s.as_str()).ok_or_else(unsupported)?;
                Frac::poly(Poly::atom(a))
            }
            Math::Add([a, b]) | Math::Sub([a, b]) => {
                let (x, y) = (v(a), v(b));
                let l = x.num.mul(&y.den)?;
                let r = y.num.mul(&x.den)?;
                let num = if matches!(node, Math::Add(_)) {
                    l.add(&r)?
                } else {
                    l.sub(&r)?
                };
                Frac::new(num, x.den.mul(&y.den)?)?
            }
            Math::Mul([a, b]) => v(a).mul(v(b))?,
            Math::Div([a, b]) => {
                let (x, y) = (v(a), v(b));
                Frac::new(x.num.mul(&y.den)?, x.den.mul(&y.num)?)?
            }
            Math::Neg([a]) => Frac::new(v(a).num.neg()?, v(a).den.clone())?,
            Math::Pow([a, b]) => {
                let k = match &nodes[usize::from(*b)] {
                    Math::Num(n) => n.to_integer().ok_or_else(unsupported)?,
                    _ => return Err(unsupported()),
                };
                let k = u32::try_from(k.abs()).map_err(|_| unsupported())?;
                let x = v(a);
                let (n, d) = (x.num.powi(k)?, x.den.powi(k)?);
                if b_is_negative(&nodes[usize::from(*b)]) {
                    Frac::new(d, n)?
                } else {
                    Frac::new(n, d)?
                }
            }
            _ => return Err(unsupported()),
        };
        vals.push(f);
    }
    vals.pop().ok_or_else(unsupported)
}

fn b_is_negative(node: &Math) -> bool {
    matches!(node, Math::Num(n) if n.is_negative())
}
