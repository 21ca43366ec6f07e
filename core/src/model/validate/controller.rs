//! `controller:`: sliding surface, switching term, adaptive law and sample time.

use super::{Ctx, Rule, loc_of, located, show, spanned_like};
use crate::control::hurwitz_problem;
use crate::model::MAX_RATE;
use crate::model::keywords::KeywordSet;
use crate::model::names::is_ident;
use crate::model::raw::*;
use crate::model::types::*;
use std::collections::BTreeMap;

impl Ctx<'_> {
    /// An optional number: `None` when absent; when present and invalid, an error and
    /// `*ok = false`.
    fn opt_num(
        &mut self,
        v: Option<&S<f64>>,
        key: &str,
        rule: Rule,
        ok: &mut bool,
    ) -> Option<Located<f64>> {
        let x = self.num(v?, key, rule);
        *ok &= x.is_some();
        x
    }

    /// An optional keyword kept with its location: `Some(None)` when absent, `None` after an
    /// error (`any` only fills [`Ctx::choice`]'s default, which a present key never takes).
    fn opt_choice<T: KeywordSet>(
        &mut self,
        v: Option<&S<String>>,
        key: &str,
        any: T,
    ) -> Option<Option<Located<T>>> {
        let Some(v) = v else {
            return Some(None);
        };
        self.choice(Some(v), key, any).map(|value| {
            Some(Located {
                value,
                loc: loc_of(v),
            })
        })
    }

    pub(super) fn controller(
        &mut self,
        raw: &S<RawController>,
        order: Option<usize>,
    ) -> Option<ControllerSpec> {
        let c = &raw.value;
        let surface = self.surface_or_bandwidth(raw, order);
        let switching = match &c.switching {
            Some(sw) => self.switching(sw),
            None => Some(Switching {
                gain: None,
                margin: None,
                function: SwitchFunction::Saturation,
                width: None,
            }),
        };
        let adaptation = match &c.adaptation {
            Some(a) => self.adaptation(a),
            None => Some(Adaptation {
                structure: Structure::Lumped,
                gain: None,
                convergence_time: None,
                gamma: None,
                initial: BTreeMap::new(),
                projection: Projection::Auto,
                sigma: None,
                hold: None,
            }),
        };
        let sample_time = self.num(&c.sample_time, "controller.sample_time", Rule::Positive);
        let mut limit_ok = true;
        let actuator_limit = self.opt_num(
            c.actuator_limit.as_ref(),
            "controller.actuator_limit",
            Rule::Positive,
            &mut limit_ok,
        );
        let fault_output = self.choice(
            c.fault_output.as_ref(),
            "controller.fault_output",
            FaultOutput::Zero,
        );
        let saturation_fault_after = self.opt_num(
            c.saturation_fault_after.as_ref(),
            "controller.saturation_fault_after",
            Rule::Positive,
            &mut limit_ok,
        );
        if let (Some(t), None) = (&saturation_fault_after, &c.actuator_limit) {
            self.err(
                t.loc,
                "controller.saturation_fault_after",
                "a saturation fault needs an `actuator_limit` to saturate at",
            );
            limit_ok = false;
        }
        let layer_fault_after = self.opt_num(
            c.layer_fault_after.as_ref(),
            "controller.layer_fault_after",
            Rule::Positive,
            &mut limit_ok,
        );
        if let (Some(t), Some(sw)) = (&layer_fault_after, &switching)
            && !sw.function.needs_width()
        {
            self.err(
                t.loc,
                "controller.layer_fault_after",
                "a layer fault needs a boundary layer to leave: `switching.function: sign` has \
                 none (use `saturation` or `tanh`)",
            );
            limit_ok = false;
        }
        let reference_filter = self.opt_num(
            c.reference_filter.as_ref().map(|r| &r.value.bandwidth),
            "controller.reference_filter.bandwidth",
            Rule::Positive,
            &mut limit_ok,
        );
        let zeros = self.opt_choice(c.zeros.as_ref(), "controller.zeros", ZeroHandling::Neglect);
        let backlash = self.opt_choice(
            c.backlash.as_ref(),
            "controller.backlash",
            BacklashLaw::Through,
        );
        let estimator = match &c.estimator {
            Some(e) => {
                let kind = self.choice(
                    e.value.kind.as_ref(),
                    "controller.estimator.kind",
                    EstimatorKind::KFilter,
                );
                let bandwidth = self
                    .opt_num(
                        e.value.bandwidth.as_ref(),
                        "controller.estimator.bandwidth",
                        Rule::Positive,
                        &mut limit_ok,
                    )
                    .map(|b| b.value);
                let disturbance_bandwidth = self.opt_num(
                    e.value.disturbance_bandwidth.as_ref(),
                    "controller.estimator.disturbance_bandwidth",
                    Rule::Positive,
                    &mut limit_ok,
                );
                let noise_factor = self.opt_num(
                    e.value.noise_factor.as_ref(),
                    "controller.estimator.noise_factor",
                    Rule::Positive,
                    &mut limit_ok,
                );
                if let (Some(EstimatorKind::Observer), Some(b)) = (kind, &e.value.noise_factor) {
                    self.err(
                        loc_of(b),
                        "controller.estimator.noise_factor",
                        "`noise_factor` is the K-filters' (`kind: kfilter`): the observer's \
                         poles are `bandwidth`",
                    );
                    limit_ok = false;
                }
                // Each key belongs to one method: given to the other, it would be ignored.
                match (kind, &e.value.bandwidth, &e.value.disturbance_bandwidth) {
                    (Some(EstimatorKind::KFilter), Some(b), _) => {
                        self.err(
                            loc_of(b),
                            "controller.estimator.bandwidth",
                            "`bandwidth` is the observer's (`kind: observer`); the K-filters' \
                             poles come from the Kalman filter of the train and the sensor, and \
                             their disturbance pole is `disturbance_bandwidth`",
                        );
                        limit_ok = false;
                    }
                    (Some(EstimatorKind::Observer), _, Some(b)) => {
                        self.err(
                            loc_of(b),
                            "controller.estimator.disturbance_bandwidth",
                            "`disturbance_bandwidth` is the K-filters' (`kind: kfilter`); the \
                             observer has no disturbance state",
                        );
                        limit_ok = false;
                    }
                    _ => {}
                }
                kind.map(|kind| EstimatorSpec {
                    kind,
                    bandwidth,
                    disturbance_bandwidth,
                    noise_factor,
                })
            }
            None => Some(EstimatorSpec {
                kind: EstimatorKind::KFilter,
                bandwidth: None,
                disturbance_bandwidth: None,
                noise_factor: None,
            }),
        };
        if !limit_ok {
            return None;
        }
        Some(ControllerSpec {
            surface: surface?,
            switching: switching?,
            adaptation: adaptation?,
            sample_time: sample_time?,
            actuator_limit,
            fault_output: fault_output?,
            saturation_fault_after,
            layer_fault_after,
            estimator: estimator?,
            reference_filter,
            zeros: zeros?,
            backlash: backlash?,
            loc: loc_of(raw),
        })
    }

    /// `switching:` as given (`None` after an error). The function defaults to sign (the
    /// printed law) when the gain is given and to saturation when the design chooses it; a
    /// missing width is chosen by the design.
    fn switching(&mut self, raw: &S<RawSwitching>) -> Option<Switching> {
        let sw = &raw.value;
        let mut ok = true;
        let gain = self.opt_num(
            sw.gain.as_ref(),
            "controller.switching.gain",
            Rule::Positive,
            &mut ok,
        );
        let margin = self.opt_num(
            sw.margin.as_ref(),
            "controller.switching.margin",
            Rule::Positive,
            &mut ok,
        );
        let width = self.opt_num(
            sw.width.as_ref(),
            "controller.switching.width",
            Rule::Positive,
            &mut ok,
        );
        if let (Some(m), true) = (&margin, ok)
            && m.value <= 1.0
        {
            self.err(
                m.loc,
                "controller.switching.margin",
                format!(
                    "the margin beta / delta_d must exceed 1 (the sliding condition), not {}",
                    m.value
                ),
            );
            ok = false;
        }
        if let (Some(_), Some(m)) = (&sw.gain, &sw.margin) {
            self.err(
                loc_of(m),
                "controller.switching.margin",
                "give either `gain` (beta itself) or `margin` (beta / delta_d), not both",
            );
            ok = false;
        }
        let default = if sw.gain.is_some() {
            SwitchFunction::Sign
        } else {
            SwitchFunction::Saturation
        };
        let function = self.choice(
            sw.function.as_ref(),
            "controller.switching.function",
            default,
        );
        if !ok {
            return None;
        }
        Some(Switching {
            gain,
            margin,
            function: function?,
            width,
        })
    }

    /// `controller.surface` or `controller.bandwidth`: exactly one.
    fn surface_or_bandwidth(
        &mut self,
        raw: &S<RawController>,
        order: Option<usize>,
    ) -> Option<Located<Surface>> {
        let c = &raw.value;
        match (&c.bandwidth, &c.surface) {
            (Some(b), None) => {
                let b = self.num(b, "controller.bandwidth", Rule::Positive)?;
                if b.value > MAX_RATE {
                    self.err(
                        b.loc,
                        "controller.bandwidth",
                        format!(
                            "the bandwidth {} rad/s is out of range: at most {MAX_RATE:e} rad/s",
                            show(b.value)
                        ),
                    );
                    return None;
                }
                Some(Located {
                    value: Surface::Bandwidth(b.value),
                    loc: b.loc,
                })
            }
            (None, Some(s)) => self.surface(s, order),
            (Some(b), Some(_)) => {
                self.err(
                    loc_of(b),
                    "controller.bandwidth",
                    "give either `bandwidth` (the design places the surface poles) or `surface`, \
                     not both",
                );
                None
            }
            (None, None) => {
                self.err(
                    loc_of(raw),
                    "controller",
                    "give `bandwidth: <rad/s>` (the closed-loop tracking bandwidth) or \
                     `surface: { poles: [...] }`",
                );
                None
            }
        }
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
        let v = v?;
        let mut ok = true;
        if which == "poles" {
            for (i, (p, raw)) in v.iter().zip(&values.value).enumerate() {
                let why = if *p >= 0.0 {
                    format!(
                        "pole {} is not in the open left half-plane; every pole must be negative \
                         (give complex poles as coefficients)",
                        show(*p)
                    )
                } else if *p < -MAX_RATE {
                    format!(
                        "pole {} is out of range: a surface pole is at most {MAX_RATE:e} rad/s \
                         in magnitude",
                        show(*p)
                    )
                } else {
                    continue;
                };
                self.err(loc_of(raw), format!("{k}[{i}]"), why);
                ok = false;
            }
        } else if let Some(why) = hurwitz_problem(&v) {
            self.err(loc_of(values), &k, why);
            ok = false;
        }
        ok.then(|| Located {
            value: make(v),
            loc: loc_of(s),
        })
    }

    fn adaptation(&mut self, raw: &S<RawAdaptation>) -> Option<Adaptation> {
        let a = &raw.value;
        let key = "controller.adaptation";
        let structure = self.choice(
            a.structure.as_ref(),
            &format!("{key}.structure"),
            Structure::Lumped,
        );
        let mut ok = true;
        let gain = match &a.gain {
            Some(g) => {
                let g = self.gain(g, &format!("{key}.gain"));
                ok &= g.is_some();
                g
            }
            None => None,
        };
        let convergence_time = self.opt_num(
            a.convergence_time.as_ref(),
            &format!("{key}.convergence_time"),
            Rule::Positive,
            &mut ok,
        );
        if let (Some(_), Some(t)) = (&a.gain, &a.convergence_time) {
            self.err(
                loc_of(t),
                format!("{key}.convergence_time"),
                "give either `gain` or `convergence_time` (from which the design chooses the \
                 gain), not both",
            );
            ok = false;
        }
        let gamma = self.opt_num(
            a.gamma.as_ref(),
            &format!("{key}.gamma"),
            Rule::Positive,
            &mut ok,
        );
        let sigma = self.opt_num(
            a.sigma.as_ref(),
            &format!("{key}.sigma"),
            Rule::NonNegative,
            &mut ok,
        );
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
        let hold = a.hold.as_ref().map(|h| Located {
            value: h.value,
            loc: loc_of(h),
        });
        if let (Some(h), Some(Projection::None)) = (&hold, projection)
            && h.value
        {
            self.err(
                h.loc,
                format!("{key}.hold"),
                "holding the estimates needs `projection: auto`, which keeps them at their start",
            );
            ok = false;
        }
        if !ok {
            return None;
        }
        Some(Adaptation {
            structure: structure?,
            gain,
            convergence_time,
            gamma,
            initial,
            projection: projection?,
            sigma,
            hold,
        })
    }

    pub(super) fn projection(&mut self, v: Option<&S<String>>, key: &str) -> Option<Projection> {
        self.choice(v, key, Projection::Auto)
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
}

