//! Exact multivariate Laurent polynomials over named atoms, the algebra of the reduction.
//!
//! An atom is a parameter (`c`), a coordinate or one of its time derivatives (`phi2''`), the
//! input `u`, or an opaque sub-expression of parameters that is not polynomial (`cos(delta)`,
//! `1/(k1 + k2)`). Coefficients are exact rationals, so cancellation (the `phi2` term of (4))
//! is decided exactly. Atom ids are given in order of first use, which is deterministic.

use super::ReduceError;
use crate::expr::{Expr, Interval, Math, Number};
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
    /// The element-wise minimum of exponents (the gcd of two Laurent monomials).
    pub fn gcd(&self, o: &Mono) -> Mono {
        let mut out = Vec::new();
        let atoms: std::collections::BTreeSet<AtomId> =
            self.0.iter().chain(o.0.iter()).map(|(a, _)| *a).collect();
        for a in atoms {
            let e = self.exponent(a).min(o.exponent(a));
            if e != 0 {
                out.push((a, e));
            }
        }
        Mono(out)
    }
}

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
        match self.0.get_mut(&m) {
            Some(c) => {
                let s = c.checked_add(&n).ok_or_else(overflow)?;
                if s.is_zero() {
                    self.0.remove(&m);
                } else {
                    *c = s;
                }
            }
            None => {
                if self.0.len() >= MAX_TERMS {
                    return Err(ReduceError::TooLarge(MAX_TERMS));
                }
                self.0.insert(m, n);
            }
        }
        Ok(())
    }
    /// `self += o`, in place.
    pub fn add_assign(&mut self, o: &Poly) -> Result<(), ReduceError> {
        for (m, n) in &o.0 {
            self.add_term(m.clone(), *n)?;
        }
        Ok(())
    }
    /// `self + o`.
    pub fn add(&self, o: &Poly) -> Result<Poly, ReduceError> {
        let mut out = self.clone();
        for (m, n) in &o.0 {
            out.add_term(m.clone(), *n)?;
        }
        Ok(out)
    }
    /// `self - o`.
    pub fn sub(&self, o: &Poly) -> Result<Poly, ReduceError> {
        self.add(&o.neg()?)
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
        let mut out = BTreeMap::new();
        for (m, c) in &self.0 {
            out.insert(m.clone(), c.checked_mul(n).ok_or_else(overflow)?);
        }
        Ok(Poly(out))
    }
    /// `self * o`.
    pub fn mul(&self, o: &Poly) -> Result<Poly, ReduceError> {
        let mut out = Poly::zero();
        for (ma, ca) in &self.0 {
            for (mb, cb) in &o.0 {
                out.add_term(ma.mul(mb), ca.checked_mul(cb).ok_or_else(overflow)?)?;
            }
        }
        Ok(out)
    }
    /// `self * n * m`.
    pub fn mul_monomial(&self, m: &Mono, n: &Number) -> Result<Poly, ReduceError> {
        let mut out = BTreeMap::new();
        for (ma, ca) in &self.0 {
            out.insert(ma.mul(m), ca.checked_mul(n).ok_or_else(overflow)?);
        }
        Ok(Poly(out))
    }
    /// `self^k`, k >= 0.
    pub fn powi(&self, k: u32) -> Result<Poly, ReduceError> {
        let mut acc = Poly::one();
        for _ in 0..k {
            acc = acc.mul(self)?;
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
                out = out.add(&term)?;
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
        let mut sum = 0.0;
        for (m, c) in &self.0 {
            let mut p = c.to_f64();
            for (a, e) in &m.0 {
                p *= value(*a).powi(*e);
            }
            sum += p;
        }
        sum
    }
    /// Encloses the value when each atom lies in its interval.
    pub fn eval_interval(&self, value: &dyn Fn(AtomId) -> Interval) -> Interval {
        let mut sum = Interval::point(0.0);
        for (m, c) in &self.0 {
            let cn = c.to_f64();
            let mut p = if c.to_integer().is_some() {
                Interval::point(cn)
            } else {
                Interval::new(cn.next_down(), cn.next_up())
            };
            for (a, e) in &m.0 {
                p = p * value(*a).powi(*e);
            }
            sum = sum + p;
        }
        sum
    }

    /// The polynomial as an expression: terms sorted by atom names, negative terms subtracted.
    pub fn to_expr(&self, atoms: &Atoms) -> Expr {
        let mut terms: Vec<(Vec<(AtomId, i32)>, Number)> = self
            .0
            .iter()
            .map(|(m, c)| {
                let mut f = m.0.clone();
                f.sort_by(|x, y| atoms.sort_key(x.0).cmp(&atoms.sort_key(y.0)));
                (f, *c)
            })
            .collect();
        // Higher total degree first, then by names; stable and independent of atom ids.
        terms.sort_by(|a, b| {
            let da: i32 = a.0.iter().map(|x| x.1.abs()).sum();
            let db: i32 = b.0.iter().map(|x| x.1.abs()).sum();
            db.cmp(&da).then_with(|| {
                let ka: Vec<_> = a.0.iter().map(|x| (atoms.sort_key(x.0), -x.1)).collect();
                let kb: Vec<_> = b.0.iter().map(|x| (atoms.sort_key(x.0), -x.1)).collect();
                ka.cmp(&kb)
            })
        });
        let signed: Vec<(bool, Expr)> = terms
            .into_iter()
            .map(|(factors, c)| {
                let neg = c.is_negative();
                let mag = if neg { c.checked_neg().unwrap_or(c) } else { c };
                (neg, monomial_expr(atoms, &factors, mag))
            })
            .collect();
        Expr::signed_sum(&signed)
    }
}

