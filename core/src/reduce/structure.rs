//! The normal form (5) and its unknown-parameter structure.
//!
//! Every coefficient is classified known (only known parameters: computed, not adapted) or
//! unknown, and written as an affine function of the lumped unknowns: `theta = k_0 + sum_j k_j
//! lambda_j` with every `k` known. The lumped unknowns are the distinct monomials in the unknown
//! parameters, unless they outnumber the rank of the coefficient-by-monomial matrix: then they
//! are that many of the unknown coefficients themselves (`minimal_basis`), so there are never
//! more than the unknown coefficients. Nominal values come from the nominal
//! parameters; intervals enclose every value over the parameter ranges (the tightest of the
//! exact form's sub-box enclosure, the affine form's and the simplified form's).

use super::ReduceError;
use super::chain::Elimination;
use super::frac::Frac;
use super::linear::System;
use super::poly::{AtomId, AtomKind, Atoms, Mono, Poly, SymbolRole, from_expr};
use super::simplify;
use crate::expr::{Expr, Interval};
use crate::model::{Model, ModelErrors, NormalFormSpec};

/// One coefficient of the normal form.
#[derive(Clone, Debug)]
pub struct Coefficient {
    /// Simplified expression in the parameters (verified equal to the exact form).
    pub expr: Expr,
    /// Whether it depends on known parameters only.
    pub known: bool,
    /// Value at the nominal parameters.
    pub nominal: f64,
    /// Encloses every value over the parameter ranges.
    pub interval: Interval,
    /// The sign, when the interval proves it.
    pub sign: Option<i8>,
    /// `k_0` (the known part): expression and value.
    pub constant: (Expr, f64),
    /// `(lumped index, k_j expression, k_j value)` for each lumped unknown it involves.
    pub lumped: Vec<(usize, Expr, f64)>,
    /// The exact form.
    pub exact: Frac,
}

impl Coefficient {
    /// Whether the coefficient is identically zero.
    pub fn is_zero(&self) -> bool {
        self.exact.is_zero()
    }
}

/// A lumped unknown: a monomial in the unknown parameters, or, when the monomials outnumber
/// the rank of the coefficient-by-monomial matrix, one of the coefficients themselves.
#[derive(Clone, Debug)]
pub struct LumpedUnknown {
    /// Identifier (`kappa`, the parameter's name when it is a single parameter, or the
    /// coefficient's name, `theta_f3`, `theta_g`).
    pub name: String,
    /// The monomial or coefficient, in the parameters.
    pub expr: Expr,
    /// Value at the nominal parameters.
    pub nominal: f64,
    /// Encloses every value over the parameter ranges.
    pub interval: Interval,
    /// The sign, when the interval proves it.
    pub sign: Option<i8>,
    /// The exact form.
    pub exact: Frac,
}

/// A zero of the transfer function y / u, from one damped coupling on the path from the input
/// to the output: its factor c0 + c1 s of the numerator vanishes at z = -c0 / c1.
#[derive(Clone, Debug)]
pub struct Zero {
    /// The coupling, as in messages (`coupling 1 (shaft flange -> link)`).
    pub coupling: String,
    /// Its key in the model, `train.couplings[1]`.
    pub key: String,
    /// Where the coupling is.
    pub loc: crate::model::Loc,
    /// z as a simplified expression in the parameters (verified equal to the exact form).
    pub expr: Expr,
    /// z at the nominal parameters.
    pub nominal: f64,
    /// Encloses z over the parameter ranges; its upper end is negative (proven stable).
    pub interval: Interval,
    /// The exact form.
    pub exact: Frac,
}

/// The zeros of y / u contributed by the part of the chain beyond an output inside it (or on
/// the input body): the roots of that sub-chain's characteristic polynomial with the output
/// held fixed (anti-resonances), proven stable over the box by Kharitonov's theorem.
#[derive(Clone, Debug)]
pub struct InternalZeros {
    /// The bodies beyond the output, in chain order.
    pub bodies: Vec<String>,
    /// The polynomial's coefficients, lowest degree first: simplified expression, nominal value
    /// and interval over the box.
    pub coefficients: Vec<(Expr, f64, Interval)>,
    /// The exact coefficients.
    pub exact: Vec<Frac>,
}

