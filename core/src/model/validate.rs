//! Semantic validation: raw YAML types to a [`Model`], collecting every error with its location,
//! key path and an explanation of what would be valid.

use super::error::ModelError;
use super::names::{is_ident, model_name_problem, symbol_name_problem};
use super::raw::*;
use super::types::*;
use crate::expr::{Expr, Interval, Math};
use std::collections::{BTreeMap, BTreeSet};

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
}

fn list(names: impl IntoIterator<Item = impl AsRef<str>>) -> String {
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

fn show(x: f64) -> String {
    if x.is_nan() {
        ".nan".to_owned()
    } else if x.is_infinite() {
        if x > 0.0 { ".inf" } else { "-.inf" }.to_owned()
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

    fn choice<T: Copy>(
        &mut self,
        v: Option<&S<String>>,
        key: &str,
        options: &[(&str, T)],
        default: T,
    ) -> Option<T> {
        let Some(v) = v else {
            return Some(default);
        };
        if let Some((_, t)) = options.iter().find(|(n, _)| *n == v.value) {
            return Some(*t);
        }
        self.err(
            loc_of(v),
            key,
            format!(
                "unknown value `{}`; expected one of {}",
                v.value,
                list(options.iter().map(|(n, _)| n))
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
                    format!("cannot parse expression `{}`: {}", text.trim(), pe.message),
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
                self.err(
                    loc,
                    key,
                    format!("unknown symbol `{s}` in `{}`; {what}", text.trim()),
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
        let name = match model_name_problem(&raw.name.value) {
            Some(p) => {
                self.err(loc_of(&raw.name), "name", p);
                None
            }
            None => Some(located(&raw.name)),
        };
        self.parameters(&raw.parameters);
        let plant = self.plant(raw, loc_of(root));
        let order = plant.as_ref().and_then(order_hint);
        let disturbance = self
            .num(
                &raw.disturbance.value.bound,
                "disturbance.bound",
                Rule::NonNegative,
            )
            .map(|bound| Disturbance { bound });
        let controller = self.controller(&raw.controller, order);
        let mut scenarios = BTreeMap::new();
        let mut scenarios_ok = true;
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
            }
            match self.scenario(k, v, &key, plant.as_ref(), order, controller.as_ref()) {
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
            scenarios,
        })
    }

    fn parameters(&mut self, raw: &RawMap<S<RawParameter>>) {
        for (k, v) in &raw.0 {
            self.param_names.insert(k.value.clone());
            let key = format!("parameters.{}", k.value);
            let named = self.symbol_name(k, &key, "parameter");
            let p = &v.value;
            let kind = match (&p.value, &p.nominal, &p.range) {
                (Some(value), None, None) => self
                    .num(value, &format!("{key}.value"), Rule::Any)
                    .map(|v| ParamKind::Known { value: v.value }),
                (None, Some(nominal), Some(range)) => self.unknown(&key, nominal, range),
                (Some(_), _, _) => {
                    self.err(
                        loc_of(v),
                        &key,
                        "give either `value` (a known parameter) or `nominal` and `range` (an \
                         unknown constant), not both",
                    );
                    None
                }
                (None, Some(_), None) => {
                    self.err(
                        loc_of(v),
                        format!("{key}.range"),
                        "an unknown parameter with a `nominal` value needs `range: [lo, hi]`",
                    );
                    None
                }
                (None, None, Some(_)) => {
                    self.err(
                        loc_of(v),
                        format!("{key}.nominal"),
                        "an unknown parameter with a `range` needs a `nominal` value inside it",
                    );
                    None
                }
                (None, None, None) => {
                    self.err(
                        loc_of(v),
                        &key,
                        "a parameter needs `value: x` (known) or `nominal: x` and `range: [lo, \
                         hi]` (unknown constant)",
                    );
                    None
                }
            };
            if let (true, Some(kind)) = (named, kind) {
                self.params.insert(
                    k.value.clone(),
                    Parameter {
                        name: located(k),
                        kind,
                        unit: p.unit.clone(),
                    },
                );
            }
        }
    }

    fn unknown(
        &mut self,
        key: &str,
        nominal: &S<f64>,
        range: &S<Vec<S<f64>>>,
    ) -> Option<ParamKind> {
        let n = self.num(nominal, &format!("{key}.nominal"), Rule::Any);
        let rkey = format!("{key}.range");
        if range.value.len() != 2 {
            self.err(
                loc_of(range),
                &rkey,
                format!(
                    "a range is `[lo, hi]` (two numbers), found {} numbers",
                    range.value.len()
                ),
            );
            return None;
        }
        let lo = self.num(&range.value[0], &format!("{rkey}[0]"), Rule::Any);
        let hi = self.num(&range.value[1], &format!("{rkey}[1]"), Rule::Any);
        let (n, lo, hi) = (n?, lo?, hi?);
        if lo.value > hi.value {
            self.err(
                loc_of(range),
                &rkey,
                format!(
                    "the range is empty: lo = {} > hi = {}; write `[lo, hi]` with lo <= hi",
                    show(lo.value),
                    show(hi.value)
                ),
            );
            return None;
        }
        if n.value < lo.value || n.value > hi.value {
            self.err(
                n.loc,
                format!("{key}.nominal"),
                format!(
                    "the nominal value {} lies outside the range [{}, {}]; it must satisfy lo <= \
                     nominal <= hi",
                    show(n.value),
                    show(lo.value),
                    show(hi.value)
                ),
            );
            return None;
        }
        Some(ParamKind::Unknown {
            nominal: n.value,
            lo: lo.value,
            hi: hi.value,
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

    fn train(&mut self, raw: &S<RawTrain>) -> Option<Train> {
        let t = &raw.value;
        let mut ok = true;
        if t.bodies.value.is_empty() {
            self.err(
                loc_of(&t.bodies),
                "train.bodies",
                "a train needs at least two bodies (the input and the output)",
            );
            ok = false;
        }
        let mut bodies = Vec::new();
        for (i, b) in t.bodies.value.iter().enumerate() {
            let key = format!("train.bodies[{i}]");
            ok &= self.symbol_name(&b.value.name, &format!("{key}.name"), "body");
            let inertia = self.param_expr(&b.value.inertia, &format!("{key}.inertia"));
            if let Some(e) = &inertia {
                self.check_sign(e, &format!("{key}.inertia"), "the inertia", true);
            }
            let damping = match &b.value.damping {
                Some(d) => {
                    let e = self.param_expr(d, &format!("{key}.damping"));
                    if let Some(e) = &e {
                        self.check_sign(e, &format!("{key}.damping"), "the damping", false);
                    }
                    ok &= e.is_some();
                    e
                }
                None => None,
            };
            match inertia {
                Some(inertia) => bodies.push(Body {
                    name: located(&b.value.name),
                    inertia,
                    damping,
                    loc: loc_of(b),
                }),
                None => ok = false,
            }
        }
        let names: Vec<String> = t
            .bodies
            .value
            .iter()
            .map(|b| b.value.name.value.clone())
            .collect();
        let exists = |n: &str| names.iter().any(|b| b == n);
        let body_list = list(&names);
        let mut couplings = Vec::new();
        let mut edges: Vec<(usize, usize)> = Vec::new();
        let mut ends_ok = true;
        for (i, c) in t.couplings.iter().enumerate() {
            let key = format!("train.couplings[{i}]");
            let mut ends = Vec::new();
            for (end, v) in [("from", &c.value.from), ("to", &c.value.to)] {
                if exists(&v.value) {
                    ends.push(names.iter().position(|b| *b == v.value));
                } else {
                    self.err(
                        loc_of(v),
                        format!("{key}.{end}"),
                        format!("no body `{}`; the bodies are {body_list}", v.value),
                    );
                    ok = false;
                    ends_ok = false;
                }
            }
            if c.value.from.value == c.value.to.value {
                self.err(
                    loc_of(&c.value.to),
                    format!("{key}.to"),
                    format!(
                        "a coupling connects two different bodies, but both ends are `{}`",
                        c.value.from.value
                    ),
                );
                ok = false;
                ends_ok = false;
            }
            if let [Some(Some(a)), Some(Some(b))] = [ends.first(), ends.get(1)] {
                edges.push((*a, *b));
            }
            match self.coupling_kind(c, &key) {
                Some(kind) => couplings.push(Coupling {
                    from: located(&c.value.from),
                    to: located(&c.value.to),
                    kind,
                    loc: loc_of(c),
                }),
                None => ok = false,
            }
        }
        let rigid = couplings
            .iter()
            .filter(|c| matches!(c.kind, CouplingKind::RigidMesh { .. }))
            .count();
        if !t.bodies.value.is_empty() && rigid >= t.bodies.value.len() {
            self.err(
                loc_of(raw),
                "train.couplings",
                format!(
                    "{rigid} rigid meshes between {} bodies leave no degree of freedom; a train \
                     needs fewer rigid meshes than bodies",
                    t.bodies.value.len()
                ),
            );
            ok = false;
        }
        for (end, v) in [("input", &t.input), ("output", &t.output)] {
            if !exists(&v.value) {
                self.err(
                    loc_of(v),
                    format!("train.{end}"),
                    format!("no body `{}`; the bodies are {body_list}", v.value),
                );
                ok = false;
            }
        }
        if t.input.value == t.output.value && exists(&t.input.value) {
            self.err(
                loc_of(&t.output),
                "train.output",
                format!(
                    "the output is the input body `{}`: there is nothing to derive; track another \
                     body",
                    t.input.value
                ),
            );
            ok = false;
        }
        let start = names.iter().position(|b| *b == t.input.value);
        if let (Some(start), true) = (start, ends_ok) {
            let mut seen = vec![false; names.len()];
            seen[start] = true;
            let mut stack = vec![start];
            while let Some(n) = stack.pop() {
                for &(a, b) in &edges {
                    for (x, y) in [(a, b), (b, a)] {
                        if x == n && !seen[y] {
                            seen[y] = true;
                            stack.push(y);
                        }
                    }
                }
            }
            let unreachable: Vec<usize> = (0..names.len()).filter(|i| !seen[*i]).collect();
            if let Some(&first) = unreachable.first() {
                self.err(
                    loc_of(&t.bodies.value[first].value.name),
                    format!("train.bodies[{first}]"),
                    format!(
                        "not connected to the input `{}` through couplings: {}; every body must \
                         be reachable from the input",
                        t.input.value,
                        list(unreachable.iter().map(|i| &names[*i]))
                    ),
                );
                ok = false;
            }
        }
        if !ok {
            return None;
        }
        Some(Train {
            bodies,
            couplings,
            input: located(&t.input),
            output: located(&t.output),
        })
    }

    fn coupling_kind(&mut self, c: &S<RawCoupling>, key: &str) -> Option<CouplingKind> {
        let r = &c.value;
        const KINDS: [&str; 3] = ["mesh", "shaft", "rigid_mesh"];
        let kind = r.kind.value.as_str();
        if !KINDS.contains(&kind) {
            self.err(
                loc_of(&r.kind),
                format!("{key}.kind"),
                format!(
                    "unknown coupling kind `{kind}`; expected one of {}",
                    list(KINDS)
                ),
            );
            return None;
        }
        let fields: [(&str, Option<Loc>); 4] = [
            ("radii", r.radii.as_ref().map(loc_of)),
            ("stiffness", r.stiffness.as_ref().map(loc_of)),
            ("damping", r.damping.as_ref().map(loc_of)),
            ("ratio", r.ratio.as_ref().map(loc_of)),
        ];
        let (allowed, describe): (&[&str], &str) = match kind {
            "mesh" => (
                &["radii", "stiffness"],
                "`radii: [r_from, r_to]` and `stiffness`",
            ),
            "shaft" => (
                &["stiffness", "damping"],
                "`stiffness` and optional `damping`",
            ),
            _ => (&["ratio"], "`ratio`"),
        };
        let mut ok = true;
        for (f, l) in fields {
            if let (Some(l), false) = (l, allowed.contains(&f)) {
                self.err(
                    l,
                    format!("{key}.{f}"),
                    format!("a `{kind}` coupling has no `{f}`; it takes {describe}"),
                );
                ok = false;
            }
        }
        let mut required = |ctx: &mut Self, f: &str, present: bool| {
            if !present {
                ctx.err(
                    loc_of(c),
                    format!("{key}.{f}"),
                    format!("a `{kind}` coupling needs `{f}`; it takes {describe}"),
                );
                ok = false;
            }
        };
        match kind {
            "mesh" => {
                required(self, "radii", r.radii.is_some());
                required(self, "stiffness", r.stiffness.is_some());
            }
            "shaft" => required(self, "stiffness", r.stiffness.is_some()),
            _ => required(self, "ratio", r.ratio.is_some()),
        }
        if !ok {
            return None;
        }
        let stiffness = |ctx: &mut Self| -> Option<LocExpr> {
            let s = r.stiffness.as_ref()?;
            let k = format!("{key}.stiffness");
            let e = ctx.param_expr(s, &k)?;
            ctx.check_sign(&e, &k, "the stiffness", true);
            Some(e)
        };
        match kind {
            "mesh" => {
                let radii = r.radii.as_ref()?;
                let rkey = format!("{key}.radii");
                if radii.value.len() != 2 {
                    self.err(
                        loc_of(radii),
                        &rkey,
                        format!(
                            "a mesh has two radii `[r_from, r_to]`, found {}",
                            radii.value.len()
                        ),
                    );
                    let _ = stiffness(self);
                    return None;
                }
                let mut rs = Vec::new();
                for (i, v) in radii.value.iter().enumerate() {
                    let k = format!("{rkey}[{i}]");
                    if let Some(e) = self.param_expr(v, &k) {
                        self.check_sign(&e, &k, "the radius", true);
                        rs.push(e);
                    }
                }
                let k = stiffness(self);
                let [a, b]: [LocExpr; 2] = rs.try_into().ok()?;
                Some(CouplingKind::Mesh {
                    radii: [a, b],
                    stiffness: k?,
                })
            }
            "shaft" => {
                let k = stiffness(self);
                let damping = match &r.damping {
                    Some(d) => {
                        let dk = format!("{key}.damping");
                        let e = self.param_expr(d, &dk)?;
                        self.check_sign(&e, &dk, "the damping", false);
                        Some(e)
                    }
                    None => None,
                };
                Some(CouplingKind::Shaft {
                    stiffness: k?,
                    damping,
                })
            }
            _ => {
                let rk = format!("{key}.ratio");
                let e = self.param_expr(r.ratio.as_ref()?, &rk)?;
                let params = &self.params;
                let iv = e.value.eval_interval(&|s: &str| {
                    params.get(s).map(|p| {
                        let (lo, hi) = p.range();
                        Interval::new(lo, hi)
                    })
                });
                if let Ok(iv) = iv
                    && iv.sign().is_none()
                {
                    self.err(
                        e.loc,
                        &rk,
                        format!(
                            "the gear ratio `{}` must not be zero, but over the parameter ranges \
                             it lies in [{}, {}]",
                            e.value,
                            show(iv.lo()),
                            show(iv.hi())
                        ),
                    );
                    return None;
                }
                Some(CouplingKind::RigidMesh { ratio: e })
            }
        }
    }

    fn equations(&mut self, e: &RawEquations) -> Option<Equations> {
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

    fn normal_form(&mut self, n: &RawNormalForm) -> Option<NormalFormSpec> {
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

    fn controller(
        &mut self,
        raw: &S<RawController>,
        order: Option<usize>,
    ) -> Option<ControllerSpec> {
        let c = &raw.value;
        let surface = self.surface(&c.surface, order);
        let sw = &c.switching.value;
        let gain = self.num(&sw.gain, "controller.switching.gain", Rule::Positive);
        let function = self.choice(
            sw.function.as_ref(),
            "controller.switching.function",
            &[
                ("sign", SwitchFunction::Sign),
                ("saturation", SwitchFunction::Saturation),
                ("tanh", SwitchFunction::Tanh),
            ],
            SwitchFunction::Sign,
        );
        let mut width_ok = true;
        let width = match &sw.width {
            Some(w) => {
                let w = self.num(w, "controller.switching.width", Rule::Positive);
                width_ok = w.is_some();
                w
            }
            None => None,
        };
        if let Some(f @ (SwitchFunction::Saturation | SwitchFunction::Tanh)) = function
            && sw.width.is_none()
        {
            let name = if f == SwitchFunction::Tanh {
                "tanh"
            } else {
                "saturation"
            };
            self.err(
                loc_of(&c.switching),
                "controller.switching.width",
                format!(
                    "`function: {name}` needs a boundary-layer `width` > 0, e.g. `width: 0.01`"
                ),
            );
            width_ok = false;
        }
        let adaptation = self.adaptation(&c.adaptation);
        let sample_time = self.num(&c.sample_time, "controller.sample_time", Rule::Positive);
        let mut limit_ok = true;
        let actuator_limit = match &c.actuator_limit {
            Some(l) => {
                let l = self.num(l, "controller.actuator_limit", Rule::Positive);
                limit_ok = l.is_some();
                l
            }
            None => None,
        };
        if !(width_ok && limit_ok) {
            return None;
        }
        Some(ControllerSpec {
            surface: surface?,
            switching: Switching {
                gain: gain?,
                function: function?,
                width,
            },
            adaptation: adaptation?,
            sample_time: sample_time?,
            actuator_limit,
            loc: loc_of(raw),
        })
    }

    fn surface(&mut self, s: &S<RawSurface>, order: Option<usize>) -> Option<Located<Surface>> {
        let key = "controller.surface";
        type Pick<'r> = (&'r str, &'r S<Vec<S<f64>>>, fn(Vec<f64>) -> Surface);
        let (which, values, make): Pick<'_> = match (&s.value.poles, &s.value.coefficients) {
            (Some(p), None) => ("poles", p, Surface::Poles),
            (None, Some(c)) => ("coefficients", c, Surface::Coefficients),
            (Some(_), Some(c)) => {
                self.err(
                    loc_of(c),
                    format!("{key}.coefficients"),
                    "give either `poles` or `coefficients`, not both",
                );
                return None;
            }
            (None, None) => {
                self.err(
                    loc_of(s),
                    key,
                    "give `poles: [...]` (n-1 real poles) or `coefficients: [a1, ..]` (n-1 \
                         numbers)",
                );
                return None;
            }
        };
        let k = format!("{key}.{which}");
        let v = self.nums(&values.value, &k, Rule::Any);
        if let Some(n) = order
            && values.value.len() + 1 != n
        {
            self.err(
                loc_of(values),
                &k,
                format!(
                    "the plant has order {n}, so the surface needs {} {which}, found {}",
                    n.saturating_sub(1),
                    values.value.len()
                ),
            );
            return None;
        }
        Some(Located {
            value: make(v?),
            loc: loc_of(s),
        })
    }

    fn adaptation(&mut self, raw: &S<RawAdaptation>) -> Option<Adaptation> {
        let a = &raw.value;
        let key = "controller.adaptation";
        let structure = self.choice(
            a.structure.as_ref(),
            &format!("{key}.structure"),
            &[
                ("lumped", Structure::Lumped),
                ("per_coefficient", Structure::PerCoefficient),
            ],
            Structure::Lumped,
        );
        let gain = self.gain(&a.gain, &format!("{key}.gain"));
        let mut ok = true;
        let gamma = match &a.gamma {
            Some(g) => {
                let g = self.num(g, &format!("{key}.gamma"), Rule::Positive);
                ok &= g.is_some();
                g
            }
            None => None,
        };
        let sigma = match &a.sigma {
            Some(g) => {
                let g = self.num(g, &format!("{key}.sigma"), Rule::NonNegative);
                ok &= g.is_some();
                g
            }
            None => None,
        };
        let mut initial = BTreeMap::new();
        for (k, v) in &a.initial.0 {
            let ikey = format!("{key}.initial.{}", k.value);
            if !is_ident(&k.value) {
                self.err(
                    loc_of(k),
                    &ikey,
                    format!(
                        "`{}` is not an estimate name; use names like `theta_g` or `theta_f2`",
                        k.value
                    ),
                );
                ok = false;
            }
            match self.num(v, &ikey, Rule::Any) {
                Some(x) => {
                    initial.insert(k.value.clone(), x);
                }
                None => ok = false,
            }
        }
        let projection = self.projection(a.projection.as_ref(), &format!("{key}.projection"));
        if !ok {
            return None;
        }
        Some(Adaptation {
            structure: structure?,
            gain: gain?,
            gamma,
            initial,
            projection: projection?,
            sigma,
        })
    }

    fn projection(&mut self, v: Option<&S<String>>, key: &str) -> Option<Projection> {
        self.choice(
            v,
            key,
            &[("auto", Projection::Auto), ("none", Projection::None)],
            Projection::Auto,
        )
    }

    fn gain(&mut self, g: &S<RawGain>, key: &str) -> Option<Located<Gain>> {
        let loc = loc_of(g);
        let value = match &g.value {
            RawGain::Scalar(x) => {
                let x = self.num(&spanned_like(g, *x), key, Rule::Positive)?;
                Gain::Scalar(x.value)
            }
            RawGain::List(rows) if rows.is_empty() => {
                self.err(
                    loc,
                    key,
                    "the gain list is empty; give a number, a list of positive numbers \
                     (diagonal) or a square matrix (list of rows)",
                );
                return None;
            }
            RawGain::List(rows) => {
                if rows
                    .iter()
                    .all(|r| matches!(r.value, RawGainRow::Number(_)))
                {
                    let mut out = Some(Vec::new());
                    for (i, r) in rows.iter().enumerate() {
                        if let RawGainRow::Number(x) = r.value {
                            let x = self.num(
                                &spanned_like(r, x),
                                &format!("{key}[{i}]"),
                                Rule::Positive,
                            );
                            match (x, out.as_mut()) {
                                (Some(x), Some(o)) => o.push(x.value),
                                _ => out = None,
                            }
                        }
                    }
                    Gain::Diagonal(out?)
                } else if rows.iter().all(|r| matches!(r.value, RawGainRow::Row(_))) {
                    let n = rows.len();
                    let mut out = Some(Vec::new());
                    for (i, r) in rows.iter().enumerate() {
                        if let RawGainRow::Row(xs) = &r.value {
                            let rk = format!("{key}[{i}]");
                            if xs.len() != n {
                                self.err(
                                    loc_of(r),
                                    &rk,
                                    format!(
                                        "a gain matrix must be square: {n} rows, but row {i} has \
                                         {} entries",
                                        xs.len()
                                    ),
                                );
                                out = None;
                                continue;
                            }
                            match (self.nums(xs, &rk, Rule::Any), out.as_mut()) {
                                (Some(row), Some(o)) => o.push(row),
                                _ => out = None,
                            }
                        }
                    }
                    Gain::Matrix(out?)
                } else {
                    self.err(
                        loc,
                        key,
                        "mixed numbers and rows; give a list of numbers (diagonal) or a list of \
                         rows (matrix)",
                    );
                    return None;
                }
            }
        };
        Some(Located { value, loc })
    }

    #[allow(clippy::too_many_arguments)]
    fn scenario(
        &mut self,
        name: &S<String>,
        raw: &S<RawScenario>,
        key: &str,
        plant: Option<&Plant>,
        order: Option<usize>,
        controller: Option<&ControllerSpec>,
    ) -> Option<Scenario> {
        let s = &raw.value;
        let mut ok = true;
        let ts = controller.map(|c| c.sample_time.value);
        let duration = self.num(&s.duration, &format!("{key}.duration"), Rule::Positive);
        if let (Some(d), Some(ts)) = (&duration, ts)
            && d.value < ts
        {
            self.err(
                d.loc,
                format!("{key}.duration"),
                format!(
                    "the duration {} is shorter than one controller sample time {}",
                    show(d.value),
                    show(ts)
                ),
            );
            ok = false;
        }
        let step = match &s.step {
            Some(st) => {
                let st = self.num(st, &format!("{key}.step"), Rule::Positive);
                if let (Some(h), Some(ts)) = (&st, ts) {
                    let k = ts / h.value;
                    if h.value > ts {
                        self.err(
                            h.loc,
                            format!("{key}.step"),
                            format!(
                                "the integration step {} exceeds the sample time {}; it must be \
                                 <= the sample time and divide it",
                                show(h.value),
                                show(ts)
                            ),
                        );
                        ok = false;
                    } else if (k - k.round()).abs() > 1e-9 * k {
                        self.err(
                            h.loc,
                            format!("{key}.step"),
                            format!(
                                "the integration step {} does not divide the sample time {}; \
                                 use the sample time divided by a whole number",
                                show(h.value),
                                show(ts)
                            ),
                        );
                        ok = false;
                    }
                }
                ok &= st.is_some();
                st
            }
            None => None,
        };
        let reference = self.reference(&s.reference, &format!("{key}.reference"));
        let plant_kind = self.choice(
            s.plant.as_ref(),
            &format!("{key}.plant"),
            &[
                ("normal_form", PlantKind::NormalForm),
                ("physical", PlantKind::Physical),
            ],
            PlantKind::NormalForm,
        );
        if let (Some(PlantKind::Physical), Some(Plant::NormalForm(_)), Some(p)) =
            (plant_kind, plant, &s.plant)
        {
            self.err(
                loc_of(p),
                format!("{key}.plant"),
                "`plant: physical` needs a `train` or `equations` description; this model gives \
                 the normal form directly, so use `plant: normal_form`",
            );
            ok = false;
        }
        let dim = match (plant_kind, plant) {
            (Some(PlantKind::Physical), Some(Plant::Train(t))) => Some(2 * t.bodies.len()),
            (Some(PlantKind::Physical), Some(Plant::Equations(e))) => Some(2 * e.coordinates.len()),
            (Some(PlantKind::NormalForm), _) => order,
            _ => None,
        };
        let initial_state = match &s.initial_state {
            Some(x0) => {
                let k = format!("{key}.initial_state");
                let v = self.nums(&x0.value, &k, Rule::Any);
                if let Some(n) = dim
                    && x0.value.len() != n
                {
                    let what = match plant_kind {
                        Some(PlantKind::Physical) => "angles then velocities of the physical plant",
                        _ => "states x1..xn of the normal form",
                    };
                    self.err(
                        loc_of(x0),
                        &k,
                        format!(
                            "the initial state needs {n} numbers ({what}), found {}",
                            x0.value.len()
                        ),
                    );
                    ok = false;
                }
                v
            }
            None => Some(vec![0.0; dim.unwrap_or(0)]),
        };
        let noise = self.noise(s.noise.as_ref(), &format!("{key}.noise"));
        let measurement_noise = self.noise(
            s.measurement_noise.as_ref(),
            &format!("{key}.measurement_noise"),
        );
        let mut truth = BTreeMap::new();
        for (k, v) in &s.truth.0 {
            let tk = format!("{key}.truth.{}", k.value);
            if !self.param_names.contains(&k.value) {
                self.err(
                    loc_of(k),
                    &tk,
                    format!(
                        "`{}` is not a declared parameter; truth overrides parameters ({})",
                        k.value,
                        list(&self.param_names)
                    ),
                );
                ok = false;
            }
            match self.time_expr(v, &tk, true) {
                Some(e) => {
                    truth.insert(k.value.clone(), e);
                }
                None => ok = false,
            }
        }
        let projection = match &s.projection {
            Some(p) => {
                let p = self.projection(Some(p), &format!("{key}.projection"));
                ok &= p.is_some();
                p
            }
            None => None,
        };
        let physical_train = match (plant_kind, plant) {
            (Some(PlantKind::Physical), Some(Plant::Train(t))) => Some(t),
            _ => None,
        };
        let needs = "is simulated only in the physical train: use it in a model with `train` and \
                     set `plant: physical`";
        let mut backlash = Vec::new();
        for (i, b) in s.backlash.iter().enumerate() {
            let bk = format!("{key}.backlash[{i}]");
            let Some(t) = physical_train else {
                // An invalid plant has its own errors; do not cascade.
                if plant.is_some() {
                    self.err(loc_of(b), &bk, format!("backlash {needs}"));
                }
                ok = false;
                continue;
            };
            let width = self.num(&b.value.width, &format!("{bk}.width"), Rule::NonNegative);
            let idx = &b.value.coupling;
            let coupling = usize::try_from(idx.value)
                .ok()
                .filter(|i| *i < t.couplings.len());
            match coupling.map(|i| &t.couplings[i].kind) {
                None => {
                    self.err(
                        loc_of(idx),
                        format!("{bk}.coupling"),
                        format!(
                            "no coupling {}; the index must be in 0..{} (train.couplings)",
                            idx.value,
                            t.couplings.len()
                        ),
                    );
                    ok = false;
                }
                Some(CouplingKind::RigidMesh { .. }) => {
                    self.err(
                        loc_of(idx),
                        format!("{bk}.coupling"),
                        format!(
                            "coupling {} is a rigid_mesh; backlash needs an elastic coupling \
                             (mesh or shaft)",
                            idx.value
                        ),
                    );
                    ok = false;
                }
                Some(_) => {}
            }
            if let (Some(c), Some(w)) = (coupling, width) {
                backlash.push(Backlash {
                    coupling: Located {
                        value: c,
                        loc: loc_of(idx),
                    },
                    width: w.value,
                });
            } else {
                ok = false;
            }
        }
        let mut coulomb = Vec::new();
        for (i, c) in s.coulomb.iter().enumerate() {
            let ck = format!("{key}.coulomb[{i}]");
            let Some(t) = physical_train else {
                if plant.is_some() {
                    self.err(loc_of(c), &ck, format!("coulomb friction {needs}"));
                }
                ok = false;
                continue;
            };
            let torque = self.num(&c.value.torque, &format!("{ck}.torque"), Rule::NonNegative);
            let body = &c.value.body;
            if !t.bodies.iter().any(|b| b.name.value == body.value) {
                self.err(
                    loc_of(body),
                    format!("{ck}.body"),
                    format!(
                        "no body `{}`; the bodies are {}",
                        body.value,
                        list(t.bodies.iter().map(|b| &b.name.value))
                    ),
                );
                ok = false;
            }
            match torque {
                Some(tq) => coulomb.push(Coulomb {
                    body: located(body),
                    torque: tq.value,
                }),
                None => ok = false,
            }
        }
        let jitter = self.noise(s.jitter.as_ref(), &format!("{key}.jitter"));
        if let (Some(Some(j)), Some(raw)) = (&jitter, &s.jitter)
            && j.bound >= 1.0
        {
            self.err(
                loc_of(raw),
                format!("{key}.jitter.bound"),
                format!(
                    "the jitter bound is a fraction of the sample time and must be below 1, not {}",
                    show(j.bound)
                ),
            );
            ok = false;
        }
        let actuator_limit = match &s.actuator_limit {
            Some(l) => {
                let v = self.num(l, &format!("{key}.actuator_limit"), Rule::Positive);
                ok &= v.is_some();
                v
            }
            None => None,
        };
        if !ok {
            return None;
        }
        Some(Scenario {
            name: located(name),
            duration: duration?,
            step,
            reference: reference?,
            initial_state: initial_state?,
            noise: noise?,
            measurement_noise: measurement_noise?,
            truth,
            plant: plant_kind?,
            projection,
            backlash,
            coulomb,
            jitter: jitter?,
            actuator_limit,
        })
    }

    /// An expression in `t` (and, when `params`, parameters: their declared values).
    fn time_expr(&mut self, v: &ExprText, key: &str, params: bool) -> Option<LocExpr> {
        let e = self.parse_expr(v, key)?;
        if e.value.has_derivative() {
            self.err(
                e.loc,
                key,
                "a time derivative (') is not allowed here; give an expression in `t`",
            );
            return None;
        }
        let names: BTreeSet<String> = if params {
            self.param_names.clone()
        } else {
            BTreeSet::new()
        };
        let what = if params {
            format!(
                "only `t` and declared parameters ({}) may appear here",
                list(&names)
            )
        } else {
            "only the time `t` may appear in a reference expression".to_owned()
        };
        self.check_symbols(
            &e.value,
            &v.value,
            e.loc,
            key,
            &|s| s == "t" || names.contains(s),
            &what,
        )
        .then_some(e)
    }

    fn reference(&mut self, r: &S<RawReference>, key: &str) -> Option<Located<Reference>> {
        let raw = &r.value;
        const KINDS: [&str; 3] = ["sine", "smooth_step", "expression"];
        let kind = raw.kind.value.as_str();
        if !KINDS.contains(&kind) {
            self.err(
                loc_of(&raw.kind),
                format!("{key}.kind"),
                format!(
                    "unknown reference kind `{kind}`; expected one of {}",
                    list(KINDS)
                ),
            );
            return None;
        }
        let fields: [(&str, Option<Loc>); 5] = [
            ("amplitude", raw.amplitude.as_ref().map(loc_of)),
            ("frequency", raw.frequency.as_ref().map(loc_of)),
            ("start", raw.start.as_ref().map(loc_of)),
            ("rise_time", raw.rise_time.as_ref().map(loc_of)),
            ("expr", raw.expr.as_ref().map(loc_of)),
        ];
        let (allowed, required, describe): (&[&str], &[&str], &str) = match kind {
            "sine" => (
                &["amplitude", "frequency"],
                &["amplitude", "frequency"],
                "`amplitude` and `frequency` (rad/s)",
            ),
            "smooth_step" => (
                &["amplitude", "start", "rise_time"],
                &["amplitude", "rise_time"],
                "`amplitude`, `rise_time` > 0 and optional `start`",
            ),
            _ => (&["expr"], &["expr"], "`expr`, an expression in `t`"),
        };
        let mut ok = true;
        for (f, l) in fields {
            match (l, allowed.contains(&f)) {
                (Some(l), false) => {
                    self.err(
                        l,
                        format!("{key}.{f}"),
                        format!("a `{kind}` reference has no `{f}`; it takes {describe}"),
                    );
                    ok = false;
                }
                (None, _) if required.contains(&f) => {
                    self.err(
                        loc_of(r),
                        format!("{key}.{f}"),
                        format!("a `{kind}` reference needs `{f}`; it takes {describe}"),
                    );
                    ok = false;
                }
                _ => {}
            }
        }
        if !ok {
            return None;
        }
        let num = |ctx: &mut Self, v: &Option<S<f64>>, f: &str, rule: Rule| {
            v.as_ref()
                .and_then(|v| ctx.num(v, &format!("{key}.{f}"), rule))
                .map(|x| x.value)
        };
        let value = match kind {
            "sine" => {
                let a = num(self, &raw.amplitude, "amplitude", Rule::Any);
                let f = num(self, &raw.frequency, "frequency", Rule::Any);
                Reference::Sine {
                    amplitude: a?,
                    frequency: f?,
                }
            }
            "smooth_step" => {
                let a = num(self, &raw.amplitude, "amplitude", Rule::Any);
                let start = match &raw.start {
                    Some(_) => num(self, &raw.start, "start", Rule::Any),
                    None => Some(0.0),
                };
                let rise = num(self, &raw.rise_time, "rise_time", Rule::Positive);
                Reference::SmoothStep {
                    amplitude: a?,
                    start: start?,
                    rise_time: rise?,
                }
            }
            _ => {
                let e = self.time_expr(raw.expr.as_ref()?, &format!("{key}.expr"), false)?;
                Reference::Expression(e.value)
            }
        };
        Some(Located {
            value,
            loc: loc_of(r),
        })
    }

    /// `None` on error; `Some(None)` when absent.
    fn noise(&mut self, n: Option<&S<RawNoise>>, key: &str) -> Option<Option<Noise>> {
        let Some(n) = n else {
            return Some(None);
        };
        let kind = self.choice(
            n.value.kind.as_ref(),
            &format!("{key}.kind"),
            &[("uniform", NoiseKind::Uniform)],
            NoiseKind::Uniform,
        );
        let bound = self.num(&n.value.bound, &format!("{key}.bound"), Rule::NonNegative);
        Some(Some(Noise {
            kind: kind?,
            bound: bound?.value,
            seed: n.value.seed,
        }))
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
/// `order`; `train`: two states per elastically connected body, 2 * (bodies - rigid meshes);
/// `equations`: unknown until derivation.
pub fn order_hint(plant: &Plant) -> Option<usize> {
    match plant {
        Plant::NormalForm(n) => Some(n.order.value),
        Plant::Train(t) => {
            let rigid = t
                .couplings
                .iter()
                .filter(|c| matches!(c.kind, CouplingKind::RigidMesh { .. }))
                .count();
            Some(2 * t.bodies.len().saturating_sub(rigid))
        }
        Plant::Equations(_) => None,
    }
}
