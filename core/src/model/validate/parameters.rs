//! `parameters:`: known values and unknown constants with their ranges.

use super::{Ctx, Rule, loc_of, located, show};
use crate::model::raw::*;
use crate::model::types::*;

impl Ctx<'_> {
    pub(super) fn parameters(&mut self, raw: &RawMap<S<RawParameter>>) {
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
        if !(hi.value - lo.value).is_finite() {
            self.err(
                loc_of(range),
                &rkey,
                format!(
                    "the range [{}, {}] is too wide: hi - lo overflows a double, so the values a \
                     sweep samples over it cannot be represented; narrow the range",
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
}
