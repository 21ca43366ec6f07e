//! Exact multivariate Laurent polynomials over named atoms, the algebra of the reduction.
//!
//! An atom is a parameter (`c`), a coordinate or one of its time derivatives (`phi2''`), the
//! input `u`, or an opaque sub-expression of parameters that is not polynomial (`cos(delta)`,
//! `1/(k1 + k2)`). Coefficients are exact rationals, so cancellation (the `phi2` term of (4))
//! is decided exactly. Atom ids are given in order of first use, which is deterministic.

use super::ReduceError;
use crate::expr::{Builder, Expr, Interval, Math, Number};
use egg::Id;
use std::collections::{BTreeMap, HashMap};

/// An atom's id in its [`Atoms`] table.
pub type AtomId = u32;

/// What an atom stands for.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum AtomKind {
    /// A parameter.
    Param {
        /// Known (a value) or unknown (a range).
        known: bool,
    },
    /// The `order`-th time derivative of coordinate `coord`.
    Coord {
        /// Index of the coordinate.
        coord: usize,
        /// Derivative order.
        order: u32,
    },
    /// The control input.
    Input,
    /// A non-polynomial expression of parameters.
    Opaque {
        /// The expression (its symbols are parameters).
        expr: Expr,
        /// Whether every parameter in it is known.
        known: bool,
    },
}

/// The atoms of one reduction, with their printed names.
#[derive(Clone, Debug, Default)]
pub struct Atoms {
    names: Vec<String>,
    kinds: Vec<AtomKind>,
    index: HashMap<String, AtomId>,
}

impl Atoms {
    /// The atom named `name` with `kind`, created on first use.
    pub fn intern(&mut self, name: &str, kind: AtomKind) -> AtomId {
        if let Some(id) = self.index.get(name) {
            return *id;
        }
        let id = self.names.len() as AtomId;
        self.names.push(name.to_owned());
        self.kinds.push(kind);
        self.index.insert(name.to_owned(), id);
        id
    }
    /// The atom's printed name.
    pub fn name(&self, id: AtomId) -> &str {
        &self.names[id as usize]
    }
    /// The atom's kind.
    pub fn kind(&self, id: AtomId) -> &AtomKind {
        &self.kinds[id as usize]
    }
    /// Looks an atom up by name.
    pub fn get(&self, name: &str) -> Option<AtomId> {
        self.index.get(name).copied()
    }
    /// Whether the atom is a known quantity (a known parameter or an opaque one of them).
    pub fn is_known(&self, id: AtomId) -> bool {
        matches!(
            self.kind(id),
            AtomKind::Param { known: true } | AtomKind::Opaque { known: true, .. }
        )
    }
    /// Whether the atom is a parameter quantity (not a coordinate or the input).
    pub fn is_parameter(&self, id: AtomId) -> bool {
        matches!(
            self.kind(id),
            AtomKind::Param { .. } | AtomKind::Opaque { .. }
        )
    }
    /// The coordinate derivative atom `coord^(order)`, named `name` + primes.
    pub fn coord(&mut self, coord_name: &str, coord: usize, order: u32) -> AtomId {
        let name = format!("{coord_name}{}", "'".repeat(order as usize));
        self.intern(&name, AtomKind::Coord { coord, order })
    }
    /// Sort key: atoms print in alphabetical order of their names.
    pub fn sort_key(&self, id: AtomId) -> (u8, &str) {
        let rank = match self.kind(id) {
            AtomKind::Param { .. } => 0,
            AtomKind::Opaque { .. } => 1,
            AtomKind::Coord { .. } => 2,
            AtomKind::Input => 3,
        };
        (rank, self.name(id))
    }
}

/// A monomial: atoms with non-zero integer exponents, sorted by atom id.
#[derive(Clone, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Mono(pub Vec<(AtomId, i32)>);