/// The uncertain normal form (5): `x_k' = x_{k+1}`, `x_n' = sum_k theta_f[k] x_k + theta_g u + d`.
#[derive(Clone, Debug)]
pub struct NormalForm {
    /// Model name.
    pub model: String,
    /// Order n.
    pub order: usize,
    /// The output (tracked) coordinate.
    pub output: String,
    /// The state names, `y, y', ..., y^(n-1)` written with the output's name.
    pub states: Vec<String>,
    /// Coefficients of x1..xn.
    pub theta_f: Vec<Coefficient>,
    /// Input gain.
    pub theta_g: Coefficient,
    /// Lumped unknowns, in order of first appearance (theta_f x1..xn, then theta_g).
    pub lumped: Vec<LumpedUnknown>,
    /// The atoms the exact forms are written over.
    pub atoms: Atoms,
    /// The zeros of y / u (one per damped coupling on the path); empty for the normal form (5)
    /// proper. With zeros, y / u = theta_g prod_k (1 - s / z_k) / (s^n - sum_k theta_f[k] s^(k-1)):
    /// theta_f is exact and theta_g is the numerator's value at s = 0, and the relative degree is
    /// n minus the number of zeros.
    pub zeros: Vec<Zero>,
    /// With the output inside the chain: the zeros of the part beyond it (their polynomial).
    pub internal: Option<InternalZeros>,
    /// The physical train it was derived from (`train:` models; `None` otherwise): what a
    /// sensor on another body reads is mapped through it (`control::second_reading`).
    pub train: Option<super::ReducedTrain>,
}

/// The value of an atom at the nominal parameters.
pub(crate) fn atom_nominal(model: &Model, atoms: &Atoms, a: AtomId) -> f64 {
    match atoms.kind(a) {
        AtomKind::Param { .. } => model
            .parameters
            .get(atoms.name(a))
            .map_or(f64::NAN, |p| p.nominal()),
        AtomKind::Opaque { expr, .. } => expr
            .eval(&|s: &str| model.parameters.get(s).map(|p| p.nominal()))
            .unwrap_or(f64::NAN),
        _ => f64::NAN,
    }
}

/// The interval of an atom over the parameter ranges.
pub(crate) fn atom_interval(model: &Model, atoms: &Atoms, a: AtomId) -> Interval {
    atom_interval_in(atoms, a, &|s| parameter_range(model, s))
}

/// A parameter's range over the box.
fn parameter_range(model: &Model, name: &str) -> Option<Interval> {
    model.parameters.get(name).map(|p| {
        let (lo, hi) = p.range();
        Interval::new(lo, hi)
    })
}

/// The interval of an atom when the parameters range over `range` (a parameter's own range, an
/// opaque sub-expression's enclosure over them).
fn atom_interval_in(
    atoms: &Atoms,
    a: AtomId,
    range: &dyn Fn(&str) -> Option<Interval>,
) -> Interval {
    match atoms.kind(a) {
        AtomKind::Param { .. } => range(atoms.name(a)).unwrap_or_else(Interval::entire),
        AtomKind::Opaque { expr, .. } => expr
            .eval_interval(range)
            .unwrap_or_else(|_| Interval::entire()),
        _ => Interval::entire(),
    }
}

/// The intervals of the atoms over a (sub-)box.
pub(crate) type AtomIntervals<'a> = &'a dyn Fn(AtomId) -> Interval;

/// The most sub-boxes [`subdivided`] evaluates an enclosure on.
pub const SUBDIVISION_BOXES: usize = 64;

