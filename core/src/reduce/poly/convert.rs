//! Conversion between expressions and polynomials: [`from_expr`] reads an expression as a
//! polynomial over atoms, [`atom_expr`] and the printing of monomials go back.

use super::*;

/// `mag * prod(atom^e)` with negative exponents as a denominator, written into `b` (the
/// nodes in the order `Expr`'s operations would give them); a factor `(i, e)` is
/// `exprs[i]^e`. Returns the root.
pub(super) fn monomial_into(
    b: &mut Builder,
    exprs: &[Expr],
    factors: &[(u32, i32)],
    mag: Number,
) -> Id {
    let product = |b: &mut Builder, fs: &mut dyn Iterator<Item = (u32, i32)>| {
        let mut acc: Option<Id> = None;
        for (a, e) in fs {
            let base = b.append(&exprs[a as usize]);
            let f = if e == 1 {
                base
            } else {
                let k = b.push(Math::Num(Number::int(i128::from(e))));
                b.push(Math::Pow([base, k]))
            };
            acc = Some(match acc {
                None => f,
                Some(x) => b.push(Math::Mul([x, f])),
            });
        }
        acc
    };
    // Integer coefficient in front; a fractional one p/q puts p in front and q below.
    let (p, q) = (Number::int(*mag.0.numer()), Number::int(*mag.0.denom()));
    let has_num = factors.iter().any(|x| x.1 > 0);
    let lead = (!p.is_one() || !has_num).then(|| b.push(Math::Num(p)));
    let num = product(b, &mut factors.iter().filter(|x| x.1 > 0).copied());
    let num = match (lead, num) {
        (Some(l), Some(n)) => b.push(Math::Mul([l, n])),
        (Some(l), None) => l,
        (None, Some(n)) => n,
        (None, None) => b.push(Math::Num(p)),
    };
    let has_den = factors.iter().any(|x| x.1 < 0);
    if !has_den && q.is_one() {
        return num;
    }
    let ql = (!q.is_one()).then(|| b.push(Math::Num(q)));
    let den = product(
        b,
        &mut factors.iter().filter(|x| x.1 < 0).map(|(a, e)| (*a, -e)),
    );
    let den = match (ql, den) {
        (Some(l), Some(d)) => b.push(Math::Mul([l, d])),
        (Some(l), None) => l,
        (None, Some(d)) => d,
        // Not reached: without atoms below, q is not 1.
        (None, None) => b.push(Math::Num(Number::one())),
    };
    b.push(Math::Div([num, den]))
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
    use egg::Language;
    let nodes = e.rec().as_ref();
    // How many parents still need each node's value: a value is moved into its last user (a
    // sum grows in place) and dropped once used, so memory follows the live frontier of the
    // walk, not the whole expression.
    let mut uses = vec![0u32; nodes.len()];
    for node in nodes {
        for c in node.children() {
            uses[usize::from(*c)] += 1;
        }
    }
    let mut vals: Vec<Poly> = Vec::with_capacity(nodes.len());
    for (i, node) in nodes.iter().enumerate() {
        let owned = |vals: &mut Vec<Poly>, uses: &[u32], id: &Id| {
            let k = usize::from(*id);
            if uses[k] == 1 {
                std::mem::take(&mut vals[k])
            } else {
                vals[k].clone()
            }
        };
        let p = match node {
            Math::Add([a, b]) if a != b => {
                let mut s = owned(&mut vals, &uses, a);
                s.add_assign(&vals[usize::from(*b)])?;
                s
            }
            Math::Sub([a, b]) if a != b => {
                let mut s = owned(&mut vals, &uses, a);
                s.sub_assign(&vals[usize::from(*b)])?;
                s
            }
            _ => convert_node(e, i, node, &vals, atoms, coord_names, role)?,
        };
        for c in node.children() {
            let k = usize::from(*c);
            uses[k] -= 1;
            if uses[k] == 0 {
                vals[k] = Poly::default();
            }
        }
        vals.push(p);
    }
    vals.pop()
        .ok_or_else(|| ReduceError::Arithmetic("empty expression".into()))
}

/// The value of one node from its children's values.
fn convert_node(
    e: &Expr,
    i: usize,
    node: &Math,
    vals: &[Poly],
    atoms: &mut Atoms,
    coord_names: &[String],
    role: &dyn Fn(&str) -> Option<SymbolRole>,
) -> Result<Poly, ReduceError> {
    let v = |id: &Id| &vals[usize::from(*id)];
    Ok(match node {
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
    })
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
