//! Semantic validation: raw YAML types to a [`Model`], collecting every error with its location,
//! key path and an explanation of what would be valid.
//!
//! This module holds the validation context [`Ctx`], the helpers every section shares (numbers,
//! keyword choices, names, expressions, signs) and the top level (the model and its plant);
//! each section of the file has its own module: `parameters`, `train`, `equations` (with
//! `normal_form`), `controller` and `scenarios` (with references and noise).

use super::error::ModelError;
use super::keywords::KeywordSet;
use super::names::{is_ident, length_problem, prefix_problem, symbol_name_problem};
use super::raw::*;
use super::types::*;
use crate::expr::{Expr, Interval};
use std::collections::{BTreeMap, BTreeSet};

mod controller;
mod equations;
mod parameters;
mod scenarios;
mod train;

/// The location of a spanned node.
pub(crate) fn loc_of<T>(s: &S<T>) -> Loc {
    Loc {
        line: u32::try_from(s.referenced.line()).unwrap_or(u32::MAX),
        column: u32::try_from(s.referenced.column()).unwrap_or(u32::MAX),
    }
}

fn located<T: Clone>(s: &S<T>) -> Located<T> {
    Located {
        value: s.value.clone(),
        loc: loc_of(s),
    }
}

/// Which numbers a field accepts (non-finite numbers are never accepted).
#[derive(Clone, Copy)]
enum Rule {
    Any,
    Positive,
    NonNegative,
}

/// A name declared at a place, for duplicate and case-clash checks.
struct Declared {
    name: String,
    kind: &'static str,
    loc: Loc,
}

/// Validation state: the file, its text (to tell quoted scalars), and the errors so far.
pub(crate) struct Ctx<'a> {
    file: &'a str,
    text: &'a str,
    errors: Vec<ModelError>,
    declared: Vec<Declared>,
    params: BTreeMap<String, Parameter>,
    /// Every name under `parameters:`, valid or not (so that a bad parameter does not also
    /// make every expression using it fail).
    param_names: BTreeSet<String>,
    /// Whether the model declares `sensors:` (scenario keys about them need it).
    has_sensors: bool,
}

pub(crate) fn list(names: impl IntoIterator<Item = impl AsRef<str>>) -> String {
    let v: Vec<String> = names
        .into_iter()
        .map(|n| format!("`{}`", n.as_ref()))
        .collect();
    if v.is_empty() {
        "none".to_owned()
    } else {
        v.join(", ")
    }
}

/// The keywords of a keyword table, for messages: `` `a`, `b` ``.
fn keyword_list<T: KeywordSet>() -> String {
    list(T::ALL.iter().map(|k| k.keyword()))
}