impl Mono {
    /// The empty monomial 1.
    pub fn one() -> Mono {
        Mono(Vec::new())
    }
    /// A single atom to the first power.
    pub fn atom(a: AtomId) -> Mono {
        Mono(vec![(a, 1)])
    }
    /// The product of two monomials (exponents add).
    pub fn mul(&self, o: &Mono) -> Mono {
        let mut out = Vec::with_capacity(self.0.len() + o.0.len());
        let (mut i, mut j) = (0, 0);
        while i < self.0.len() || j < o.0.len() {
            match (self.0.get(i), o.0.get(j)) {
                (Some(a), Some(b)) if a.0 == b.0 => {
                    if a.1 + b.1 != 0 {
                        out.push((a.0, a.1 + b.1));
                    }
                    i += 1;
                    j += 1;
                }
                (Some(a), Some(b)) if a.0 < b.0 => {
                    out.push(*a);
                    i += 1;
                }
                (Some(a), None) => {
                    out.push(*a);
                    i += 1;
                }
                (_, Some(b)) => {
                    out.push(*b);
                    j += 1;
                }
                (None, None) => break,
            }
        }
        Mono(out)
    }
    /// The product, refused when an exponent would pass [`MAX_EXPONENT`] (nested powers such
    /// as `((p^64)^64)^64` would otherwise wrap the exponent around).
    pub fn checked_mul(&self, o: &Mono) -> Result<Mono, ReduceError> {
        let m = self.mul(o);
        if m.0.iter().any(|(_, e)| e.unsigned_abs() > MAX_EXPONENT) {
            return Err(exponent_error());
        }
        Ok(m)
    }
    /// The inverse monomial (exponents negated).
    pub fn inv(&self) -> Mono {
        Mono(self.0.iter().map(|(a, e)| (*a, -e)).collect())
    }
    /// The exponent of atom `a`.
    pub fn exponent(&self, a: AtomId) -> i32 {
        self.0.iter().find(|(x, _)| *x == a).map_or(0, |(_, e)| *e)
    }
    /// This monomial without atom `a`.
    pub fn without(&self, a: AtomId) -> Mono {
        Mono(self.0.iter().filter(|(x, _)| *x != a).copied().collect())
    }
    /// Splits into the part whose atoms satisfy `f` and the rest.
    pub fn split(&self, f: impl Fn(AtomId) -> bool) -> (Mono, Mono) {
        let (a, b): (Vec<_>, Vec<_>) = self.0.iter().partition(|(x, _)| f(*x));
        (Mono(a), Mono(b))
    }
    /// The element-wise minimum of exponents (the gcd of two Laurent monomials; an atom absent
    /// from one has exponent 0 there).
    pub fn gcd(&self, o: &Mono) -> Mono {
        let mut out = Vec::new();
        let (mut i, mut j) = (0, 0);
        loop {
            let (a, b) = (self.0.get(i), o.0.get(j));
            let (atom, e) = match (a, b) {
                (Some(x), Some(y)) if x.0 == y.0 => {
                    i += 1;
                    j += 1;
                    (x.0, x.1.min(y.1))
                }
                (Some(x), Some(y)) if x.0 < y.0 => {
                    i += 1;
                    (x.0, x.1.min(0))
                }
                (Some(x), None) => {
                    i += 1;
                    (x.0, x.1.min(0))
                }
                (_, Some(y)) => {
                    j += 1;
                    (y.0, y.1.min(0))
                }
                (None, None) => break,
            };
            if e != 0 {
                out.push((atom, e));
            }
        }
        Mono(out)
    }
}

/// Values of atoms, each computed once per evaluation.
struct AtomCache<T>(Vec<Option<T>>);

impl<T> Default for AtomCache<T> {
    fn default() -> Self {
        AtomCache(Vec::new())
    }
}

impl<T: Copy> AtomCache<T> {
    fn get(&mut self, a: AtomId, value: &dyn Fn(AtomId) -> T) -> T {
        let i = a as usize;
        if i >= self.0.len() {
            self.0.resize_with(i + 1, || None);
        }
        *self.0[i].get_or_insert_with(|| value(a))
    }
}

