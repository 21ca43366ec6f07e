//! `equations:` (equations of motion as text) and `normal_form:` (the normal form given
//! directly).

use super::{Ctx, list, loc_of, located};
use crate::expr::{Expr, Math};
use crate::model::names::symbol_name_problem;
use crate::model::raw::*;
use crate::model::types::*;
use std::collections::BTreeSet;

impl Ctx<'_> {
    pub(super) fn equations(&mut self, e: &RawEquations) -> Option<Equations> {
        let mut ok = true;
        if e.coordinates.value.is_empty() {
            self.err(
                loc_of(&e.coordinates),
                "equations.coordinates",
                "give at least one coordinate, e.g. `[phi1, phi2]`",
            );
            ok = false;
        }
        for (i, c) in e.coordinates.value.iter().enumerate() {
            ok &= self.symbol_name(c, &format!("equations.coordinates[{i}]"), "coordinate");
        }
        let coords: BTreeSet<String> = e
            .coordinates
            .value
            .iter()
            .map(|c| c.value.clone())
            .collect();
        // The input symbol may be `u` (the usual name) but follows the other rules.
        let input_problem = if e.input.value == "u" {
            None
        } else {
            symbol_name_problem(&e.input.value)
        };
        match input_problem {
            Some(p) => {
                self.err(loc_of(&e.input), "equations.input", p);
                ok = false;
            }
            None => ok &= self.declare(&e.input, "equations.input", "input symbol"),
        }
        if !coords.contains(&e.output.value) {
            self.err(
                loc_of(&e.output),
                "equations.output",
                format!(
                    "the output `{}` is not a coordinate; expected one of {}",
                    e.output.value,
                    list(&coords)
                ),
            );
            ok = false;
        }
        let n_eq = e.equations.value.len();
        if n_eq != coords.len() && !coords.is_empty() {
            self.err(
                loc_of(&e.equations),
                "equations.equations",
                format!(
                    "{} coordinates need {} equations (one per coordinate), found {n_eq}",
                    e.coordinates.value.len(),
                    e.coordinates.value.len()
                ),
            );
            ok = false;
        }
        let params = self.param_names.clone();
        let input = e.input.value.clone();
        let allowed = |s: &str| params.contains(s) || coords.contains(s) || s == input;
        let what = format!(
            "an equation may use parameters ({}), coordinates ({}) and the input `{}`",
            list(&params),
            list(&coords),
            e.input.value
        );
        let mut equations = Vec::new();
        let mut input_used = false;
        for (i, v) in e.equations.value.iter().enumerate() {
            let key = format!("equations.equations[{i}]");
            let text = v.value.as_str();
            let n = text.matches('=').count();
            if n != 1 {
                self.err(
                    loc_of(v),
                    &key,
                    format!(
                        "an equation needs exactly one `=` (found {n}); write `lhs = rhs`, e.g. \
                         `J1*phi1'' + b1*phi1' = u`"
                    ),
                );
                ok = false;
                continue;
            }
            let Some((l, r)) = text.split_once('=') else {
                continue;
            };
            let lhs = self.parse_at(l, v, 0, &key);
            let rhs = self.parse_at(r, v, l.chars().count() + 1, &key);
            let (Some(lhs), Some(rhs)) = (lhs, rhs) else {
                ok = false;
                continue;
            };
            let loc = loc_of(v);
            for side in [&lhs, &rhs] {
                ok &= self.check_symbols(side, text, loc, &key, &allowed, &what);
                ok &= self.check_derivatives(side, &coords, loc, &key);
                input_used |= side.symbols().contains(&e.input.value);
            }
            equations.push(Equation {
                lhs,
                rhs,
                text: text.to_owned(),
                loc,
            });
        }
        if ok && !input_used {
            self.err(
                loc_of(&e.input),
                "equations.input",
                format!(
                    "the input `{}` appears in no equation; the input torque must act on a \
                     coordinate",
                    e.input.value
                ),
            );
            ok = false;
        }
        if !ok {
            return None;
        }
        Some(Equations {
            coordinates: e.coordinates.value.iter().map(located).collect(),
            input: located(&e.input),
            output: located(&e.output),
            equations,
        })
    }

    /// Time derivatives are allowed on coordinates only (`phi1''`, not `(J1*phi1)'`).
    fn check_derivatives(
        &mut self,
        e: &Expr,
        coords: &BTreeSet<String>,
        loc: Loc,
        key: &str,
    ) -> bool {
        for node in e.rec().as_ref() {
            if let Math::Dt([a]) = node {
                let ok = match e.node(*a) {
                    Math::Dt(_) => true,
                    Math::Symbol(s) => coords.contains(s.as_str()),
                    _ => false,
                };
                if !ok {
                    self.err(
                        loc,
                        key,
                        format!(
                            "a time derivative (') is only allowed on a coordinate ({}), found \
                             `({})'`",
                            list(coords),
                            e.subexpr(*a)
                        ),
                    );
                    return false;
                }
            }
        }
        true
    }

    pub(super) fn normal_form(&mut self, n: &RawNormalForm) -> Option<NormalFormSpec> {
        let mut ok = true;
        let order = match usize::try_from(n.order.value) {
            Ok(o) if o >= 1 => Some(Located {
                value: o,
                loc: loc_of(&n.order),
            }),
            _ => {
                self.err(
                    loc_of(&n.order),
                    "normal_form.order",
                    format!("the order must be at least 1, found {}", n.order.value),
                );
                None
            }
        };
        if let Some(o) = &order
            && n.theta_f.value.len() != o.value
        {
            self.err(
                loc_of(&n.theta_f),
                "normal_form.theta_f",
                format!(
                    "theta_f needs exactly `order` = {} expressions (the coefficients of x1..x{}), \
                     found {}",
                    o.value,
                    o.value,
                    n.theta_f.value.len()
                ),
            );
            ok = false;
        }
        let mut theta_f = Vec::new();
        for (i, v) in n.theta_f.value.iter().enumerate() {
            match self.param_expr(v, &format!("normal_form.theta_f[{i}]")) {
                Some(e) => theta_f.push(e),
                None => ok = false,
            }
        }
        let theta_g = self.param_expr(&n.theta_g, "normal_form.theta_g");
        if !ok {
            return None;
        }
        Some(NormalFormSpec {
            order: order?,
            theta_f,
            theta_g: theta_g?,
        })
    }
}