/// `mag * prod(atom^e)` with negative exponents as a denominator.
fn monomial_expr(atoms: &Atoms, factors: &[(AtomId, i32)], mag: Number) -> Expr {
    let product = |fs: &mut dyn Iterator<Item = (AtomId, i32)>| -> Option<Expr> {
        let mut acc: Option<Expr> = None;
        for (a, e) in fs {
            let base = atom_expr(atoms, a);
            let f = if e == 1 {
                base
            } else {
                base.pow(&Expr::num(Number::int(i128::from(e))))
            };
            acc = Some(match acc {
                None => f,
                Some(x) => x.mul(&f),
            });
        }
        acc
    };
    let num = product(&mut factors.iter().filter(|x| x.1 > 0).copied());
    let den = product(&mut factors.iter().filter(|x| x.1 < 0).map(|(a, e)| (*a, -e)));
    // Integer coefficient in front; a fractional one p/q puts p in front and q below.
    let (p, q) = (Number::int(*mag.0.numer()), Number::int(*mag.0.denom()));
    let num = match num {
        None => Expr::num(p),
        Some(n) if p.is_one() => n,
        Some(n) => Expr::num(p).mul(&n),
    };
    let den = match (den, q.is_one()) {
        (None, true) => None,
        (None, false) => Some(Expr::num(q)),
        (Some(d), true) => Some(d),
        (Some(d), false) => Some(Expr::num(q).mul(&d)),
    };
    match den {
        None => num,
        Some(d) => num.div(&d),
    }
}

/// An atom as an expression: a symbol, a derivative, or the opaque expression itself.
pub fn atom_expr(atoms: &Atoms, a: AtomId) -> Expr {
    match atoms.kind(a) {
        AtomKind::Opaque { expr, .. } => expr.clone(),
        AtomKind::Coord { order, .. } => {
            let base = atoms.name(a).trim_end_matches('\'');
            let mut e = Expr::sym(base);
            for _ in 0..*order {
                e = e.unary(Math::Dt);
            }
            e
        }
        _ => Expr::sym(atoms.name(a)),
    }
}

/// How a symbol of an expression is read when converting to a polynomial.
#[derive(Debug)]
pub enum SymbolRole {
    /// A parameter (known or not).
    Param(bool),
    /// Coordinate with this index.
    Coord(usize),
    /// The input.
    Input,
}