/// Encloses `f`, a function of the atoms `uses`, over the parameter box more tightly than one
/// interval evaluation: the ranges of the parameters it depends on are split into a grid of at
/// most [`SUBDIVISION_BOXES`] sub-boxes (k pieces each, k^p <= the budget for p parameters
/// with a range), and the union of the enclosures over the sub-boxes is returned. It is an enclosure because the sub-boxes cover
/// the box; it is tighter because interval arithmetic's overestimation (a parameter appearing
/// several times, as i in i^2 / (J_m i^2 + J_w)) shrinks with the width of the ranges.
pub(crate) fn subdivided(
    model: &Model,
    atoms: &Atoms,
    uses: &std::collections::BTreeSet<AtomId>,
    f: &dyn Fn(AtomIntervals<'_>) -> Interval,
) -> Interval {
    crate::timing::span(crate::timing::Stage::Intervals, || {
        subdivided_untimed(model, atoms, uses, f)
    })
}

fn subdivided_untimed(
    model: &Model,
    atoms: &Atoms,
    uses: &std::collections::BTreeSet<AtomId>,
    f: &dyn Fn(AtomIntervals<'_>) -> Interval,
) -> Interval {
    let mut names = std::collections::BTreeSet::new();
    for a in uses {
        match atoms.kind(*a) {
            AtomKind::Param { .. } => {
                names.insert(atoms.name(*a).to_owned());
            }
            AtomKind::Opaque { expr, .. } => names.extend(expr.symbols()),
            _ => {}
        }
    }
    let split: Vec<(&str, f64, f64)> = model
        .parameters
        .iter()
        .filter(|(name, _)| names.contains(*name))
        .filter_map(|(name, p)| {
            let (lo, hi) = p.range();
            (hi > lo).then_some((name.as_str(), lo, hi))
        })
        .collect();
    let whole = f(&|a| atom_interval(model, atoms, a));
    let p = split.len();
    if p == 0 {
        return whole;
    }
    let mut k = 1usize;
    while (k + 1)
        .checked_pow(p as u32)
        .is_some_and(|b| b <= SUBDIVISION_BOXES)
    {
        k += 1;
    }
    if k == 1 {
        return whole;
    }
    let boxes = k.pow(p as u32);
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for index in 0..boxes {
        let piece = |name: &str| -> Option<Interval> {
            let (i, (_, a, b)) = split.iter().enumerate().find(|(_, s)| s.0 == name)?;
            let cell = (index / k.pow(i as u32)) % k;
            let w = (b - a) / k as f64;
            let start = a + w * cell as f64;
            let end = if cell + 1 == k {
                *b
            } else {
                a + w * (cell + 1) as f64
            };
            Some(Interval::new(start, end))
        };
        let range = |s: &str| piece(s).or_else(|| parameter_range(model, s));
        let iv = f(&|a| atom_interval_in(atoms, a, &range));
        if iv.lo().is_nan() || iv.hi().is_nan() || iv.lo() > iv.hi() {
            return whole;
        }
        lo = lo.min(iv.lo());
        hi = hi.max(iv.hi());
    }
    whole.intersect(&Interval::new(lo, hi))
}

/// Builds the normal form from D(s) y = N u.
pub(crate) fn build(
    model: &Model,
    sys: &System,
    elim: &Elimination,
) -> Result<NormalForm, ModelErrors> {
    let n = elim.d.len() - 1;
    let lead = &elim.d[n];
    let origin = &sys.row_origin[sys.output];
    let err = |e: ReduceError| super::located(model, origin.loc, &origin.key, e.to_string());
    let mut exact_f = Vec::with_capacity(n);
    for k in 0..n {
        exact_f.push(Frac::new(elim.d[k].neg().map_err(err)?, lead.clone()).map_err(err)?);
    }
    let n0 = elim.n.first().cloned().unwrap_or_else(Poly::zero);
    let exact_g = Frac::new(n0, lead.clone()).map_err(err)?;
    let output = sys.coords[sys.output].clone();
    let mut nf = finish(model, sys.atoms.clone(), &output, exact_f, exact_g).map_err(err)?;
    for z in &elim.zeros {
        let e = |e: ReduceError| super::located(model, z.origin.loc, &z.origin.key, e.to_string());
        let exact = Frac::new(z.c0.neg().map_err(e)?, z.c1.clone()).map_err(e)?;
        let expr = simplify::simplify(&exact, &nf.atoms).map_err(e)?;
        let nominal = exact.eval(&|a| atom_nominal(model, &nf.atoms, a));
        let interval = subdivided(model, &nf.atoms, &exact.atoms(), &|v| {
            exact.eval_interval(v)
        });
        nf.zeros.push(Zero {
            coupling: z.origin.label.clone(),
            key: z.origin.key.clone(),
            loc: z.origin.loc,
            expr,
            nominal,
            interval,
            exact,
        });
    }
    if let Some(b) = &elim.beyond {
        let origin = &sys.row_origin[sys.output];
        let e = |e: ReduceError| super::located(model, origin.loc, &origin.key, e.to_string());
        let mut coefficients = Vec::new();
        let mut exact = Vec::new();
        for p in &b.poly {
            let f = Frac::poly(p.clone());
            let expr = simplify::simplify(&f, &nf.atoms).map_err(e)?;
            let nominal = f.eval(&|a| atom_nominal(model, &nf.atoms, a));
            let interval = subdivided(model, &nf.atoms, &f.atoms(), &|v| f.eval_interval(v));
            coefficients.push((expr, nominal, interval));
            exact.push(f);
        }
        nf.internal = Some(InternalZeros {
            bodies: b.bodies.clone(),
            coefficients,
            exact,
        });
    }
    Ok(nf)
}

/// Builds the normal form of a `normal_form:` model.
pub(crate) fn from_spec(model: &Model, nf: &NormalFormSpec) -> Result<NormalForm, ModelErrors> {
    let mut atoms = Atoms::default();
    let role = |s: &str| {
        model
            .parameters
            .get(s)
            .map(|p| SymbolRole::Param(p.is_known()))
    };
    let mut fs = Vec::new();
    for (k, e) in nf.theta_f.iter().enumerate() {
        let p = from_expr(&e.value, &mut atoms, &[], &role).map_err(|er| {
            super::located(
                model,
                e.loc,
                &format!("normal_form.theta_f[{k}]"),
                er.to_string(),
            )
        })?;
        fs.push(Frac::poly(p));
    }
    let g = from_expr(&nf.theta_g.value, &mut atoms, &[], &role).map_err(|er| {
        super::located(model, nf.theta_g.loc, "normal_form.theta_g", er.to_string())
    })?;
    let gi = Frac::poly(g.clone()).eval_interval(&|a| atom_interval(model, &atoms, a));
    if gi.sign().is_none() {
        return Err(super::located(
            model,
            nf.theta_g.loc,
            "normal_form.theta_g",
            format!(
                "theta_g = `{}` is not provably non-zero over the parameter ranges (it lies in [{}, {}]); the controller divides by it",
                nf.theta_g.value,
                gi.lo(),
                gi.hi()
            ),
        ));
    }
    finish(model, atoms, "y", fs, Frac::poly(g))
        .map_err(|e| super::located(model, nf.order.loc, "normal_form", e.to_string()))
}

fn finish(
    model: &Model,
    mut atoms: Atoms,
    output: &str,
    exact_f: Vec<Frac>,
    exact_g: Frac,
) -> Result<NormalForm, ReduceError> {
    let n = exact_f.len();
    // Coefficients whose denominator involves unknowns become polynomials over a reciprocal atom.
    let mut affine_src: Vec<Frac> = Vec::new();
    for f in exact_f.iter().chain(std::iter::once(&exact_g)) {
        let den_known = f.den.atoms().iter().all(|a| atoms.is_known(*a));
        if den_known {
            affine_src.push(f.clone());
        } else {
            let name = format!("1/({})", f.den.to_expr(&atoms));
            let expr = Expr::num(crate::expr::Number::one()).div(&f.den.to_expr(&atoms));
            let r = atoms.intern(&name, AtomKind::Opaque { expr, known: false });
            affine_src.push(Frac::poly(f.num.mul(&Poly::atom(r))?));
        }
    }
    // Lumped unknowns: distinct unknown monomials, in order of first appearance.
    let mut monos: Vec<Mono> = Vec::new();
    let mut mono_index: std::collections::HashMap<Mono, usize> = std::collections::HashMap::new();
    let split = |atoms: &Atoms, m: &Mono| m.split(|a| atoms.is_known(a));
    for f in &affine_src {
        for m in f.num.0.keys() {
            let (_, unknown) = split(&atoms, m);
            if unknown != Mono::one() && !mono_index.contains_key(&unknown) {
                mono_index.insert(unknown.clone(), monos.len());
                monos.push(unknown);
            }
        }
    }
    let params_named = |s: &str| model.parameters.contains_key(s);
    let plural = monos.len() > 1;
    let mut lumped = Vec::new();
    for (j, m) in monos.iter().enumerate() {
        let single = match m.0.as_slice() {
            [(a, 1)] if matches!(atoms.kind(*a), AtomKind::Param { .. }) => {
                Some(atoms.name(*a).to_owned())
            }
            _ => None,
        };
        let name = single.unwrap_or_else(|| {
            let base = if plural {
                format!("kappa{}", j + 1)
            } else {
                "kappa".to_owned()
            };
            if params_named(&base) {
                format!("lumped{}", j + 1)
            } else {
                base
            }
        });
        let p = Poly::monomial(m.clone(), crate::expr::Number::one());
        let nominal = p.eval(&|a| atom_nominal(model, &atoms, a));
        let interval = subdivided(model, &atoms, &p.atoms(), &|v| p.eval_interval(v));
        lumped.push(LumpedUnknown {
            name,
            expr: p.to_expr(&atoms),
            nominal,
            interval,
            sign: interval.sign(),
            exact: Frac::poly(p),
        });
    }
    let parameter_box: Vec<(egg::Symbol, Interval)> = model
        .parameters
        .iter()
        .map(|(name, p)| {
            let (lo, hi) = p.range();
            (egg::Symbol::from(name.as_str()), Interval::new(lo, hi))
        })
        .collect();
    let coefficient =
        |atoms: &Atoms, exact: &Frac, src: &Frac| -> Result<Coefficient, ReduceError> {
            // A zero is known whatever its (unknown) denominator.
            let known = exact.is_zero() || exact.atoms().iter().all(|a| atoms.is_known(*a));
            let nom = |a| atom_nominal(model, atoms, a);
            let ivf = |a| atom_interval(model, atoms, a);
            let nominal = exact.eval(&nom);
            let expr = simplify::simplify(exact, atoms)?;
            // k_0 + sum k_j lambda_j, each k a known fraction over the same denominator.
            let mut parts: Vec<(Option<usize>, Poly)> = Vec::new();
            let mut part_of: std::collections::HashMap<Option<usize>, usize> =
                std::collections::HashMap::new();
            for (m, c) in &src.num.0 {
                let (kn, unk) = split(atoms, m);
                let idx = mono_index.get(&unk).copied();
                let term = Poly::monomial(kn, *c);
                match part_of.get(&idx) {
                    Some(&p) => parts[p].1.add_assign(&term)?,
                    None => {
                        part_of.insert(idx, parts.len());
                        parts.push((idx, term));
                    }
                }
            }
            let mut constant = (Expr::num(crate::expr::Number::zero()), 0.0);
            let mut lumped_terms = Vec::new();
            let mut affine_iv = Interval::point(0.0);
            for (idx, p) in parts {
                let k = Frac::new(p, src.den.clone())?;
                let ke = simplify::simplify(&k, atoms)?;
                let kv = k.eval(&nom);
                match idx {
                    None => {
                        affine_iv = affine_iv + k.eval_interval(&ivf);
                        constant = (ke, kv);
                    }
                    Some(j) => {
                        affine_iv = affine_iv + k.eval_interval(&ivf) * lumped[j].interval;
                        lumped_terms.push((j, ke, kv));
                    }
                }
            }
            lumped_terms.sort_by_key(|t| t.0);
            let direct = subdivided(model, atoms, &exact.atoms(), &|v| exact.eval_interval(v));
            let simplified = expr
                .eval_interval_at(&parameter_box)
                .unwrap_or_else(|_| Interval::entire());
            let interval = direct.intersect(&affine_iv).intersect(&simplified);
            Ok(Coefficient {
                expr,
                known,
                nominal,
                interval,
                sign: interval.sign(),
                constant,
                lumped: lumped_terms,
                exact: exact.clone(),
            })
        };
    let mut theta_f = Vec::with_capacity(n);
    for k in 0..n {
        theta_f.push(coefficient(&atoms, &exact_f[k], &affine_src[k])?);
    }
    let mut theta_g = coefficient(&atoms, &exact_g, &affine_src[n])?;
    minimal_basis(model, &mut theta_f, &mut theta_g, &mut lumped);
    let states = (0..n)
        .map(|k| format!("{output}{}", "'".repeat(k)))
        .collect();
    Ok(NormalForm {
        model: model.name.value.clone(),
        order: n,
        output: output.to_owned(),
        states,
        theta_f,
        theta_g,
        lumped,
        atoms,
        zeros: Vec::new(),
        internal: None,
        train: None,
    })
}

/// The singular value, relative to the largest of the coefficient-by-monomial matrix (rows
/// scaled to a largest entry of 1), below which a set of rows counts as dependent (a
/// structural dependency leaves one of rounding size, about 1e-16).
pub const RANK_TOLERANCE: f64 = 1e-9;

/// The name of coefficient `i` of the rows [`minimal_basis`] orders: `theta_f1 .. theta_fn`
/// (1-based, the state x_k it multiplies), `theta_g` for `n`.
fn coefficient_name(i: usize, n: usize) -> String {
    if i == n {
        "theta_g".to_owned()
    } else {
        format!("theta_f{}", i + 1)
    }
}

/// A decimal expression for a computed number (12 significant digits).
fn decimal_expr(v: f64) -> Expr {
    let text = format!("{v:.11e}");
    let (mantissa, exponent) = text.split_once('e').unwrap_or((&text, "0"));
    let mantissa = mantissa.trim_end_matches('0').trim_end_matches('.');
    let exponent: i32 = exponent.parse().unwrap_or(0);
    if let Ok(n) = format!("{mantissa}e{exponent}").parse::<crate::expr::Number>() {
        return Expr::num(n);
    }
    let m = mantissa
        .parse::<crate::expr::Number>()
        .unwrap_or_else(|_| crate::expr::Number::zero());
    Expr::num(m).mul(
        &Expr::num(crate::expr::Number::int(10))
            .pow(&Expr::num(crate::expr::Number::int(i128::from(exponent)))),
    )
}

/// Replaces the monomial lumped unknowns by the fewest estimates when the monomials outnumber
/// the rank r of the coefficient-by-monomial matrix K (k_ij of coefficient i's affine form):
/// r of the unknown coefficients themselves, those whose rows of K are independent (theta_g
/// first, then theta_f1 .. theta_fn), and every other coefficient an affine combination of
/// them, `theta_i = c_i0 + sum_a c_ia theta_a`. Each estimate is then a coefficient, named
/// after it, with the coefficient's own (tight) interval and sign. The ranks are counted by
/// singular values of the rows scaled by the monomials' magnitudes over the box, and the
/// combinations by least squares on the chosen rows; the k_ij are numbers (they involve known
/// parameters only), so the new c are printed as decimals.
fn minimal_basis(
    model: &Model,
    theta_f: &mut [Coefficient],
    theta_g: &mut Coefficient,
    lumped: &mut Vec<LumpedUnknown>,
) {
    let m = lumped.len();
    let n = theta_f.len();
    if m == 0 {
        return;
    }
    let scale: Vec<f64> = lumped
        .iter()
        .map(|l| {
            let s = l.interval.lo().abs().max(l.interval.hi().abs());
            if s.is_finite() && s > 0.0 {
                s
            } else if l.nominal.is_finite() && l.nominal != 0.0 {
                l.nominal.abs()
            } else {
                1.0
            }
        })
        .collect();
    // Rows in the order of preference: theta_g, then theta_f1 .. theta_fn.
    let order: Vec<usize> = std::iter::once(n).chain(0..n).collect();
    fn coef<'a>(i: usize, f: &'a [Coefficient], g: &'a Coefficient) -> &'a Coefficient {
        if i == f.len() { g } else { &f[i] }
    }
    let row = |c: &Coefficient| -> (Vec<f64>, f64) {
        let mut r = vec![0.0; m];
        for (j, _, k) in &c.lumped {
            r[*j] = k * scale[*j];
        }
        let s = r.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        if s > 0.0 {
            r.iter_mut().for_each(|v| *v /= s);
        }
        (r, s)
    };
    // The candidate rows (unknown coefficients with a unknown part), in the order of preference.
    let candidates: Vec<(usize, Vec<f64>)> = order
        .iter()
        .filter_map(|&i| {
            let c = coef(i, theta_f, theta_g);
            if c.known || c.lumped.is_empty() {
                return None;
            }
            let (r, s) = row(c);
            (s.is_finite() && s > 0.0).then_some((i, r))
        })
        .collect();
    let singular = |rows: &[&Vec<f64>]| -> Vec<f64> {
        let a = nalgebra::DMatrix::from_fn(rows.len(), m, |i, j| rows[i][j]);
        a.singular_values().iter().copied().collect()
    };
    // Ranks by singular values against the whole matrix's largest (Gram-Schmidt on rows this
    // unevenly scaled left a dependent row a residual of 1e-9 and counted it independent).
    let all: Vec<&Vec<f64>> = candidates.iter().map(|c| &c.1).collect();
    if all.is_empty() {
        return;
    }
    let top = singular(&all).iter().copied().fold(0.0f64, f64::max);
    let rank = |rows: &[&Vec<f64>]| {
        singular(rows)
            .iter()
            .filter(|v| **v > RANK_TOLERANCE * top)
            .count()
    };
    let mut chosen: Vec<usize> = Vec::new();
    let mut kept: Vec<&Vec<f64>> = Vec::new();
    for (i, r) in &candidates {
        kept.push(r);
        if rank(&kept) == kept.len() {
            chosen.push(*i);
        } else {
            kept.pop();
        }
    }
    if chosen.len() >= m || chosen.is_empty() {
        return;
    }
    let r = chosen.len();
    let rows: Vec<(Vec<f64>, f64)> = chosen
        .iter()
        .map(|&a| row(coef(a, theta_f, theta_g)))
        .collect();
    let a_mat = nalgebra::DMatrix::from_fn(m, r, |j, a| rows[a].0[j]);
    // Least squares by the normal equations with iterative refinement: the chosen rows can be
    // badly conditioned (the SVD's solve left a residual of 1e-4 where the row lies in their
    // span to 1e-12), and each refinement step corrects with the true residual.
    let gram = a_mat.transpose() * &a_mat;
    let Some(lu) = Some(gram.lu()).filter(|l| l.is_invertible()) else {
        return;
    };
    let solve = |b: &nalgebra::DVector<f64>| -> Option<nalgebra::DVector<f64>> {
        let mut x = lu.solve(&(a_mat.transpose() * b))?;
        for _ in 0..4 {
            let r = b - &a_mat * &x;
            x += lu.solve(&(a_mat.transpose() * r))?;
        }
        Some(x)
    };
    // The combinations, before anything is changed: c_i (r) and the new constant.
    let mut updates: Vec<(usize, Vec<f64>)> = Vec::new();
    for &i in &order {
        let c = coef(i, theta_f, theta_g);
        if c.known || c.lumped.is_empty() {
            continue;
        }
        let combination = match chosen.iter().position(|&a| a == i) {
            Some(p) => (0..r).map(|a| if a == p { 1.0 } else { 0.0 }).collect(),
            None => {
                let (ri, si) = row(c);
                let b = nalgebra::DVector::from_vec(ri.clone());
                let Some(x) = solve(&b) else {
                    return;
                };
                let residual = (&a_mat * &x - &b).norm();
                if residual.is_nan() || residual > 1e3 * RANK_TOLERANCE {
                    return;
                }
                // A scaled weight at rounding size is a structural zero.
                (0..r)
                    .map(|a| {
                        if x[a].abs() <= 1e-12 {
                            0.0
                        } else {
                            x[a] * si / rows[a].1
                        }
                    })
                    .collect()
            }
        };
        updates.push((i, combination));
    }
    let params_named = |s: &str| model.parameters.contains_key(s);
    let new_lumped: Vec<LumpedUnknown> = chosen
        .iter()
        .map(|&a| {
            let c = coef(a, theta_f, theta_g);
            let base = coefficient_name(a, n);
            let name = if params_named(&base) {
                format!("lumped_{base}")
            } else {
                base
            };
            LumpedUnknown {
                name,
                expr: c.expr.clone(),
                nominal: c.nominal,
                interval: c.interval,
                sign: c.sign,
                exact: c.exact.clone(),
            }
        })
        .collect();
    let constants: Vec<f64> = chosen
        .iter()
        .map(|&a| coef(a, theta_f, theta_g).constant.1)
        .collect();
    for (i, combination) in updates {
        let target = if i == n {
            &mut *theta_g
        } else {
            &mut theta_f[i]
        };
        if chosen.contains(&i) {
            target.constant = (Expr::num(crate::expr::Number::zero()), 0.0);
            let a = chosen.iter().position(|&x| x == i).unwrap_or(0);
            target.lumped = vec![(a, Expr::num(crate::expr::Number::one()), 1.0)];
            continue;
        }
        let shift: f64 = combination.iter().zip(&constants).map(|(c, k)| c * k).sum();
        if shift != 0.0 {
            let v = target.constant.1 - shift;
            target.constant = (decimal_expr(v), v);
        }
        target.lumped = combination
            .iter()
            .enumerate()
            .filter(|(_, c)| c.abs() > 0.0)
            .map(|(a, c)| (a, decimal_expr(*c), *c))
            .collect();
    }
    *lumped = new_lumped;
}

impl NormalForm {
    /// The relative degree of y / u: the order minus the number of zeros.
    pub fn relative_degree(&self) -> usize {
        let internal = self
            .internal
            .as_ref()
            .map_or(0, |z| z.coefficients.len().saturating_sub(1));
        self.order - self.zeros.len() - internal
    }

    /// The number of zeros of y / u.
    pub fn zero_count(&self) -> usize {
        self.order - self.relative_degree()
    }

    /// The value of an exact form at the parameter values `value` gives.
    pub fn eval_exact(&self, f: &Frac, value: &dyn Fn(&str) -> Option<f64>) -> f64 {
        f.eval(&|a: AtomId| match self.atoms.kind(a) {
            AtomKind::Opaque { expr, .. } => expr.eval(value).unwrap_or(f64::NAN),
            _ => value(self.atoms.name(a)).unwrap_or(f64::NAN),
        })
    }

    /// The exact coefficients (theta_f, theta_g) at the parameter values `value` gives.
    ///
    /// ```
    /// # let m = gearforge_core::model::load_str(include_str!("../../../models/vcm2012.yaml"), "vcm2012.yaml").unwrap();
    /// # let d = gearforge_core::reduce::derive(&m).unwrap();
    /// let (f, g) = d.normal_form.eval_at(&|s: &str| Some(if s == "tg" { 2.0 } else { 1.0 }));
    /// assert_eq!(g, 2.0);
    /// assert_eq!(f, vec![0.0, 1.0, 1.0, 1.0]);
    /// ```
    pub fn eval_at(&self, value: &dyn Fn(&str) -> Option<f64>) -> (Vec<f64>, f64) {
        let f = self
            .theta_f
            .iter()
            .map(|c| self.eval_exact(&c.exact, value))
            .collect();
        (f, self.eval_exact(&self.theta_g.exact, value))
    }
}
