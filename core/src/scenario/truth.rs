//! The true parameter values of a scenario run: per-run numeric overrides, else the
//! scenario's `truth:` expressions, else the nominal values.

use crate::expr::Expr;
use crate::model::{Model, Scenario};
use std::collections::BTreeMap;

/// Parameter values over time.
///
/// A `truth:` expression is evaluated with `t` and the nominal values of the other parameters;
/// a numeric override replaces both the expression and the nominal value of its parameter.
#[derive(Clone, Debug)]
pub(crate) struct Truth {
    nominal: BTreeMap<String, f64>,
    expressions: BTreeMap<String, Expr>,
    fixed: BTreeMap<String, f64>,
}

impl Truth {
    /// The truth of scenario `sc` of `model`.
    pub(crate) fn new(model: &Model, sc: &Scenario) -> Truth {
        Truth {
            nominal: model
                .parameters
                .iter()
                .map(|(k, p)| (k.clone(), p.nominal()))
                .collect(),
            expressions: sc
                .truth
                .iter()
                .map(|(k, e)| (k.clone(), e.value.clone()))
                .collect(),
            fixed: BTreeMap::new(),
        }
    }

    /// This truth with the numeric `values` on top (a later value wins); every name must be a
    /// parameter, else the unknown names are returned.
    pub(crate) fn with_values(&self, values: &BTreeMap<String, f64>) -> Result<Truth, Vec<String>> {
        let unknown: Vec<String> = values
            .keys()
            .filter(|k| !self.nominal.contains_key(*k))
            .cloned()
            .collect();
        if !unknown.is_empty() {
            return Err(unknown);
        }
        let mut out = self.clone();
        out.fixed
            .extend(values.iter().map(|(k, v)| (k.clone(), *v)));
        Ok(out)
    }

    /// The parameter names, sorted.
    pub(crate) fn parameters(&self) -> impl Iterator<Item = &str> {
        self.nominal.keys().map(String::as_str)
    }

    /// `true` if parameter `name` is a function of time.
    pub(crate) fn varies(&self, name: &str) -> bool {
        !self.fixed.contains_key(name)
            && self
                .expressions
                .get(name)
                .is_some_and(|e| e.symbols().contains("t"))
    }

    /// `true` if some parameter is a function of time.
    pub(crate) fn time_varying(&self) -> bool {
        self.expressions.keys().any(|k| self.varies(k))
    }

    /// The value of parameter `name` at time `t`.
    pub(crate) fn value(&self, name: &str, t: f64) -> Option<f64> {
        if let Some(v) = self.fixed.get(name) {
            return Some(*v);
        }
        match self.expressions.get(name) {
            Some(e) => e
                .eval(&|s: &str| {
                    if s == "t" {
                        Some(t)
                    } else {
                        self.nominal.get(s).copied()
                    }
                })
                .ok(),
            None => self.nominal.get(name).copied(),
        }
    }
}