/// The largest exponent of an atom in any term: an expression whose expansion needs a larger
/// one is refused.
pub const MAX_EXPONENT: u32 = 1024;

fn exponent_error() -> ReduceError {
    ReduceError::Arithmetic(format!(
        "a power of a parameter exceeds the exponent limit {MAX_EXPONENT} (nested powers \
         multiply their exponents)"
    ))
}

/// The most term products one polynomial product may take (about a second of work): past
/// it the product is refused before it is computed.
pub const MAX_PRODUCT_WORK: usize = 16_000_000;

/// Products of up to this many term products are formed all at once, sorted and merged;
/// larger ones are summed term by term (bounded memory).
const SORTED_PRODUCT_WORK: usize = 1 << 20;

/// Terms past this count are refused, so that no model can exhaust memory.
pub const MAX_TERMS: usize = 200_000;

/// A Laurent polynomial: monomial -> non-zero exact coefficient.
#[derive(Clone, Debug, Default, PartialEq, Eq, Hash)]
pub struct Poly(pub BTreeMap<Mono, Number>);

fn overflow() -> ReduceError {
    ReduceError::Arithmetic("a coefficient overflowed the exact range (128-bit rationals)".into())
}

impl Poly {
    /// 0.
    pub fn zero() -> Poly {
        Poly(BTreeMap::new())
    }
    /// A constant.
    pub fn constant(n: Number) -> Poly {
        let mut p = Poly::zero();
        if !n.is_zero() {
            p.0.insert(Mono::one(), n);
        }
        p
    }
    /// 1.
    pub fn one() -> Poly {
        Poly::constant(Number::one())
    }
    /// A single atom.
    pub fn atom(a: AtomId) -> Poly {
        Poly::monomial(Mono::atom(a), Number::one())
    }
    /// `n * m`.
    pub fn monomial(m: Mono, n: Number) -> Poly {
        let mut p = Poly::zero();
        if !n.is_zero() {
            p.0.insert(m, n);
        }
        p
    }
    /// Whether this is 0.
    pub fn is_zero(&self) -> bool {
        self.0.is_empty()
    }
    /// The constant value, if the polynomial is a constant.
    pub fn as_constant(&self) -> Option<Number> {
        match self.0.len() {
            0 => Some(Number::zero()),
            1 => self.0.get(&Mono::one()).copied(),
            _ => None,
        }
    }
    /// The single term, if there is exactly one.
    pub fn as_monomial(&self) -> Option<(&Mono, &Number)> {
        if self.0.len() == 1 {
            self.0.iter().next()
        } else {
            None
        }
    }
    fn add_term(&mut self, m: Mono, n: Number) -> Result<(), ReduceError> {
        if n.is_zero() {
            return Ok(());
        }
        let full = self.0.len() >= MAX_TERMS;
        match self.0.entry(m) {
            std::collections::btree_map::Entry::Occupied(mut e) => {
                let s = e.get().checked_add(&n).ok_or_else(overflow)?;
                if s.is_zero() {
                    e.remove();
                } else {
                    *e.get_mut() = s;
                }
            }
            std::collections::btree_map::Entry::Vacant(e) => {
                if full {
                    return Err(ReduceError::TooLarge(MAX_TERMS));
                }
                e.insert(n);
            }
        }
        Ok(())
    }
    /// `self += o`, in place.
    pub fn add_assign(&mut self, o: &Poly) -> Result<(), ReduceError> {
        if o.0.len() <= self.0.len() / 8 {
            // A few terms into many: inserted one by one.
            for (m, n) in &o.0 {
                self.add_term(m.clone(), *n)?;
            }
            return Ok(());
        }
        // Comparable sizes: the two sorted term lists merged in one pass.
        let mine = std::mem::take(&mut self.0);
        let mut theirs = o.0.iter().peekable();
        let mut out: Vec<(Mono, Number)> = Vec::with_capacity(mine.len() + o.0.len());
        for (m, c) in mine {
            while let Some((om, oc)) = theirs.next_if(|(om, _)| **om < m) {
                out.push((om.clone(), *oc));
            }
            match theirs.next_if(|(om, _)| **om == m) {
                Some((_, oc)) => {
                    let s = c.checked_add(oc).ok_or_else(overflow)?;
                    if !s.is_zero() {
                        out.push((m, s));
                    }
                }
                None => out.push((m, c)),
            }
        }
        out.extend(theirs.map(|(m, c)| (m.clone(), *c)));
        if out.len() > MAX_TERMS {
            return Err(ReduceError::TooLarge(MAX_TERMS));
        }
        self.0 = out.into_iter().collect();
        Ok(())
    }
    /// `sum a_i * b_i` over `pairs`, formed at once (one sort for all the term products).
    pub fn sum_of_products(pairs: &[(&Poly, &Poly)]) -> Result<Poly, ReduceError> {
        let work: usize = pairs
            .iter()
            .map(|(a, b)| a.0.len().saturating_mul(b.0.len()))
            .fold(0, usize::saturating_add);
        if work > SORTED_PRODUCT_WORK {
            let mut out = Poly::zero();
            for (a, b) in pairs {
                out.add_assign(&a.mul(b)?)?;
            }
            return Ok(out);
        }
        // Every term product, then sorted and merged: one sort instead of a tree insertion
        // per product.
        let mut terms: Vec<(Mono, Number)> = Vec::with_capacity(work);
        for (a, b) in pairs {
            for (ma, ca) in &a.0 {
                for (mb, cb) in &b.0 {
                    terms.push((
                        ma.checked_mul(mb)?,
                        ca.checked_mul(cb).ok_or_else(overflow)?,
                    ));
                }
            }
        }
        Poly::from_terms(terms)
    }
    /// `self + o`.
    pub fn add(&self, o: &Poly) -> Result<Poly, ReduceError> {
        let mut out = self.clone();
        out.add_assign(o)?;
        Ok(out)
    }
    /// `self - o`.
    pub fn sub(&self, o: &Poly) -> Result<Poly, ReduceError> {
        self.add(&o.neg()?)
    }
    /// `self -= o`, in place.
    pub fn sub_assign(&mut self, o: &Poly) -> Result<(), ReduceError> {
        self.add_assign(&o.neg()?)
    }
    /// `-self`.
    pub fn neg(&self) -> Result<Poly, ReduceError> {
        self.scale(&Number::int(-1))
    }
    /// `n * self`.
    pub fn scale(&self, n: &Number) -> Result<Poly, ReduceError> {
        if n.is_zero() {
            return Ok(Poly::zero());
        }
        let mut out = self.clone();
        if !n.is_one() {
            for c in out.0.values_mut() {
                *c = c.checked_mul(n).ok_or_else(overflow)?;
            }
        }
        Ok(out)
    }
    /// `self * o`.
    pub fn mul(&self, o: &Poly) -> Result<Poly, ReduceError> {
        let work = self.0.len().saturating_mul(o.0.len());
        if work > MAX_PRODUCT_WORK {
            return Err(ReduceError::Arithmetic(format!(
                "a product of expressions of {} and {} terms ({work} term products) exceeds the \
                 limit of {MAX_PRODUCT_WORK}: the expanded train is too large (simplify the \
                 parameter expressions, or lump them into one parameter)",
                self.0.len(),
                o.0.len()
            )));
        }
        if work > SORTED_PRODUCT_WORK {
            // Too many products to hold at once: summed into the tree as they come.
            let mut out = Poly::zero();
            for (ma, ca) in &self.0 {
                for (mb, cb) in &o.0 {
                    out.add_term(
                        ma.checked_mul(mb)?,
                        ca.checked_mul(cb).ok_or_else(overflow)?,
                    )?;
                }
            }
            return Ok(out);
        }
        Poly::sum_of_products(&[(self, o)])
    }
    /// The polynomial of `terms`, equal monomials summed.
    fn from_terms(mut terms: Vec<(Mono, Number)>) -> Result<Poly, ReduceError> {
        terms.sort_unstable_by(|a, b| a.0.cmp(&b.0));
        let mut merged: Vec<(Mono, Number)> = Vec::with_capacity(terms.len());
        for (m, c) in terms {
            match merged.last_mut() {
                Some(last) if last.0 == m => {
                    last.1 = last.1.checked_add(&c).ok_or_else(overflow)?;
                    if last.1.is_zero() {
                        merged.pop();
                    }
                }
                _ => merged.push((m, c)),
            }
        }
        if merged.len() > MAX_TERMS {
            return Err(ReduceError::TooLarge(MAX_TERMS));
        }
        Ok(Poly(merged.into_iter().collect()))
    }
    /// `self * n * m`.
    pub fn mul_monomial(&self, m: &Mono, n: &Number) -> Result<Poly, ReduceError> {
        if *m == Mono::one() {
            return self.scale(n);
        }
        let one = n.is_one();
        // Distinct monomials stay distinct; the tree is bulk-built from the sorted products.
        let terms = self
            .0
            .iter()
            .map(|(ma, ca)| {
                let c = if one {
                    *ca
                } else {
                    ca.checked_mul(n).ok_or_else(overflow)?
                };
                Ok((ma.checked_mul(m)?, c))
            })
            .collect::<Result<BTreeMap<_, _>, ReduceError>>()?;
        Ok(Poly(terms))
    }
    /// `self^k`, k >= 0.
    pub fn powi(&self, k: u32) -> Result<Poly, ReduceError> {
        // Refused before any work when the result's exponents would pass the limit.
        let top = self
            .0
            .keys()
            .flat_map(|m| m.0.iter().map(|(_, e)| e.unsigned_abs()))
            .max()
            .unwrap_or(0);
        if top.checked_mul(k).is_none_or(|d| d > MAX_EXPONENT) {
            return Err(exponent_error());
        }
        // By squaring: log2(k) products, not k.
        let mut acc = Poly::one();
        let mut base = self.clone();
        let mut k = k;
        while k > 0 {
            if k & 1 == 1 {
                acc = acc.mul(&base)?;
            }
            k >>= 1;
            if k > 0 {
                base = base.mul(&base)?;
            }
        }
        Ok(acc)
    }
    /// The partial derivative with respect to atom `a`.
    pub fn diff(&self, a: AtomId) -> Result<Poly, ReduceError> {
        let mut out = Poly::zero();
        for (m, c) in &self.0 {
            let e = m.exponent(a);
            if e == 0 {
                continue;
            }
            let rest = m.without(a);
            let m2 = if e == 1 {
                rest
            } else {
                rest.mul(&Mono(vec![(a, e - 1)]))
            };
            out.add_term(
                m2,
                c.checked_mul(&Number::int(i128::from(e)))
                    .ok_or_else(overflow)?,
            )?;
        }
        Ok(out)
    }
    /// The total time derivative: parameters are constant, `q^(k)` has derivative `q^(k+1)`.
    pub fn time_derivative(
        &self,
        atoms: &mut Atoms,
        coord_names: &[String],
    ) -> Result<Poly, ReduceError> {
        let used: std::collections::BTreeSet<AtomId> = self
            .0
            .keys()
            .flat_map(|m| m.0.iter().map(|(a, _)| *a))
            .collect();
        let mut out = Poly::zero();
        for a in used {
            if let AtomKind::Coord { coord, order } = *atoms.kind(a) {
                let next = atoms.coord(&coord_names[coord], coord, order + 1);
                let term = self.diff(a)?.mul(&Poly::atom(next))?;
                out.add_assign(&term)?;
            } else if matches!(atoms.kind(a), AtomKind::Input) {
                return Err(ReduceError::Nonlinear(
                    "the input appears inside a term that must be differentiated".into(),
                ));
            }
        }
        Ok(out)
    }
    /// The atoms used.
    pub fn atoms(&self) -> std::collections::BTreeSet<AtomId> {
        self.0
            .keys()
            .flat_map(|m| m.0.iter().map(|(a, _)| *a))
            .collect()
    }
    /// The gcd of all monomials (the monomial content); 1 for the zero polynomial.
    pub fn monomial_content(&self) -> Mono {
        let mut it = self.0.keys();
        let Some(first) = it.next() else {
            return Mono::one();
        };
        it.fold(first.clone(), |g, m| g.gcd(m))
    }
    /// Evaluates with a value per atom.
    pub fn eval(&self, value: &dyn Fn(AtomId) -> f64) -> f64 {
        // Each atom's value once (an opaque atom's is an expression of its own).
        let mut cache = AtomCache::default();
        let mut sum = 0.0;
        for (m, c) in &self.0 {
            let mut p = c.to_f64();
            for (a, e) in &m.0 {
                p *= cache.get(*a, value).powi(*e);
            }
            sum += p;
        }
        sum
    }
    /// Encloses the value when each atom lies in its interval.
    pub fn eval_interval(&self, value: &dyn Fn(AtomId) -> Interval) -> Interval {
        let mut cache = AtomCache::default();
        let mut sum = Interval::point(0.0);
        for (m, c) in &self.0 {
            let cn = c.to_f64();
            let mut p = if c.to_integer().is_some() {
                Interval::point(cn)
            } else {
                Interval::new(cn.next_down(), cn.next_up())
            };
            for (a, e) in &m.0 {
                p = p * cache.get(*a, value).powi(*e);
            }
            sum = sum + p;
        }
        sum
    }

