//! `controller:`: sliding surface, switching term, adaptive law and sample time.

use super::{Ctx, Rule, loc_of, spanned_like};
use crate::model::names::is_ident;
use crate::model::raw::*;
use crate::model::types::*;
use std::collections::BTreeMap;

impl Ctx<'_> {
    pub(super) fn controller(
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
        if let Some(f) = function
            && f.needs_width()
            && sw.width.is_none()
        {
            let name = f.keyword();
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
        let fault_output = self.choice(
            c.fault_output.as_ref(),
            "controller.fault_output",
            FaultOutput::Zero,
        );
        let saturation_fault_after = match &c.saturation_fault_after {
            Some(t) => {
                let t = self.num(t, "controller.saturation_fault_after", Rule::Positive);
                limit_ok &= t.is_some();
                if let (Some(t), None) = (&t, &c.actuator_limit) {
                    self.err(
                        t.loc,
                        "controller.saturation_fault_after",
                        "a saturation fault needs an `actuator_limit` to saturate at",
                    );
                    limit_ok = false;
                }
                t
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
            fault_output: fault_output?,
            saturation_fault_after,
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
