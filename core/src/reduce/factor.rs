//! The factored form of a coefficient without search: a greedy multivariate Horner scheme.
//!
//! A sum is factored by its monomial content, then split by the atom whose terms share the
//! common factor g that saves the most (g's degree times the terms beyond the first; the first
//! atom in print order on a tie): `g (T / g) + R`, both parts in turn. Addends that share a
//! sum factor are combined, `a (c + d) + b (c + d)` -> `(a + b) (c + d)`. This is what egg's factoring rules find on the coefficients of a chain
//! (sums of products of inertias, radii, dampings and stiffnesses), in microseconds instead of
//! milliseconds; [`super::simplify`] verifies the result exactly like egg's.

use super::poly::{AtomId, Atoms, Mono, Poly};
use crate::expr::{Expr, Math, Number};

/// A term of a sum: exact coefficient and monomial.
type Term = (Mono, Number);

/// An addend with its sign outside: `neg` means `-e`.
#[derive(Clone, Debug)]
struct Signed {
    neg: bool,
    e: Expr,
}

/// The factored form of `p / den` with `den` a polynomial (1 for none), in the shape egg's
/// extraction gives: `P*(S)/N`, the sign outside the product (`-(P*(S))/N`) or, without a
/// positive content, outside the quotient (`-((S)/N)`), N the denominator monomial and
/// `den` (when not 1) its factored sum.
pub fn factored(num: &Poly, den: &Poly, atoms: &Atoms) -> Expr {
    let terms = terms_of(num);
    if terms.is_empty() {
        return Expr::num(Number::zero());
    }
    let content = content_of(&terms);
    let (pos, negm) = split_signs(&content);
    let rest: Vec<Term> = divide(&terms, &content);
    let negate = rest.iter().all(|(_, c)| c.is_negative());
    let rest: Vec<Term> = if negate { negated(&rest) } else { rest };
    let lower_mono = mono(&negm.inv(), Number::one(), atoms);
    let den_sum = (*den != Poly::one()).then(|| {
        let ds = horner(&terms_of(den), atoms);
        if ds.neg { ds.e.neg() } else { ds.e }
    });
    let with_den = |lower: Option<Expr>, de: Option<Expr>| match (lower, de) {
        (Some(l), Some(d)) => Some(l.mul(&d)),
        (l, None) => l,
        (None, d) => d,
    };
    let upper_pos = mono(&pos, Number::one(), atoms);
    if rest.len() == 1 {
        // A monomial: its number and atoms, the sign outside, over the denominator.
        let (m, c) = &rest[0];
        let coef = mono(m, *c, atoms);
        let upper = match (upper_pos, coef) {
            (Some(p), Some(c)) => c.mul(&p),
            (Some(p), None) => p,
            (None, Some(c)) => c,
            (None, None) => Expr::num(Number::one()),
        };
        let upper = match (negate, upper.node(upper.root())) {
            (true, Math::Num(n)) => Expr::num(n.checked_neg().unwrap_or(*n)),
            (true, _) => upper.neg(),
            (false, _) => upper,
        };
        return match with_den(lower_mono, den_sum) {
            Some(l) => upper.div(&l),
            None => upper,
        };
    }
    let s = horner(&rest, atoms);
    // The sum's own sign folds into the outer one.
    let (negate, mut sum) = (negate ^ s.neg, s.e);
    // A sum factor of the numerator that is also one of the denominator cancels (the exact
    // fraction keeps it: it has no polynomial gcd; the verification checks the quotient).
    let mut den_sum = den_sum;
    while let Some(d) = &den_sum {
        match cancel_common(&sum, d) {
            Some((n, rest)) => {
                sum = n;
                den_sum = rest;
            }
            None => break,
        }
    }
    let lower = with_den(lower_mono, den_sum);
    // The content times what is left of the sum (1 when the whole sum cancelled).
    let times = |p: Expr| {
        if matches!(sum.node(sum.root()), Math::Num(n) if n.is_one()) {
            p
        } else {
            p.mul(&sum)
        }
    };
    match (upper_pos, lower) {
        (Some(p), Some(l)) => {
            let u = times(p);
            (if negate { u.neg() } else { u }).div(&l)
        }
        (Some(p), None) => {
            let u = times(p);
            if negate { u.neg() } else { u }
        }
        (None, Some(l)) => {
            let q = sum.div(&l);
            if negate { q.neg() } else { q }
        }
        (None, None) => {
            if negate {
                sum.neg()
            } else {
                sum
            }
        }
    }
}