    /// The polynomial as an expression: terms sorted by atom names, negative terms subtracted.
    pub fn to_expr(&self, atoms: &Atoms) -> Expr {
        let mut b = Builder::default();
        self.write(&mut b, atoms);
        b.finish()
    }

    /// [`Poly::to_expr`] written into `b`; returns its root.
    pub fn write(&self, b: &mut Builder, atoms: &Atoms) -> Id {
        // The atoms used, in name order: a factor is its atom's rank in that order, so that
        // sorting compares integers, and each atom's expression is built once.
        let mut used: Vec<AtomId> = self.atoms().into_iter().collect();
        used.sort_by(|x, y| atoms.sort_key(*x).cmp(&atoms.sort_key(*y)));
        let mut rank = vec![0u32; used.iter().max().map_or(0, |a| *a as usize + 1)];
        for (r, a) in used.iter().enumerate() {
            rank[*a as usize] = r as u32;
        }
        let exprs: Vec<Expr> = used.iter().map(|a| atom_expr(atoms, *a)).collect();
        // (factors as (rank, exponent), total degree, coefficient)
        type Term = (Vec<(u32, i32)>, i32, Number);
        let mut terms: Vec<Term> = self
            .0
            .iter()
            .map(|(m, c)| {
                let mut f: Vec<(u32, i32)> =
                    m.0.iter().map(|(a, e)| (rank[*a as usize], *e)).collect();
                f.sort_unstable();
                let degree = f.iter().map(|x| x.1.abs()).sum();
                (f, degree, *c)
            })
            .collect();
        // Higher total degree first, then by names (higher exponents first); independent of
        // atom ids. Monomials are distinct, so no two keys are equal.
        terms.sort_unstable_by(|x, y| {
            y.1.cmp(&x.1).then_with(|| {
                x.0.iter()
                    .map(|(r, e)| (*r, -*e))
                    .cmp(y.0.iter().map(|(r, e)| (*r, -*e)))
            })
        });
        let mut acc: Option<Id> = None;
        for (factors, _, c) in terms {
            let id = monomial_into(b, &exprs, &factors, c.abs());
            acc = Some(b.signed(acc, c.is_negative(), id));
        }
        acc.unwrap_or_else(|| b.push(Math::Num(Number::zero())))
    }
}

mod convert;
pub(crate) use convert::fn_ctor;
use convert::monomial_into;
pub use convert::{SymbolRole, atom_expr, from_expr};