/// Converts an expression into a polynomial over atoms.
///
/// Non-polynomial parts of parameters (functions, non-integer powers, division by a sum)
/// become opaque atoms; the same parts of coordinates are a [`ReduceError::Nonlinear`].
pub fn from_expr(
    e: &Expr,
    atoms: &mut Atoms,
    coord_names: &[String],
    role: &dyn Fn(&str) -> Option<SymbolRole>,
) -> Result<Poly, ReduceError> {
    let nodes = e.rec().as_ref();
    let mut vals: Vec<Poly> = Vec::with_capacity(nodes.len());
    for (i, node) in nodes.iter().enumerate() {
        let v = |id: &Id| &vals[usize::from(*id)];
        let p = match node {
            Math::Num(n) => Poly::constant(*n),
            Math::Symbol(s) => match role(s.as_str()) {
                Some(SymbolRole::Param(known)) => {
                    Poly::atom(atoms.intern(s.as_str(), AtomKind::Param { known }))
                }
                Some(SymbolRole::Coord(c)) => Poly::atom(atoms.coord(&coord_names[c], c, 0)),
                Some(SymbolRole::Input) => Poly::atom(atoms.intern(s.as_str(), AtomKind::Input)),
                None => return Err(ReduceError::UnknownSymbol(s.as_str().to_owned())),
            },
            Math::Add([a, b]) => v(a).add(v(b))?,
            Math::Sub([a, b]) => v(a).sub(v(b))?,
            Math::Mul([a, b]) => v(a).mul(v(b))?,
            Math::Neg([a]) => v(a).neg()?,
            Math::Div([a, b]) => {
                let den = v(b);
                if den.is_zero() {
                    return Err(ReduceError::Arithmetic("division by zero".into()));
                }
                match den.as_monomial() {
                    Some((m, c)) => {
                        let inv = Number::one().checked_div(c).ok_or_else(overflow)?;
                        v(a).mul_monomial(&m.inv(), &inv)?
                    }
                    None => {
                        let r = opaque(
                            atoms,
                            &Expr::num(Number::one()).div(&den.to_expr(atoms)),
                            den,
                        )?;
                        v(a).mul(&Poly::atom(r))?
                    }
                }
            }
            Math::Pow([a, b]) => {
                let base = v(a);
                match v(b).as_constant().and_then(|n| n.to_integer()) {
                    Some(k) if (0..=64).contains(&k) => base.powi(k as u32)?,
                    Some(k) if (-64..0).contains(&k) => match base.as_monomial() {
                        Some((m, c)) => {
                            let inv = Number::one().checked_div(c).ok_or_else(overflow)?;
                            let one = Poly::monomial(m.inv(), inv);
                            one.powi(k.unsigned_abs() as u32)?
                        }
                        None => {
                            let r = opaque(
                                atoms,
                                &Expr::num(Number::one()).div(&base.to_expr(atoms)),
                                base,
                            )?;
                            Poly::atom(r).powi(k.unsigned_abs() as u32)?
                        }
                    },
                    _ => {
                        let whole = base.to_expr(atoms).pow(&v(b).to_expr(atoms));
                        let both = base.add(v(b))?;
                        Poly::atom(opaque(atoms, &whole, &both)?)
                    }
                }
            }
            Math::Dt([a]) => {
                let inner = v(a);
                match inner.as_monomial() {
                    Some((m, c)) if c.is_one() && m.0.len() == 1 && m.0[0].1 == 1 => {
                        match *atoms.kind(m.0[0].0) {
                            AtomKind::Coord { coord, order } => {
                                Poly::atom(atoms.coord(&coord_names[coord], coord, order + 1))
                            }
                            _ => {
                                return Err(ReduceError::Nonlinear(format!(
                                    "`{}` is differentiated, but only coordinates have derivatives",
                                    e.subexpr(Id::from(i))
                                )));
                            }
                        }
                    }
                    _ => inner.time_derivative(atoms, coord_names)?,
                }
            }
            f => {
                let arg = v(&f.children_first());
                let call = arg.to_expr(atoms).unary(fn_ctor(f));
                Poly::atom(opaque(atoms, &call, arg)?)
            }
        };
        vals.push(p);
    }
    vals.pop()
        .ok_or_else(|| ReduceError::Arithmetic("empty expression".into()))
}

trait FirstChild {
    fn children_first(&self) -> Id;
}
impl FirstChild for Math {
    fn children_first(&self) -> Id {
        use egg::Language;
        self.children()[0]
    }
}

/// The constructor of a function node (`sin`, ..., `sqrt`), from any node of that kind.
pub(crate) fn fn_ctor(f: &Math) -> fn([Id; 1]) -> Math {
    match f {
        Math::Sin(_) => Math::Sin,
        Math::Cos(_) => Math::Cos,
        Math::Tan(_) => Math::Tan,
        Math::Exp(_) => Math::Exp,
        Math::Log(_) => Math::Log,
        _ => Math::Sqrt,
    }
}

/// An opaque atom for `expr`, whose polynomial content `inside` must be free of coordinates.
fn opaque(atoms: &mut Atoms, expr: &Expr, inside: &Poly) -> Result<AtomId, ReduceError> {
    let mut known = true;
    for a in inside.atoms() {
        match atoms.kind(a) {
            AtomKind::Coord { .. } | AtomKind::Input => {
                return Err(ReduceError::Nonlinear(format!(
                    "`{expr}` depends nonlinearly on `{}`; the normal form needs equations linear in the coordinates and the input",
                    atoms.name(a)
                )));
            }
            _ => known &= atoms.is_known(a),
        }
    }
    let name = expr.to_string();
    Ok(atoms.intern(
        &name,
        AtomKind::Opaque {
            expr: expr.clone(),
            known,
        },
    ))
}