/// `num` and `den` without a sum factor they share (by printed form), `den` `None` when
/// nothing of it is left; `None` when they share none.
fn cancel_common(num: &Expr, den: &Expr) -> Option<(Expr, Option<Expr>)> {
    let nf = product_factors(num);
    let df = product_factors(den);
    let dt: Vec<String> = df.iter().map(Expr::to_string).collect();
    let (ni, di) = nf.iter().enumerate().find_map(|(i, f)| {
        if !is_sum(f) {
            return None;
        }
        let t = f.to_string();
        dt.iter().position(|d| *d == t).map(|j| (i, j))
    })?;
    let without = |fs: &[Expr], skip: usize| {
        product_of(
            fs.iter()
                .enumerate()
                .filter(|(k, _)| *k != skip)
                .map(|(_, f)| f),
        )
    };
    let n = without(&nf, ni).unwrap_or_else(|| Expr::num(Number::one()));
    Some((n, without(&df, di)))
}

/// Whether the expression is a sum (or difference) at its root.
fn is_sum(x: &Expr) -> bool {
    matches!(x.node(x.root()), Math::Add(_) | Math::Sub(_))
}

/// The product of the factors, left to right; `None` for none.
fn product_of<'a>(mut fs: impl Iterator<Item = &'a Expr>) -> Option<Expr> {
    let first = fs.next()?.clone();
    Some(fs.fold(first, |acc, f| acc.mul(f)))
}

/// The terms of a polynomial.
fn terms_of(p: &Poly) -> Vec<Term> {
    p.0.iter().map(|(m, c)| (m.clone(), *c)).collect()
}

/// The gcd of the terms' monomials.
fn content_of(terms: &[Term]) -> Mono {
    let mut it = terms.iter();
    let first = it.next().map_or_else(Mono::one, |t| t.0.clone());
    it.fold(first, |g, t| g.gcd(&t.0))
}

/// The positive and the negative exponents of a monomial, apart.
fn split_signs(m: &Mono) -> (Mono, Mono) {
    let (p, n): (Vec<_>, Vec<_>) = m.0.iter().partition(|(_, e)| *e > 0);
    (Mono(p), Mono(n))
}

fn divide(terms: &[Term], m: &Mono) -> Vec<Term> {
    let inv = m.inv();
    terms.iter().map(|(t, c)| (t.mul(&inv), *c)).collect()
}

fn negated(terms: &[Term]) -> Vec<Term> {
    terms
        .iter()
        .map(|(m, c)| (m.clone(), c.checked_neg().unwrap_or(*c)))
        .collect()
}

/// `c * m` printed (Laurent exponents as a quotient), `None` for 1.
fn mono(m: &Mono, c: Number, atoms: &Atoms) -> Option<Expr> {
    (*m != Mono::one() || c != Number::one()).then(|| Poly::monomial(m.clone(), c).to_expr(atoms))
}

/// The greedy factored form of a sum, its sign outside.
fn horner(terms: &[Term], atoms: &Atoms) -> Signed {
    if terms.len() == 1 {
        let (m, c) = &terms[0];
        let e = mono(m, c.abs(), atoms).unwrap_or_else(|| Expr::num(Number::one()));
        return Signed {
            neg: c.is_negative(),
            e,
        };
    }
    let content = content_of(terms);
    if content != Mono::one() {
        let inner = horner(&divide(terms, &content), atoms);
        let (p, n) = split_signs(&content);
        let mut e = inner.e;
        if let Some(pe) = mono(&p, Number::one(), atoms) {
            e = pe.mul(&e);
        }
        if let Some(ne) = mono(&n.inv(), Number::one(), atoms) {
            e = e.div(&ne);
        }
        return Signed { neg: inner.neg, e };
    }
    if terms.iter().all(|(_, c)| c.is_negative()) {
        let inner = horner(&negated(terms), atoms);
        return Signed {
            neg: !inner.neg,
            e: inner.e,
        };
    }
    let Some(a) = best_atom(terms, atoms) else {
        return plain_sum(terms, atoms);
    };
    let (with, without): (Vec<Term>, Vec<Term>) =
        terms.iter().cloned().partition(|(m, _)| m.exponent(a) > 0);
    let (ak, _) = split_signs(&content_of(&with));
    let inner = horner(&divide(&with, &ak), atoms);
    let head = Signed {
        neg: inner.neg,
        e: mono(&ak, Number::one(), atoms)
            .unwrap_or_else(|| Expr::num(Number::one()))
            .mul(&inner.e),
    };
    let mut addends = vec![head];
    addends.extend(addends_of(horner(&without, atoms)));
    common_sum_factor(&addends).unwrap_or_else(|| signed_sum(&addends))
}

/// The atom whose terms' common factor saves the most (the factor's degree times the number
/// of terms beyond the first), the first in print order on a tie; `None` when no atom divides
/// two terms.
fn best_atom(terms: &[Term], atoms: &Atoms) -> Option<AtomId> {
    let mut candidates: Vec<AtomId> = Vec::new();
    for (m, _) in terms {
        for (a, e) in &m.0 {
            if *e > 0 && !candidates.contains(a) {
                candidates.push(*a);
            }
        }
    }
    let mut best: Option<(usize, AtomId)> = None;
    for a in candidates {
        let group: Vec<&Mono> = terms
            .iter()
            .map(|(m, _)| m)
            .filter(|m| m.exponent(a) > 0)
            .collect();
        if group.len() < 2 {
            continue;
        }
        let g = group[1..].iter().fold(group[0].clone(), |g, m| g.gcd(m));
        let degree: usize = g.0.iter().map(|(_, e)| (*e).max(0) as usize).sum();
        let saving = degree * (group.len() - 1);
        let better = match best {
            None => true,
            Some((s, b)) => saving > s || (saving == s && atoms.sort_key(a) < atoms.sort_key(b)),
        };
        if better {
            best = Some((saving, a));
        }
    }
    best.map(|(_, a)| a)
}

