//! `scenarios:`: simulation set-ups, their references and noise.

use super::{Ctx, Rule, keyword_list, list, loc_of, located, show};
use crate::model::raw::*;
use crate::model::types::*;
use crate::sim::MAX_STEPS;
use std::collections::{BTreeMap, BTreeSet};

impl Ctx<'_> {
    /// The coupling `idx` names in `t` (`key` the scenario's entry), with the error where
    /// there is none.
    fn coupling_index(&mut self, idx: &S<i64>, key: &str, t: &Train) -> Option<usize> {
        let c = usize::try_from(idx.value)
            .ok()
            .filter(|i| *i < t.couplings.len());
        if c.is_none() {
            self.err(
                loc_of(idx),
                format!("{key}.coupling"),
                format!(
                    "no coupling {}; the index must be in 0..{} (train.couplings)",
                    idx.value,
                    t.couplings.len()
                ),
            );
        }
        c
    }

    #[allow(clippy::too_many_arguments)]
    pub(super) fn scenario(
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
        if let (Some(d), Some(ts)) = (&duration, ts) {
            let samples = (d.value / ts).round().max(1.0);
            let substeps = step
                .as_ref()
                .map_or(1.0, |h| (ts / h.value).round().max(1.0));
            let steps = samples * substeps;
            if steps > MAX_STEPS {
                let (loc, which) = match &step {
                    Some(h) if substeps > 1.0 => (h.loc, "step"),
                    _ => (d.loc, "duration"),
                };
                self.err(
                    loc,
                    format!("{key}.{which}"),
                    format!(
                        "the run would take {steps:.3e} integration steps ({samples:.0} \
                         samples of {substeps:.0} steps), more than the {MAX_STEPS:e} a scenario \
                         may take; use a longer step or a shorter duration"
                    ),
                );
                ok = false;
            }
        }
        let reference = self.reference(&s.reference, &format!("{key}.reference"));
        let plant_kind = self.choice(
            s.plant.as_ref(),
            &format!("{key}.plant"),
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
        let dim = match plant_kind {
            // Each compliance makes a rigid mesh's far side a coordinate of its own.
            Some(PlantKind::Physical) => plant
                .and_then(Plant::physical_state_dimension)
                .map(|d| d + 2 * s.compliance.len()),
            Some(PlantKind::NormalForm) => order,
            None => None,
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
                        Some(PlantKind::NormalForm) | None => "states x1..xn of the normal form",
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
            (
                Some(PlantKind::Physical),
                Some(Plant::Equations(_) | Plant::NormalForm(_)) | None,
            )
            | (Some(PlantKind::NormalForm) | None, _) => None,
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
            let coupling = self.coupling_index(idx, &bk, t);
            match coupling.map(|i| t.couplings[i].kind.kind()) {
                None => ok = false,
                Some(k) if k.is_rigid() => {
                    self.err(
                        loc_of(idx),
                        format!("{bk}.coupling"),
                        format!(
                            "coupling {} is a {}; backlash needs an elastic coupling ({})",
                            idx.value,
                            k.keyword(),
                            CouplingKeyword::ALL
                                .iter()
                                .filter(|k| !k.is_rigid())
                                .map(|k| k.keyword())
                                .collect::<Vec<_>>()
                                .join(" or ")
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
        let mut compliance = Vec::new();
        for (i, c) in s.compliance.iter().enumerate() {
            let ck = format!("{key}.compliance[{i}]");
            let Some(t) = physical_train else {
                if plant.is_some() {
                    self.err(loc_of(c), &ck, format!("compliance {needs}"));
                }
                ok = false;
                continue;
            };
            let stiffness = self.num(
                &c.value.stiffness,
                &format!("{ck}.stiffness"),
                Rule::Positive,
            );
            let idx = &c.value.coupling;
            let coupling = self.coupling_index(idx, &ck, t);
            match coupling.map(|i| t.couplings[i].kind.kind()) {
                None => ok = false,
                Some(k) if !k.is_rigid() => {
                    self.err(
                        loc_of(idx),
                        format!("{ck}.coupling"),
                        format!(
                            "coupling {} is a {}, elastic in the model already; compliance makes \
                             a `rigid_mesh` the design takes as rigid elastic in the simulation",
                            idx.value,
                            k.keyword()
                        ),
                    );
                    ok = false;
                }
                Some(_) => {}
            }
            if compliance
                .iter()
                .any(|c: &Compliance| Some(c.coupling.value) == coupling)
            {
                self.err(
                    loc_of(idx),
                    format!("{ck}.coupling"),
                    format!("coupling {} is given twice", idx.value),
                );
                ok = false;
            }
            match (coupling, stiffness) {
                (Some(c), Some(k)) if ok => compliance.push(Compliance {
                    coupling: Located {
                        value: c,
                        loc: loc_of(idx),
                    },
                    stiffness: k.value,
                }),
                _ => ok = false,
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
        let sensor_delay = match &s.sensor_delay {
            Some(d) if !(d.value >= 0.0 && d.value <= 10.0 && d.value.fract() == 0.0) => {
                self.err(
                    loc_of(d),
                    format!("{key}.sensor_delay"),
                    format!(
                        "the sensor delay is a whole number of samples from 0 to 10, not {}",
                        show(d.value)
                    ),
                );
                ok = false;
                0
            }
            Some(d) if !self.has_sensors => {
                self.err(
                    loc_of(d),
                    format!("{key}.sensor_delay"),
                    "a sensor delay needs `sensors:` (without them the controller is given the state)",
                );
                ok = false;
                0
            }
            Some(d) => d.value as u32,
            None => 0,
        };
        let rebase_every = match &s.rebase_every {
            Some(r) if !(r.value.is_finite() && r.value > 0.0) => {
                self.err(
                    loc_of(r),
                    format!("{key}.rebase_every"),
                    format!(
                        "the firmware's frame moves by a positive step (in the output's unit), \
                         not {}",
                        show(r.value)
                    ),
                );
                ok = false;
                None
            }
            Some(r) if !self.has_sensors => {
                self.err(
                    loc_of(r),
                    format!("{key}.rebase_every"),
                    "`rebase_every` moves the frame of the sensors' readings and needs \
                     `sensors:` (without them the firmware gives the state and stores no angle)",
                );
                ok = false;
                None
            }
            Some(r) => Some(Located {
                value: r.value,
                loc: loc_of(r),
            }),
            None => None,
        };
        let reference_filter = match &s.reference_filter {
            Some(f) if f.value && controller.is_some_and(|c| c.reference_filter.is_none()) => {
                self.err(
                    loc_of(f),
                    format!("{key}.reference_filter"),
                    "`reference_filter: true` runs the reference through the controller's \
                     reference filter, and the controller has none; add \
                     `controller.reference_filter: { bandwidth: ... }` (rad/s)",
                );
                ok = false;
                false
            }
            Some(f) => f.value,
            None => false,
        };
        if let Some(r) = &reference
            && matches!(r.value, Reference::Steps(_))
            && !reference_filter
            && s.reference_filter.as_ref().is_none_or(|f| !f.value)
        {
            self.err(
                r.loc,
                format!("{key}.reference"),
                "a `steps` reference is a set-point without derivatives; give the scenario \
                 `reference_filter: true` so that the controller's reference filter makes \
                 w .. w^(n) from it",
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
        let expect = self.expect(s.expect.as_ref(), key, duration.as_ref().map(|d| d.value));
        ok &= expect.is_some();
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
            compliance,
            jitter: jitter?,
            sensor_delay,
            rebase_every,
            actuator_limit,
            reference_filter,
            expect: expect?,
        })
    }

    /// `expect:`, the scenario's acceptance (absent: tracking with the default bounds).
    fn expect(
        &mut self,
        raw: Option<&S<RawExpect>>,
        key: &str,
        duration: Option<f64>,
    ) -> Option<Expect> {
        let Some(raw) = raw else {
            return Some(Expect::Track {
                max_error: None,
                after: None,
                allow_limit_cycle: None,
            });
        };
        let key = format!("{key}.expect");
        let e = &raw.value;
        if let Some(d) = &e.diverges {
            if e.max_error.is_some() || e.after.is_some() || e.allow_limit_cycle.is_some() {
                self.err(
                    loc_of(d),
                    format!("{key}.diverges"),
                    "a scenario that is expected to diverge has no error bound; give either \
                     `diverges: true` or `max_error` (and `after`, `allow_limit_cycle`)",
                );
                return None;
            }
            if d.value {
                return Some(Expect::Diverges(loc_of(d)));
            }
        }
        let max_error = match &e.max_error {
            Some(m) => Some(self.num(m, &format!("{key}.max_error"), Rule::Positive)?),
            None => None,
        };
        let after = match &e.after {
            Some(a) => {
                let a = self.num(a, &format!("{key}.after"), Rule::NonNegative)?;
                if let Some(d) = duration
                    && a.value >= d
                {
                    self.err(
                        a.loc,
                        format!("{key}.after"),
                        format!(
                            "the settling time {} must be shorter than the duration {}",
                            show(a.value),
                            show(d)
                        ),
                    );
                    return None;
                }
                Some(a)
            }
            None => None,
        };
        let allow_limit_cycle = e.allow_limit_cycle.as_ref().filter(|c| c.value).map(loc_of);
        Some(Expect::Track {
            max_error,
            after,
            allow_limit_cycle,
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
        let Some(which) = ReferenceKeyword::from_keyword(&raw.kind.value) else {
            self.err(
                loc_of(&raw.kind),
                format!("{key}.kind"),
                format!(
                    "unknown reference kind `{}`; expected one of {}",
                    raw.kind.value,
                    keyword_list::<ReferenceKeyword>()
                ),
            );
            return None;
        };
        let kind = which.keyword();
        let fields: [(&str, Option<Loc>); 10] = [
            ("amplitude", raw.amplitude.as_ref().map(loc_of)),
            ("frequency", raw.frequency.as_ref().map(loc_of)),
            ("start", raw.start.as_ref().map(loc_of)),
            ("rise_time", raw.rise_time.as_ref().map(loc_of)),
            ("expr", raw.expr.as_ref().map(loc_of)),
            ("distance", raw.distance.as_ref().map(loc_of)),
            ("max_velocity", raw.max_velocity.as_ref().map(loc_of)),
            (
                "max_acceleration",
                raw.max_acceleration.as_ref().map(loc_of),
            ),
            ("max_jerk", raw.max_jerk.as_ref().map(loc_of)),
            ("steps", raw.steps.as_ref().map(loc_of)),
        ];
        let (allowed, required, describe): (&[&str], &[&str], &str) = match which {
            ReferenceKeyword::Sine => (
                &["amplitude", "frequency"],
                &["amplitude", "frequency"],
                "`amplitude` and `frequency` (rad/s)",
            ),
            ReferenceKeyword::SmoothStep => (
                &["amplitude", "start", "rise_time"],
                &["amplitude", "rise_time"],
                "`amplitude`, `rise_time` > 0 and optional `start`",
            ),
            ReferenceKeyword::Expression => (&["expr"], &["expr"], "`expr`, an expression in `t`"),
            ReferenceKeyword::Move => (
                &[
                    "distance",
                    "start",
                    "max_velocity",
                    "max_acceleration",
                    "max_jerk",
                ],
                &["distance", "max_velocity"],
                "`distance` (in the output's unit: rad, m for a `motion: linear` output), \
                 `max_velocity` (per s), optional `max_acceleration` (per s^2), `max_jerk` (per \
                 s^3) and `start` (s)",
            ),
            ReferenceKeyword::Steps => (
                &["steps"],
                &["steps"],
                "`steps`, a list of [time (s), set-point] pairs with increasing times",
            ),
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
        let value = match which {
            ReferenceKeyword::Sine => {
                let a = num(self, &raw.amplitude, "amplitude", Rule::Any);
                let f = num(self, &raw.frequency, "frequency", Rule::Any);
                Reference::Sine {
                    amplitude: a?,
                    frequency: f?,
                }
            }
            ReferenceKeyword::SmoothStep => {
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
            ReferenceKeyword::Expression => {
                let e = self.time_expr(raw.expr.as_ref()?, &format!("{key}.expr"), false)?;
                Reference::Expression(e.value)
            }
            ReferenceKeyword::Move => {
                let d = num(self, &raw.distance, "distance", Rule::Any);
                if let (Some(0.0), Some(l)) = (d, &raw.distance) {
                    self.err(
                        loc_of(l),
                        format!("{key}.distance"),
                        "a move of distance 0 goes nowhere; give a non-zero distance",
                    );
                    return None;
                }
                let start = match &raw.start {
                    Some(_) => num(self, &raw.start, "start", Rule::Any),
                    None => Some(0.0),
                };
                let v = num(self, &raw.max_velocity, "max_velocity", Rule::Positive);
                let mut limits_ok = true;
                let mut optional = |ctx: &mut Self, raw: &Option<S<f64>>, f: &str| match raw {
                    Some(_) => {
                        let x = num(ctx, raw, f, Rule::Positive);
                        limits_ok &= x.is_some();
                        x
                    }
                    None => None,
                };
                let a = optional(self, &raw.max_acceleration, "max_acceleration");
                let j = optional(self, &raw.max_jerk, "max_jerk");
                if !limits_ok {
                    return None;
                }
                Reference::Move {
                    distance: d?,
                    start: start?,
                    max_velocity: v?,
                    max_acceleration: a,
                    max_jerk: j,
                }
            }
            ReferenceKeyword::Steps => Reference::Steps(self.steps(raw.steps.as_ref()?, key)?),
        };
        Some(Located {
            value,
            loc: loc_of(r),
        })
    }

    /// `steps: [[t, value], ...]`: pairs of finite numbers, at least one, times increasing.
    fn steps(&mut self, raw: &S<RawSteps>, key: &str) -> Option<Vec<(f64, f64)>> {
        let key = format!("{key}.steps");
        if raw.value.is_empty() {
            self.err(
                loc_of(raw),
                &key,
                "a `steps` reference needs at least one [time, set-point] pair",
            );
            return None;
        }
        let mut out: Vec<(f64, f64)> = Vec::with_capacity(raw.value.len());
        let mut ok = true;
        for (i, pair) in raw.value.iter().enumerate() {
            let k = format!("{key}[{i}]");
            let Some(v) = self.nums(&pair.value, &k, Rule::Any) else {
                ok = false;
                continue;
            };
            let [t, value] = v[..] else {
                self.err(
                    loc_of(pair),
                    &k,
                    format!(
                        "each step is a pair [time (s), set-point], not {} numbers",
                        v.len()
                    ),
                );
                ok = false;
                continue;
            };
            if let Some((before, _)) = out.last()
                && t <= *before
            {
                self.err(
                    loc_of(pair),
                    &k,
                    format!(
                        "the step times must increase: {} comes after {}",
                        show(t),
                        show(*before)
                    ),
                );
                ok = false;
            }
            out.push((t, value));
        }
        ok.then_some(out)
    }

    /// `None` on error; `Some(None)` when absent.
    fn noise(&mut self, n: Option<&S<RawNoise>>, key: &str) -> Option<Option<Noise>> {
        let Some(n) = n else {
            return Some(None);
        };
        let kind = self.choice(
            n.value.kind.as_ref(),
            &format!("{key}.kind"),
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
