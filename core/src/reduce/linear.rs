//! Equations of motion in operator form: row i is `sum_k P_ik(s) q_k = b_i u`, with `s` the
//! time-derivative operator and the `P_ik` polynomials in `s` whose coefficients are exact
//! polynomials in the parameters.

use super::poly::{AtomKind, Atoms, Poly, SymbolRole, from_expr};
use super::{ReduceError, located};
use crate::model::{Equations, Loc, Model, ModelErrors};
use std::collections::BTreeMap;

/// A polynomial in `s`: entry k is the coefficient of `s^k`.
pub(crate) type SPoly = Vec<Poly>;

/// Where a row or a link of the system comes from, for messages.
#[derive(Clone, Debug)]
pub(crate) struct Origin {
    pub loc: Loc,
    pub key: String,
    /// `body \`wheel1\`` or `equation 2`.
    pub label: String,
}

/// One equation in operator form.
#[derive(Clone, Debug)]
pub(crate) struct Row {
    /// `P_ik` for every coordinate k.
    pub p: Vec<SPoly>,
    /// The gain of the input.
    pub b: Poly,
    /// The whole equation, `lhs - b u`, as a polynomial (for printing).
    pub lhs: Poly,
}

/// A linear system of equations of motion.
#[derive(Clone, Debug)]
pub(crate) struct System {
    pub atoms: Atoms,
    pub coords: Vec<String>,
    pub rows: Vec<Row>,
    pub output: usize,
    pub input_symbol: String,
    pub row_origin: Vec<Origin>,
    /// For train models: the coupling behind a pair of coordinates (a < b).
    pub link_origin: BTreeMap<(usize, usize), Origin>,
}

impl System {
    /// The equations as text, `lhs = b*u`.
    pub fn equations_text(&self) -> Vec<super::MotionEquation> {
        self.rows
            .iter()
            .enumerate()
            .map(|(i, row)| {
                let rhs = if row.b.is_zero() {
                    "0".to_owned()
                } else {
                    let u = self.atoms.get(&self.input_symbol);
                    match u {
                        Some(u) => row
                            .b
                            .mul(&Poly::atom(u))
                            .map(|p| p.to_expr(&self.atoms).to_string())
                            .unwrap_or_default(),
                        None => row.b.to_expr(&self.atoms).to_string(),
                    }
                };
                super::MotionEquation {
                    coordinate: self.coords[i].clone(),
                    text: format!("{} = {}", row.lhs.to_expr(&self.atoms), rhs),
                }
            })
            .collect()
    }

    /// `M q'' + C q' + K q = b u`, if no operator entry has degree above 2.
    pub fn matrices(&self) -> Option<super::LinearSystem> {
        let n = self.coords.len();
        let entry = |i: usize, k: usize, order: usize| -> Option<crate::expr::Expr> {
            let sp = &self.rows[i].p[k];
            if sp.len() > 3 {
                return None;
            }
            Some(
                sp.get(order)
                    .map_or_else(Poly::zero, Clone::clone)
                    .to_expr(&self.atoms),
            )
        };
        let matrix = |order: usize| -> Option<Vec<Vec<crate::expr::Expr>>> {
            (0..n)
                .map(|i| (0..n).map(|k| entry(i, k, order)).collect())
                .collect()
        };
        Some(super::LinearSystem {
            coordinates: self.coords.clone(),
            mass: matrix(2)?,
            damping: matrix(1)?,
            stiffness: matrix(0)?,
            input: self.rows.iter().map(|r| r.b.to_expr(&self.atoms)).collect(),
            output: self.output,
        })
    }

    /// The coordinate and its derivative order of an atom, if it is one.
    fn coord_of(&self, a: u32) -> Option<(usize, u32)> {
        match self.atoms.kind(a) {
            AtomKind::Coord { coord, order } => Some((*coord, *order)),
            _ => None,
        }
    }