impl Ctx<'_> {
    /// `disturbance:`: exactly one of `bound` (normal-form units), `torque` (with an optional
    /// `at`) or `torques` (a list of `{ torque, at }`). `at` names a body of a train; other
    /// plants take the torque at the input.
    pub(super) fn disturbance(
        &mut self,
        raw: &S<RawDisturbance>,
        plant: Option<&Plant>,
    ) -> Option<Disturbance> {
        let d = &raw.value;
        let given = [
            d.bound.as_ref().map(|b| ("bound", loc_of(b))),
            d.torque.as_ref().map(|b| ("torque", loc_of(b))),
            d.torques.as_ref().map(|b| ("torques", loc_of(b))),
        ];
        let given: Vec<_> = given.into_iter().flatten().collect();
        if given.len() != 1 {
            let (loc, key) = given
                .get(1)
                .map_or((loc_of(raw), "disturbance".to_owned()), |(k, l)| {
                    (*l, format!("disturbance.{k}"))
                });
            self.err(
                loc,
                key,
                "give exactly one of `bound: <delta_d in normal-form units>`, `torque: <N m>` \
                 (with `at: <body>`, default the input) or `torques: [{ torque, at }, ...]`",
            );
            return None;
        }
        if let (Some(at), None) = (&d.at, &d.torque) {
            self.err(
                loc_of(at),
                "disturbance.at",
                "`at` goes with `torque` (or inside each entry of `torques`)",
            );
            return None;
        }
        if let Some(b) = &d.bound {
            return self
                .num(b, "disturbance.bound", Rule::NonNegative)
                .map(Disturbance::Bound);
        }
        type Entry<'r> = (&'r S<f64>, Option<&'r S<String>>, String);
        let entries: Vec<Entry<'_>> = match (&d.torque, &d.torques) {
            (Some(t), _) => vec![(t, d.at.as_ref(), "disturbance".to_owned())],
            (_, Some(list)) => list
                .value
                .iter()
                .enumerate()
                .map(|(i, e)| {
                    (
                        &e.value.torque,
                        e.value.at.as_ref(),
                        format!("disturbance.torques[{i}]"),
                    )
                })
                .collect(),
            (None, None) => return None,
        };
        if entries.is_empty() {
            self.err(
                loc_of(raw),
                "disturbance.torques",
                "the list is empty; give at least one `{ torque, at }`",
            );
            return None;
        }
        let mut out = Some(Vec::new());
        for (torque, at, key) in entries {
            let torque = self.num(torque, &format!("{key}.torque"), Rule::Positive);
            let at = at.and_then(|a| self.torque_body(a, &format!("{key}.at"), plant));
            match (torque, out.as_mut()) {
                (Some(torque), Some(o)) => o.push(DisturbanceTorque { torque, at }),
                _ => out = None,
            }
        }
        out.map(Disturbance::Torques)
    }

    /// The body a disturbance torque acts on: a body of the train (`None` after an error).
    fn torque_body(
        &mut self,
        at: &S<String>,
        key: &str,
        plant: Option<&Plant>,
    ) -> Option<Located<String>> {
        match plant {
            Some(Plant::Train(t)) => {
                if t.bodies.iter().any(|b| b.name.value == at.value) {
                    Some(located(at))
                } else {
                    self.err(
                        loc_of(at),
                        key,
                        format!(
                            "`{}` is not a body of the train; the bodies are: {}",
                            at.value,
                            super::list(t.bodies.iter().map(|b| &b.name.value))
                        ),
                    );
                    None
                }
            }
            Some(_) => {
                self.err(
                    loc_of(at),
                    key,
                    "`at` names a body of a `train`; for equations or a normal form the torque \
                     acts at the input (leave `at` out)",
                );
                None
            }
            None => None,
        }
    }
}