/// A number for messages, as it could be written in the file.
fn show(x: f64) -> String {
    if x.is_nan() {
        ".nan".to_owned()
    } else if x.is_infinite() {
        if x > 0.0 { ".inf" } else { "-.inf" }.to_owned()
    } else if x != 0.0 && !(1e-6..1e15).contains(&x.abs()) {
        // `{}` would print every digit of 1e200 or 1e-300.
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

impl<'a> Ctx<'a> {
    pub(crate) fn new(file: &'a str, text: &'a str) -> Self {
        Ctx {
            file,
            text,
            errors: Vec::new(),
            declared: Vec::new(),
            params: BTreeMap::new(),
            param_names: BTreeSet::new(),
            has_sensors: false,
        }
    }

    /// The errors found, in file order.
    pub(crate) fn into_errors(mut self) -> Vec<ModelError> {
        self.errors.sort_by_key(|e| e.loc);
        self.errors
    }

    fn err(&mut self, loc: Loc, key: impl Into<String>, message: impl Into<String>) {
        self.errors
            .push(ModelError::new(self.file, loc, key, message));
    }

    // ----- numbers -----

    fn num(&mut self, v: &S<f64>, key: &str, rule: Rule) -> Option<Located<f64>> {
        let x = v.value;
        let loc = loc_of(v);
        if !x.is_finite() {
            self.err(
                loc,
                key,
                format!("`{}` is not a finite number; give a finite number", show(x)),
            );
            return None;
        }
        let bad = match rule {
            Rule::Any => None,
            Rule::Positive => (x <= 0.0).then_some("must be > 0"),
            Rule::NonNegative => (x < 0.0).then_some("must be >= 0"),
        };
        if let Some(what) = bad {
            self.err(loc, key, format!("{what}, found {}", show(x)));
            return None;
        }
        Some(Located { value: x, loc })
    }

    fn nums(&mut self, v: &[S<f64>], key: &str, rule: Rule) -> Option<Vec<f64>> {
        let mut out = Some(Vec::with_capacity(v.len()));
        for (i, x) in v.iter().enumerate() {
            match self.num(x, &format!("{key}[{i}]"), rule) {
                Some(x) => {
                    if let Some(o) = out.as_mut() {
                        o.push(x.value);
                    }
                }
                None => out = None,
            }
        }
        out
    }

    /// An optional keyword field: `default` when absent, the value of its keyword table
    /// otherwise (an unknown keyword is reported with the table's keywords).
    fn choice<T: KeywordSet>(&mut self, v: Option<&S<String>>, key: &str, default: T) -> Option<T> {
        let Some(v) = v else {
            return Some(default);
        };
        if let Some(t) = T::from_keyword(&v.value) {
            return Some(t);
        }
        self.err(
            loc_of(v),
            key,
            format!(
                "unknown value `{}`; expected one of {}",
                v.value,
                keyword_list::<T>()
            ),
        );
        None
    }

    // ----- names -----

    /// Records a parameter, body, coordinate or input name; reports exact duplicates and names
    /// that differ only in case.
    fn declare(&mut self, name: &S<String>, key: &str, kind: &'static str) -> bool {
        let loc = loc_of(name);
        let lower = name.value.to_ascii_lowercase();
        if let Some(d) = self
            .declared
            .iter()
            .find(|d| d.name.to_ascii_lowercase() == lower)
        {
            let msg = if d.name == name.value {
                format!(
                    "`{}` is already declared as a {} (line {}); names must be unique",
                    name.value, d.kind, d.loc.line
                )
            } else {
                format!(
                    "`{}` differs from the {} `{}` (line {}) only in case; names must differ \
                     ignoring case",
                    name.value, d.kind, d.name, d.loc.line
                )
            };
            self.err(loc, key, msg);
            return false;
        }
        self.declared.push(Declared {
            name: name.value.clone(),
            kind,
            loc,
        });
        true
    }

    fn symbol_name(&mut self, name: &S<String>, key: &str, kind: &'static str) -> bool {
        if let Some(p) = symbol_name_problem(&name.value) {
            self.err(loc_of(name), key, p);
            return false;
        }
        self.declare(name, key, kind)
    }

    // ----- expressions -----

    /// Parses an expression field; parse errors point into the expression text.
    ///
    /// The error column is the YAML value's column plus the column inside the expression minus
    /// one; for a quoted scalar (`"..."` or `'...'`, told from the file text) one more for the
    /// quote. `offset` is the number of characters of the value before `text` (used for the
    /// right-hand side of an equation). Escapes and multi-line scalars are not accounted for.
    fn parse_at(&mut self, text: &str, v: &ExprText, offset: usize, key: &str) -> Option<Expr> {
        let loc = loc_of(v);
        let t = text.trim();
        if matches!(
            t,
            ".nan"
                | ".NaN"
                | ".NAN"
                | ".inf"
                | ".Inf"
                | ".INF"
                | "-.inf"
                | "-.Inf"
                | "-.INF"
                | "+.inf"
        ) {
            self.err(
                loc,
                key,
                format!("`{t}` is not a finite number; give a finite number or an expression"),
            );
            return None;
        }
        match Expr::parse(text) {
            Ok(e) => Some(e),
            Err(pe) => {
                let quoted = v
                    .referenced
                    .span()
                    .byte_offset()
                    .and_then(|b| usize::try_from(b).ok())
                    .and_then(|b| self.text.get(b..))
                    .is_some_and(|rest| rest.starts_with(['"', '\'']));
                let extra = u32::try_from(offset + pe.column.saturating_sub(1))
                    .unwrap_or(u32::MAX)
                    .saturating_add(u32::from(quoted));
                let at = Loc {
                    line: loc.line,
                    column: loc.column.saturating_add(extra),
                };
                self.err(
                    at,
                    key,
                    format!(
                        "cannot parse expression `{}`: {}",
                        excerpt(text.trim()),
                        pe.message
                    ),
                );
                None
            }
        }
    }

    fn parse_expr(&mut self, v: &ExprText, key: &str) -> Option<LocExpr> {
        let e = self.parse_at(&v.value, v, 0, key)?;
        Some(Located {
            value: e,
            loc: loc_of(v),
        })
    }

    /// Reports symbols of `e` not in `allowed`.
    fn check_symbols(
        &mut self,
        e: &Expr,
        text: &str,
        loc: Loc,
        key: &str,
        allowed: &dyn Fn(&str) -> bool,
        what: &str,
    ) -> bool {
        let mut ok = true;
        for s in e.symbols() {
            if !allowed(&s) {
                // A constant written by its name: the language has none, and its long decimal
                // as a literal can overflow the exact arithmetic; a known parameter does not.
                let constant = match s.as_str() {
                    "pi" => format!(
                        "; the expressions have no named constants: declare \
                         `pi: {{ value: {} }}` under `parameters`",
                        std::f64::consts::PI
                    ),
                    _ => String::new(),
                };
                self.err(
                    loc,
                    key,
                    format!(
                        "unknown symbol `{s}` in `{}`; {what}{constant}",
                        text.trim()
                    ),
                );
                ok = false;
            }
        }
        ok
    }

    fn param_symbols_msg(&self) -> String {
        format!(
            "only declared parameters may appear here ({})",
            list(&self.param_names)
        )
    }

    /// An expression over parameters only (no time derivatives).
    fn param_expr(&mut self, v: &ExprText, key: &str) -> Option<LocExpr> {
        let e = self.parse_expr(v, key)?;
        if e.value.has_derivative() {
            self.err(
                e.loc,
                key,
                "a time derivative (') is only allowed in `equations`; give an expression of \
                 parameters",
            );
            return None;
        }
        let params = self.param_names.clone();
        let msg = self.param_symbols_msg();
        self.check_symbols(
            &e.value,
            &v.value,
            e.loc,
            key,
            &|s| params.contains(s),
            &msg,
        )
        .then_some(e)
    }

    /// Checks that a parameter expression is positive (or non-negative) at the nominal values
    /// and over the whole box of parameter ranges.
    fn check_sign(&mut self, e: &LocExpr, key: &str, what: &str, strict: bool) {
        let params = &self.params;
        let nominal = e
            .value
            .eval(&|s: &str| params.get(s).map(Parameter::nominal));
        let iv = e.value.eval_interval(&|s: &str| {
            params.get(s).map(|p| {
                let (lo, hi) = p.range();
                Interval::new(lo, hi)
            })
        });
        let (Ok(nominal), Ok(iv)) = (nominal, iv) else {
            return;
        };
        let rel = if strict { "> 0" } else { ">= 0" };
        let bad = |x: f64| if strict { x <= 0.0 } else { x < 0.0 };
        if !nominal.is_finite() {
            self.err(
                e.loc,
                key,
                format!(
                    "{what} `{}` is not defined at the nominal parameter values (it evaluates to \
                     {}); it must be a finite number {rel}",
                    e.value,
                    show(nominal)
                ),
            );
        } else if bad(nominal) {
            self.err(
                e.loc,
                key,
                format!(
                    "{what} `{}` must be {rel}, but it is {} at the nominal parameter values",
                    e.value,
                    show(nominal)
                ),
            );
        } else if iv.lo().is_nan() || iv.hi().is_nan() || bad(iv.lo()) {
            self.err(
                e.loc,
                key,
                format!(
                    "{what} `{}` must be {rel} for every parameter value in the ranges, but over \
                     the ranges it lies in [{}, {}]; narrow the ranges",
                    e.value,
                    show(iv.lo()),
                    show(iv.hi())
                ),
            );
        }
    }

    // ----- the model -----

    /// Validates a parsed file. `None` when there were errors (they are in `self`).
    pub(crate) fn model(&mut self, root: &S<RawModel>) -> Option<Model> {
        let raw = &root.value;
        let name = match prefix_problem(&raw.name.value) {
            Some(p) => {
                self.err(loc_of(&raw.name), "name", p);
                None
            }
            None => Some(located(&raw.name)),
        };
        self.parameters(&raw.parameters);
        let plant = self.plant(raw, loc_of(root));
        let order = plant.as_ref().and_then(order_hint);
        let disturbance = match &raw.disturbance {
            Some(d) => self.disturbance(d, plant.as_ref()).map(Some),
            None => Some(None),
        };
        let controller = match &raw.controller {
            Some(c) => self.controller(c, order).map(Some),
            None => Some(None),
        };
        let sensors = match &raw.sensors {
            Some(s) => self.sensors(s, plant.as_ref()),
            None => Some(Vec::new()),
        };
        // Scenarios run the designed controller: name every missing section at once.
        let missing = missing_sections(raw.disturbance.is_some(), raw.controller.is_some());
        if let (Some(first), false) = (raw.scenarios.0.first().map(|(k, _)| k), missing.is_empty())
        {
            self.err(
                loc_of(first),
                format!("scenarios.{}", first.value),
                format!(
                    "scenarios run the designed controller, and the model has no {}; add {} \
                     or remove `scenarios` (a plant-only model derives without them)",
                    missing.join(" and no "),
                    if missing.len() == 1 { "it" } else { "them" }
                ),
            );
        }
        let spec = controller.as_ref().and_then(|c| c.as_ref());
        let mut scenarios = BTreeMap::new();
        let mut scenarios_ok = true;
        self.has_sensors = raw.sensors.is_some();
        for (k, v) in &raw.scenarios.0 {
            let key = format!("scenarios.{}", k.value);
            if !is_ident(&k.value) {
                self.err(
                    loc_of(k),
                    &key,
                    format!(
                        "`{}` is not a valid scenario name; use letters, digits and `_`, \
                         starting with a letter",
                        k.value
                    ),
                );
                scenarios_ok = false;
            } else if let Some(p) = length_problem(&k.value) {
                // A scenario name becomes file names (`run` writes `<name>.csv`).
                self.err(loc_of(k), &key, p);
                scenarios_ok = false;
            }
            match self.scenario(k, v, &key, plant.as_ref(), order, spec) {
                Some(s) => {
                    scenarios.insert(k.value.clone(), s);
                }
                None => scenarios_ok = false,
            }
        }
        if !self.errors.is_empty() || !scenarios_ok {
            return None;
        }
        Some(Model {
            file: self.file.to_owned(),
            name: name?,
            description: raw.description.value.clone(),
            parameters: self.params.clone(),
            plant: plant?,
            disturbance: disturbance?,
            controller: controller?,
            sensors: sensors?,
            scenarios,
        })
    }

    fn plant(&mut self, raw: &RawModel, root: Loc) -> Option<Plant> {
        let given: Vec<(&str, Loc)> = [
            ("train", raw.train.as_ref().map(loc_of)),
            ("equations", raw.equations.as_ref().map(loc_of)),
            ("normal_form", raw.normal_form.as_ref().map(loc_of)),
        ]
        .into_iter()
        .filter_map(|(k, l)| l.map(|l| (k, l)))
        .collect();
        let mut given = given;
        given.sort_by_key(|(_, l)| *l);
        match given.as_slice() {
            [] => {
                self.err(
                    root,
                    "",
                    "the model has no plant; give exactly one of `train`, `equations` or \
                     `normal_form`",
                );
                return None;
            }
            [_] => {}
            [(first, _), rest @ ..] => {
                for (k, l) in rest {
                    self.err(
                        *l,
                        *k,
                        format!(
                            "`{k}` given together with `{first}`; give exactly one of `train`, \
                             `equations` or `normal_form`"
                        ),
                    );
                }
                return None;
            }
        }
        if let Some(t) = &raw.train {
            return self.train(t).map(Plant::Train);
        }
        if let Some(e) = &raw.equations {
            return self.equations(&e.value).map(Plant::Equations);
        }
        if let Some(n) = &raw.normal_form {
            return self.normal_form(&n.value).map(Plant::NormalForm);
        }
        None
    }
}

/// A number at the location of another spanned node.
fn spanned_like<T>(s: &S<T>, x: f64) -> S<f64> {
    S {
        value: x,
        referenced: s.referenced,
        defined: s.defined,
    }
}

/// The order n of the normal form when the model tells it before derivation: `normal_form`:
/// `order`; `train`: two states per independent coordinate
/// ([`Train::physical_state_dimension`]); `equations`: unknown until derivation.
pub fn order_hint(plant: &Plant) -> Option<usize> {
    match plant {
        Plant::NormalForm(n) => Some(n.order.value),
        Plant::Train(t) => Some(t.physical_state_dimension()),
        Plant::Equations(_) => None,
    }
}
/// The sections a design needs that a model lacks (`disturbance`, `controller`), as
/// backticked names.
fn missing_sections(disturbance: bool, controller: bool) -> Vec<&'static str> {
    let mut v = Vec::new();
    if !disturbance {
        v.push("`disturbance`");
    }
    if !controller {
        v.push("`controller`");
    }
    v
}

/// At most 60 characters of user text for a message: longer text is cut with `...` (the
/// location already points into the file).
pub(crate) fn excerpt(text: &str) -> std::borrow::Cow<'_, str> {
    const SHOWN: usize = 60;
    match text.char_indices().nth(SHOWN) {
        Some((cut, _)) => format!("{}...", &text[..cut]).into(),
        None => text.into(),
    }
}