    /// Splits the polynomial `e` (an equation `e = 0`) into operator form.
    pub fn row_from(&mut self, e: &Poly) -> Result<Row, ReduceError> {
        let n = self.coords.len();
        let mut p: Vec<SPoly> = vec![Vec::new(); n];
        let mut b = Poly::zero();
        let mut lhs = Poly::zero();
        for (m, c) in &e.0 {
            let (dynamic, param) = m.split(|a| !self.atoms.is_parameter(a));
            let term = Poly::monomial(param.clone(), *c);
            match dynamic.0.as_slice() {
                [] => {
                    return Err(ReduceError::Nonlinear(format!(
                        "the term `{}` involves no coordinate and no input (a constant torque \
                         belongs to the disturbance, not to the equations)",
                        Poly::monomial(m.clone(), *c).to_expr(&self.atoms)
                    )));
                }
                [(a, 1)] => match self.coord_of(*a) {
                    Some((k, order)) => {
                        let order = order as usize;
                        if p[k].len() <= order {
                            p[k].resize(order + 1, Poly::zero());
                        }
                        p[k][order].add_assign(&term)?;
                        lhs.0.insert(m.clone(), *c);
                    }
                    None => b.sub_assign(&term)?,
                },
                _ => {
                    return Err(ReduceError::Nonlinear(format!(
                        "the term `{}` is not linear in the coordinates and the input",
                        Poly::monomial(m.clone(), *c).to_expr(&self.atoms)
                    )));
                }
            }
        }
        for sp in &mut p {
            trim(sp);
        }
        Ok(Row { p, b, lhs })
    }
}

/// Drops zero leading coefficients.
pub(crate) fn trim(sp: &mut SPoly) {
    while sp.last().is_some_and(Poly::is_zero) {
        sp.pop();
    }
}

/// The role of each symbol: parameters (known or not), coordinates, the input.
pub(crate) fn roles<'a>(
    model: &'a Model,
    coords: &'a [String],
    input: &'a str,
) -> impl Fn(&str) -> Option<SymbolRole> + 'a {
    move |s: &str| {
        if let Some(k) = coords.iter().position(|c| c == s) {
            return Some(SymbolRole::Coord(k));
        }
        if s == input {
            return Some(SymbolRole::Input);
        }
        model
            .parameters
            .get(s)
            .map(|p| SymbolRole::Param(p.is_known()))
    }
}

/// The operator form of an `equations:` model. Equation i belongs to coordinate i.
pub(crate) fn from_equations(model: &Model, eqs: &Equations) -> Result<System, ModelErrors> {
    let coords: Vec<String> = eqs.coordinates.iter().map(|c| c.value.clone()).collect();
    let output = coords
        .iter()
        .position(|c| *c == eqs.output.value)
        .ok_or_else(|| {
            located(
                model,
                eqs.output.loc,
                "equations.output",
                format!("`{}` is not one of the coordinates", eqs.output.value),
            )
        })?;
    let mut sys = System {
        atoms: Atoms::default(),
        coords: coords.clone(),
        rows: Vec::new(),
        output,
        input_symbol: eqs.input.value.clone(),
        row_origin: Vec::new(),
        link_origin: BTreeMap::new(),
    };
    // Intern coordinates first so that their atoms have the lowest ids.
    for (k, c) in coords.iter().enumerate() {
        sys.atoms.coord(c, k, 0);
    }
    let role = roles(model, &coords, &eqs.input.value);
    let mut errors = Vec::new();
    for (i, eq) in eqs.equations.iter().enumerate() {
        let key = format!("equations.equations[{i}]");
        let origin = Origin {
            loc: eq.loc,
            key: key.clone(),
            label: format!("equation {} (`{}`)", i + 1, eq.text),
        };
        let poly = from_expr(&eq.lhs, &mut sys.atoms, &coords, &role)
            .and_then(|l| Ok((l, from_expr(&eq.rhs, &mut sys.atoms, &coords, &role)?)))
            .and_then(|(l, r)| l.sub(&r));
        let row = poly.and_then(|p| sys.row_from(&p));
        match row {
            Ok(row) => sys.rows.push(row),
            Err(e) => errors.extend(located(model, eq.loc, &key, e.to_string()).iter().cloned()),
        }
        sys.row_origin.push(origin);
    }
    if !errors.is_empty() {
        return Err(ModelErrors::new(errors));
    }
    Ok(sys)
}