/// A sum with no atom in common to two of its terms, in the polynomial's print order.
fn plain_sum(terms: &[Term], atoms: &Atoms) -> Signed {
    let p = Poly(terms.iter().cloned().collect());
    Signed {
        neg: false,
        e: p.to_expr(atoms),
    }
}

/// The addends of a sum expression (its top-level `+` and `-`), signs applied.
fn addends_of(s: Signed) -> Vec<Signed> {
    fn go(e: &Expr, id: egg::Id, neg: bool, out: &mut Vec<Signed>) {
        match e.node(id) {
            Math::Add([a, b]) => {
                go(e, *a, neg, out);
                go(e, *b, neg, out);
            }
            Math::Sub([a, b]) => {
                go(e, *a, neg, out);
                go(e, *b, !neg, out);
            }
            _ => out.push(Signed {
                neg,
                e: e.subexpr(id),
            }),
        }
    }
    let mut out = Vec::new();
    go(&s.e, s.e.root(), s.neg, &mut out);
    out
}

/// `a + b - c ..`, the first addend's sign outside when it is negative.
fn signed_sum(addends: &[Signed]) -> Signed {
    let neg = addends.first().is_some_and(|a| a.neg);
    let terms: Vec<(bool, Expr)> = addends.iter().map(|a| (a.neg ^ neg, a.e.clone())).collect();
    Signed {
        neg,
        e: Expr::signed_sum(&terms),
    }
}

/// `m1 X + m2 X + r` -> `(m1 + m2) X + r`: addends that share a sum factor X are combined,
/// the first X (in addend order) shared by two addends first, until no two share one;
/// `None` when none do.
fn common_sum_factor(addends: &[Signed]) -> Option<Signed> {
    let mut current: Vec<Signed> = addends.to_vec();
    let mut changed = false;
    while let Some(next) = combine_once(&current) {
        current = next;
        changed = true;
    }
    match current.as_slice() {
        [one] if changed => Some(one.clone()),
        _ if changed => Some(signed_sum(&current)),
        _ => None,
    }
}

/// One step of [`common_sum_factor`].
fn combine_once(addends: &[Signed]) -> Option<Vec<Signed>> {
    let exprs: Vec<Vec<Expr>> = addends.iter().map(|a| product_factors(&a.e)).collect();
    let factors: Vec<Vec<String>> = exprs
        .iter()
        .map(|fs| fs.iter().map(Expr::to_string).collect())
        .collect();
    for (i, fs) in exprs.iter().enumerate() {
        for (fi, x) in fs.iter().enumerate() {
            if !is_sum(x) {
                continue;
            }
            let text = &factors[i][fi];
            // Addends with X exactly once among their factors.
            let sharing: Vec<usize> = (0..addends.len())
                .filter(|j| factors[*j].iter().filter(|f| *f == text).count() == 1)
                .collect();
            if sharing.len() < 2 || !sharing.contains(&i) {
                continue;
            }
            let cofactors: Vec<Signed> = sharing
                .iter()
                .map(|j| {
                    let rest = exprs[*j]
                        .iter()
                        .zip(&factors[*j])
                        .filter(|(_, t)| *t != text)
                        .map(|(e, _)| e);
                    Signed {
                        neg: addends[*j].neg,
                        e: product_of(rest).unwrap_or_else(|| Expr::num(Number::one())),
                    }
                })
                .collect();
            let sum = common_sum_factor(&cofactors).unwrap_or_else(|| signed_sum(&cofactors));
            let combined = Signed {
                neg: sum.neg,
                e: sum.e.mul(x),
            };
            let mut out = Vec::with_capacity(addends.len());
            for (j, a) in addends.iter().enumerate() {
                if j == sharing[0] {
                    out.push(combined.clone());
                } else if !sharing.contains(&j) {
                    out.push(a.clone());
                }
            }
            return Some(out);
        }
    }
    None
}

/// The factors of a product, nested products flattened.
fn product_factors(e: &Expr) -> Vec<Expr> {
    let mut out = Vec::new();
    let mut stack = vec![e.root()];
    while let Some(id) = stack.pop() {
        match e.node(id) {
            Math::Mul([a, b]) => {
                stack.push(*b);
                stack.push(*a);
            }
            _ => out.push(e.subexpr(id)),
        }
    }
    out
}