impl Ctx<'_> {
    /// `sensors:`: an angle sensor (an encoder, or an ideal angle) on the output, and
    /// optionally a second one on another body of a train.
    pub(super) fn sensors(
        &mut self,
        raw: &S<Vec<S<RawSensor>>>,
        plant: Option<&Plant>,
    ) -> Option<Vec<Sensor>> {
        let mut out = Some(Vec::new());
        if raw.value.is_empty() || raw.value.len() > 2 {
            self.err(
                loc_of(raw),
                "sensors",
                format!(
                    "give one or two sensors: an angle sensor on the output, and optionally a \
                     second on another body of the train (found {})",
                    raw.value.len()
                ),
            );
            return None;
        }
        let output = plant.map(|p| match p {
            Plant::Train(t) => t.output.value.clone(),
            Plant::Equations(e) => e.output.value.clone(),
            Plant::NormalForm(_) => "y".to_owned(),
        });
        for (i, r) in raw.value.iter().enumerate() {
            let key = format!("sensors[{i}]");
            let kind = self.choice(
                Some(&r.value.kind),
                &format!("{key}.kind"),
                SensorKind::Encoder,
            );
            let body = &r.value.body.value;
            match (&output, i) {
                (Some(o), 0) if body != o => {
                    self.err(
                        loc_of(&r.value.body),
                        format!("{key}.body"),
                        format!(
                            "the first sensor must measure the output `{o}`, which the law \
                             tracks; list a sensor on another body second"
                        ),
                    );
                    out = None;
                }
                (Some(o), 1) if body == o => {
                    self.err(
                        loc_of(&r.value.body),
                        format!("{key}.body"),
                        format!(
                            "the first sensor already measures the output `{o}`; a second sensor \
                             measures another body of the train (e.g. the motor)"
                        ),
                    );
                    out = None;
                }
                (_, 1) if !matches!(plant, Some(Plant::Train(_))) => {
                    self.err(
                        loc_of(&r.value.body),
                        format!("{key}.body"),
                        "a second sensor reads a body of a `train:`; with equations or a normal \
                         form the other bodies' angles are not known to the tool",
                    );
                    out = None;
                }
                (_, 1) => {
                    if let Some(Plant::Train(t)) = plant
                        && !t.bodies.iter().any(|b| b.name.value == *body)
                    {
                        self.err(
                            loc_of(&r.value.body),
                            format!("{key}.body"),
                            format!(
                                "`{body}` is not a body of the train; the bodies are: {}",
                                super::list(t.bodies.iter().map(|b| &b.name.value))
                            ),
                        );
                        out = None;
                    }
                }
                _ => {}
            }
            let step = match (&r.value.resolution, &r.value.counts_per_rev, kind) {
                (Some(s), None, Some(SensorKind::Encoder)) => {
                    let s = self.num(s, &format!("{key}.resolution"), Rule::Positive);
                    if s.is_none() {
                        out = None;
                    }
                    s
                }
                (Some(s), Some(_), _) => {
                    self.err(
                        loc_of(s),
                        format!("{key}.resolution"),
                        "give `counts_per_rev` (a rotary encoder) or `resolution` (the count's \
                         size, a linear scale's), not both",
                    );
                    out = None;
                    None
                }
                (Some(s), None, Some(SensorKind::Angle)) => {
                    self.err(
                        loc_of(s),
                        format!("{key}.resolution"),
                        "an ideal angle sensor has no counts; use `kind: encoder`",
                    );
                    out = None;
                    None
                }
                (Some(_), None, None) | (None, _, _) => None,
            };
            let counts = match (&r.value.counts_per_rev, kind) {
                (None, Some(SensorKind::Encoder)) if r.value.resolution.is_some() => None,
                (Some(c), Some(SensorKind::Encoder)) => {
                    let c = self.num(c, &format!("{key}.counts_per_rev"), Rule::Positive);
                    if let Some(c) = &c
                        && (c.value.fract() != 0.0 || c.value > 4_294_967_296.0)
                    {
                        self.err(
                            c.loc,
                            format!("{key}.counts_per_rev"),
                            format!(
                                "counts per revolution must be a whole number up to 2^32, not {}",
                                c.value
                            ),
                        );
                        out = None;
                    }
                    c
                }
                (None, Some(SensorKind::Encoder)) => {
                    self.err(
                        loc_of(r),
                        format!("{key}.counts_per_rev"),
                        "an encoder needs `counts_per_rev`, e.g. `counts_per_rev: 131072` (17 bits), \
                         or `resolution`, its count's size (a linear scale's 1.0e-6 m)",
                    );
                    out = None;
                    None
                }
                (Some(c), Some(SensorKind::Angle)) => {
                    self.err(
                        loc_of(c),
                        format!("{key}.counts_per_rev"),
                        "an ideal angle sensor has no counts; use `kind: encoder`",
                    );
                    out = None;
                    None
                }
                _ => None,
            };
            let backlash = match (&r.value.backlash, i) {
                (Some(b), 0) => {
                    self.err(
                        loc_of(b),
                        format!("{key}.backlash"),
                        "the first sensor reads the output itself; `backlash` is the lost motion \
                         between a second sensor's body and the output",
                    );
                    out = None;
                    None
                }
                (Some(b), _) => {
                    let b = self.num(b, &format!("{key}.backlash"), Rule::NonNegative);
                    if b.is_none() {
                        out = None;
                    }
                    b
                }
                (None, _) => None,
            };
            let travel = match (&r.value.travel, kind) {
                (Some(t), Some(SensorKind::Encoder)) => {
                    let t = self.num(t, &format!("{key}.travel"), Rule::Positive);
                    if t.is_none() {
                        out = None;
                    }
                    t
                }
                (Some(t), _) => {
                    self.err(
                        loc_of(t),
                        format!("{key}.travel"),
                        "an ideal angle sensor has no step for its travel to resolve; \
                         `travel` is an encoder's",
                    );
                    out = None;
                    None
                }
                (None, _) => None,
            };
            match (kind, out.as_mut()) {
                (Some(kind), Some(o)) => o.push(Sensor {
                    body: located(&r.value.body),
                    kind,
                    counts_per_rev: counts,
                    step,
                    backlash,
                    travel,
                }),
                _ => out = None,
            }
        }
        out
    }
}
