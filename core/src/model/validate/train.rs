//! `train:`: bodies, couplings, input and output.

use super::{Ctx, Rule, keyword_list, list, loc_of, located, show};
use crate::expr::Interval;
use crate::model::raw::*;
use crate::model::types::*;

/// The first coupling (by index) that closes a cycle through three or more bodies, and the
/// cycle as bodies from its `from` end back to it. Couplings between the same two bodies are
/// parallel, not a cycle.
fn first_cycle(edges: &[(usize, usize)]) -> Option<(usize, Vec<usize>)> {
    let mut seen: Vec<(usize, usize)> = Vec::new();
    for (i, &(a, b)) in edges.iter().enumerate() {
        if seen
            .iter()
            .any(|&(x, y)| (x, y) == (a, b) || (x, y) == (b, a))
        {
            continue;
        }
        if let Some(path) = path_between(&seen, b, a) {
            let mut cycle = vec![a];
            cycle.extend(path);
            return Some((i, cycle));
        }
        seen.push((a, b));
    }
    None
}

/// The bodies from `from` to `to` along `edges` (a forest), both ends included.
fn path_between(edges: &[(usize, usize)], from: usize, to: usize) -> Option<Vec<usize>> {
    let mut parent: std::collections::BTreeMap<usize, usize> = [(from, from)].into();
    let mut queue = std::collections::VecDeque::from([from]);
    while let Some(n) = queue.pop_front() {
        if n == to {
            let mut path = vec![to];
            let mut at = to;
            while at != from {
                at = parent[&at];
                path.push(at);
            }
            path.reverse();
            return Some(path);
        }
        for &(x, y) in edges {
            for (p, q) in [(x, y), (y, x)] {
                if p == n && !parent.contains_key(&q) {
                    parent.insert(q, n);
                    queue.push_back(q);
                }
            }
        }
    }
    None
}

impl Ctx<'_> {
    pub(super) fn train(&mut self, raw: &S<RawTrain>) -> Option<Train> {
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
            let motion = match &b.value.motion {
                None => Motion::Rotary,
                Some(m) => match m.value.as_str() {
                    "rotary" => Motion::Rotary,
                    "linear" => Motion::Linear,
                    other => {
                        self.err(
                            loc_of(m),
                            format!("{key}.motion"),
                            format!(
                                "unknown motion `{other}`; expected `rotary` (the default: rad, \
                                 N m) or `linear` (a body that moves along a line: m, N)"
                            ),
                        );
                        ok = false;
                        Motion::Rotary
                    }
                },
            };
            match inertia {
                Some(inertia) => bodies.push(Body {
                    name: located(&b.value.name),
                    inertia,
                    damping,
                    motion,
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
            let backlash = match &c.value.backlash {
                Some(b) => {
                    let v = self.num(b, &format!("{key}.backlash"), Rule::Positive);
                    if v.is_none() {
                        ok = false;
                    }
                    v
                }
                None => None,
            };
            match self.coupling_kind(c, &key) {
                Some(CouplingKind::RigidMesh { .. }) if backlash.is_some() => {
                    self.err(
                        c.value.backlash.as_ref().map_or(loc_of(c), loc_of),
                        format!("{key}.backlash"),
                        "a `rigid_mesh` has no stiffness for a gap to take away; declare the \
                         mesh `kind: mesh` with its tooth stiffness, or leave `backlash` out",
                    );
                    ok = false;
                }
                Some(kind) => couplings.push(Coupling {
                    from: located(&c.value.from),
                    to: located(&c.value.to),
                    kind,
                    backlash,
                    loc: loc_of(c),
                }),
                None => ok = false,
            }
        }
        let rigid = couplings
            .iter()
            .filter(|c| c.kind.kind() == CouplingKeyword::RigidMesh)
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
        if ends_ok && let Some((i, cycle)) = first_cycle(&edges) {
            let path: Vec<&str> = cycle.iter().map(|b| names[*b].as_str()).collect();
            self.err(
                loc_of(&t.couplings[i]),
                format!("train.couplings[{i}]"),
                format!(
                    "the couplings form a cycle: {}; a train is a chain with the input at one \
                     end, so remove one of the couplings of the cycle",
                    path.join(" -> ")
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
        let Some(which) = CouplingKeyword::from_keyword(&r.kind.value) else {
            self.err(
                loc_of(&r.kind),
                format!("{key}.kind"),
                format!(
                    "unknown coupling kind `{}`; expected one of {}",
                    r.kind.value,
                    keyword_list::<CouplingKeyword>()
                ),
            );
            return None;
        };
        let kind = which.keyword();
        let fields: [(&str, Option<Loc>); 4] = [
            ("radii", r.radii.as_ref().map(loc_of)),
            ("stiffness", r.stiffness.as_ref().map(loc_of)),
            ("damping", r.damping.as_ref().map(loc_of)),
            ("ratio", r.ratio.as_ref().map(loc_of)),
        ];
        let (allowed, describe): (&[&str], &str) = match which {
            CouplingKeyword::Mesh => (
                &["radii", "stiffness"],
                "`radii: [r_from, r_to]` and `stiffness`",
            ),
            CouplingKeyword::Shaft => (
                &["stiffness", "damping", "ratio"],
                "`stiffness`, optional `damping` and optional `ratio` (a gear stage before the shaft)",
            ),
            CouplingKeyword::RigidMesh => (&["ratio"], "`ratio`"),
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
        match which {
            CouplingKeyword::Mesh => {
                required(self, "radii", r.radii.is_some());
                required(self, "stiffness", r.stiffness.is_some());
            }
            CouplingKeyword::Shaft => required(self, "stiffness", r.stiffness.is_some()),
            CouplingKeyword::RigidMesh => required(self, "ratio", r.ratio.is_some()),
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
        match which {
            CouplingKeyword::Mesh => {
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
            CouplingKeyword::Shaft => {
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
                let ratio = match &r.ratio {
                    Some(raw) => Some(self.ratio(raw, key)?),
                    None => None,
                };
                Some(CouplingKind::Shaft {
                    ratio,
                    stiffness: k?,
                    damping,
                })
            }
            CouplingKeyword::RigidMesh => Some(CouplingKind::RigidMesh {
                ratio: self.ratio(r.ratio.as_ref()?, key)?,
            }),
        }
    }

    /// A coupling's `ratio`: an expression of the parameters that is not zero anywhere in the
    /// box.
    fn ratio(&mut self, raw: &ExprText, key: &str) -> Option<LocExpr> {
        let rk = format!("{key}.ratio");
        let e = self.param_expr(raw, &rk)?;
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
        Some(e)
    }
}
