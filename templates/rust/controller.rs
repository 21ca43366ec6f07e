{%- macro commit(v, pad) %}
{%- if !v.commit.is_empty() %}
{{ pad }}// The updated estimates are committed only when all are finite.
{{ pad }}if {% for c in v.commit_checked %}{% if !loop.first %}
{{ pad }}    && {% endif %}{{ c }}.is_finite(){% endfor %}{% if v.commit_checked.len() > 1 %}
{{ pad }}{% else %} {% endif %}{
{%- for line in v.commit %}
{{ pad }}    {{ line }}
{%- endfor %}
{{ pad }}} else {
{{ pad }}    self.faults |= FAULT_NONFINITE_ESTIMATE;
{{ pad }}}
{%- endif %}
{%- endmacro -%}
// {{ v.provenance }}
//
{%- if v.gap.is_some() %}
// Gap-planning controller for model `{{ v.prefix }}` (`controller.backlash: plan`), {{ v.real }}.
// Call `step` once per sample period of {{ v.sample_time }} s with w = (w, w', ..., w^({{ v.n }})), the load's
// reference, and the encoder readings meas[0] = the load's angle y ({{ v.unit }}) and meas[1] = the
// motor's angle (rad); hold the returned u until the next sample.
// The motor is placed on the flank of the gap the load's torque presses (a quintic crosses the
// gap where that torque changes sign) and follows that plan in a collocated loop on a Kalman
// filter of the motor's reading; at rest a filter of the free load watches it coast, and a
// planned knock of the motor's flank stops it at w (gearforge's docs/method.md 3.7). The
// plan's state is `gap`; the estimates{{ v.estimate_list }} are the adaptive law's, which this step does not
// run.
{%- else %}
// Adaptive sliding-mode tracking controller for model `{{ v.prefix }}`: order {{ v.n }}, {{ v.m }} estimate{{ v.plural }}{{ v.estimate_list }}, {{ v.real }}.
// Call `step` once per sample period of {{ v.sample_time }} s with w = (w, w', ..., w^({{ v.n }})) and the
{%- endif %}
{%- if v.gap.is_some() %}
{%- else if let Some(e) = v.estimator %}
// sensor reading meas[0] = y ({{ v.unit }}){% if e.second %} and the second sensor's meas[1] (rad){% endif %}; hold the returned u until the next sample. The state
{%- if e.reading_stages > 0 %}
// x = (y~, y~', ..., y~^({{ v.n_minus_1 }})) of the reduced output y~ = y / q(s) (the {% if e.reading_stages == 1 %}zero{% else %}{{ e.reading_stages }} zeros{% endif %} divided
// out) is estimated inside the step by K-filters of order {{ e.order }} fed with y through the
// nominal 1 / q(s) and the u applied (their poles are in the design below).
{%- if e.reading_pairs > 0 %}
// 1 / q(s) inverts the lightly damped pair{% if e.reading_pairs > 1 %}s{% endif %} of zeros with poles damped to {{ e.pair_damping }} (the same series to first order).
{%- endif %}
{%- else if e.second %}
// x = (y, y', ..., y^({{ v.n_minus_1 }})) is estimated inside the step by the Kalman filter (order {{ e.order }})
// of the nominal train fed with both readings and the u applied (its poles are in the design
// below).
{%- else %}
// x = (y, y', ..., y^({{ v.n_minus_1 }})) is estimated inside the step by K-filters of order {{ e.order }}
// fed with y and the u applied (their poles are in the design below).
{%- endif %}
{%- if e.held %}
// The estimates are held at their start (the design's box for them is a point), so the filters
// are realised as one filter whose state is the estimate itself.
{%- endif %}
{%- if e.second %}
// Each sample it takes y, then the second reading by its difference from the estimate's image
// through the nominal train (the map and the gain are in the design below).
{%- endif %}
{%- else if let Some(z) = v.zero_filter %}
// measured x = (y~, y~', ..., y~^({{ v.n_minus_1 }})), the state of the reduced form this design is
// made for: y~ = (N(0) / N(s)) y, the output with its {% if z.zeros == 1 %}zero{% else %}{{ z.zeros }} zeros{% endif %} divided out; not y's own
// derivatives, which beyond the relative degree depend on u. The step passes w through
// 1 / q(s), q(s) = N(s) / N(0) at the nominal parameters (the series of 1 / q(s) on
// w .. w^({{ v.n }})), and tracks that with y~, so that y itself tracks w
// (`controller.zeros: compensate`, gearforge's docs/method.md 2.4). Hold the returned u until
// the next sample.
{%- else if v.reduced %}
// measured x = (y~, y~', ..., y~^({{ v.n_minus_1 }})), the state of the reduced form this design is
// made for: y~ = (N(0) / N(s)) y, the output with its neglected zeros divided out
// (`controller.zeros: neglect`, gearforge's docs/method.md 2.4); not y's own derivatives, which
// beyond the relative degree depend on u. Hold the returned u until the next sample.
{%- else %}
// measured x = (y, y', ..., y^({{ v.n_minus_1 }})); hold the returned u until the next sample.
{%- endif %}
// `no_std`-compatible: uses only `core` (no allocation, no recursion, no floating-point library).
{%- if !v.design_notes.is_empty() %}
// The design (`gearforge design` prints the rule behind each number):
{%- for line in v.design_notes %}
//   {{ line }}
{%- endfor %}
{%- endif %}

/// Fault flag: an input was NaN or infinite; {% if v.fault_hold %}the last good u{% else %}0{% endif %} was returned, nothing updated.
pub const FAULT_NONFINITE_INPUT: u32 = 1;
/// Fault flag: the computed u or s was not finite; {% if v.fault_hold %}the last good u{% else %}0{% endif %} was returned, {% if v.estimator.is_some() %}the estimates and s not updated (the filters took the reading and that u){% else %}nothing updated{% endif %}.
pub const FAULT_NONFINITE_OUTPUT: u32 = 2;
/// Status flag: u was clamped to the actuator limit{% if !v.gap.is_some() %}; the adaptation was frozen{% endif %}.
pub const FAULT_SATURATED: u32 = 4;
{%- if !v.commit.is_empty() %}
/// Fault flag: an updated estimate was not finite; u was applied, the estimates were kept.
pub const FAULT_NONFINITE_ESTIMATE: u32 = 16;
{%- endif %}
{%- if let Some(n) = v.saturation_samples %}
/// Fault flag: u has been clamped on more than {{ n }} consecutive samples.
pub const FAULT_SATURATED_LONG: u32 = 8;
{%- endif %}
{%- if let Some((n, _)) = v.layer_fault %}
/// Fault flag: |s| has exceeded the boundary layer on more than {{ n }} consecutive samples
/// (the law no longer slides).
pub const FAULT_OFF_LAYER_LONG: u32 = 32;
{%- endif %}
/// The order n of the normal form: {% if v.estimator.is_some() %}w has n + 1 entries{% else %}x has n entries, w has n + 1{% endif %}.
pub const ORDER: usize = {{ v.n }};
/// The length of the measurement `step` takes: {% if let Some(e) = v.estimator %}{% if e.second || v.gap.is_some() %}the two sensor readings{% else %}the one sensor reading y{% endif %}{% else %}the state x = (y, .., y^(n-1)){% endif %}.
pub const INPUTS: usize = {{ v.inputs }};
/// The number of adapted estimates.
pub const ESTIMATES: usize = {{ v.m }};
/// The names of the estimates, in the order of [`{{ v.struct_name }}::estimates`].
pub const ESTIMATE_NAMES: [&str; {{ v.m }}] = [{{ estimate_names_quoted }}];
/// The sample time Ts in seconds the controller was designed for.
pub const SAMPLE_TIME: {{ v.real }} = {{ v.sample_time }};

/// The controller state of model `{{ v.prefix }}`.
#[derive(Clone, Debug, PartialEq)]
pub struct {{ v.struct_name }} {
    rho: [{{ v.real }}; {{ v.m }}],
    s: {{ v.real }},
    u_last: {{ v.real }},
    faults: u32,
{%- if v.saturation_samples.is_some() %}
    saturated: u32,
{%- endif %}
{%- if v.layer_fault.is_some() %}
    off_layer: u32,
{%- endif %}
{%- if let Some(g) = v.gap %}
    gap: [{{ v.real }}; {{ g.len() }}],
    started: bool,
{%- else if let Some(e) = v.estimator %}
{%- if e.held %}
    xs: [{{ v.real }}; {{ e.order }}],
{%- else %}
    eta: [{{ v.real }}; {{ e.order }}],
    lambda: [{{ v.real }}; {{ e.order }}],
{%- endif %}
{%- if e.y_prev %}
    y_prev: {{ v.real }},
{%- endif %}
    u_prev: {{ v.real }},
{%- if e.second %}
    y2_offset: {{ v.real }},
{%- endif %}
{%- if e.reading_stages > 0 %}
    zd: [{{ v.real }}; {{ e.reading_stages }}],
    y_read: {{ v.real }},
{%- endif %}
    started: bool,
{%- endif %}
}

impl Default for {{ v.struct_name }} {
    fn default() -> Self {
        Self::new()
    }
}

impl {{ v.struct_name }} {
    /// The initial state: initial estimates, s = 0, u_last = 0, no faults.
    pub const fn new() -> Self {
        {{ v.struct_name }} {
            rho: [{{ v.initial_list }}],
            s: {{ v.zero }},
            u_last: {{ v.zero }},
            faults: 0,
{%- if v.saturation_samples.is_some() %}
            saturated: 0,
{%- endif %}
{%- if v.layer_fault.is_some() %}
            off_layer: 0,
{%- endif %}
{%- if let Some(g) = v.gap %}
            gap: [{{ g|join(", ") }}],
            started: false,
{%- else if let Some(e) = v.estimator %}
{%- if e.held %}
            xs: [{{ v.zero }}; {{ e.order }}],
{%- else %}
            eta: [{{ v.zero }}; {{ e.order }}],
            lambda: [{{ v.zero }}; {{ e.order }}],
{%- endif %}
{%- if e.y_prev %}
            y_prev: {{ v.zero }},
{%- endif %}
            u_prev: {{ v.zero }},
{%- if e.second %}
            y2_offset: {{ v.zero }},
{%- endif %}
{%- if e.reading_stages > 0 %}
            zd: [{{ v.zero }}; {{ e.reading_stages }}],
            y_read: {{ v.zero }},
{%- endif %}
            started: false,
{%- endif %}
        }
    }

    /// Restores the initial state.
    pub fn reset(&mut self) {
        *self = Self::new();
    }

    /// The current estimates, in the order of [`ESTIMATE_NAMES`].
    pub fn estimates(&self) -> &[{{ v.real }}; {{ v.m }}] {
        &self.rho
    }

    /// The fault flags of the last step (`FAULT_*`).
    pub fn faults(&self) -> u32 {
        self.faults
    }

    /// {% if v.gap.is_some() %}The motor's position error of the last good step (the gap plan's s){% else %}The sliding surface s of the last good step{% endif %}.
    pub fn surface(&self) -> {{ v.real }} {
        self.s
    }
{%- if let Some(rb) = v.rebase %}

    /// Moves the frame of the readings, between two steps: from the next step on, `meas[i]` is
{%- if v.linear %}
    /// given less `shift[i]` and `w[0]` less `shift[0]` (the law is the same in any frame: no
    /// spring holds this train to ground). Firmware on a long track calls it to keep the
    /// positions it hands over small, so that {{ v.real }} resolves them. Shift by whole counts of
    /// the scale{% else %}
    /// given less `shift[i]` and `w[0]` less `shift[0]` (the law is the same in any frame: this
    /// train turns freely). Firmware that counts turns calls it to keep the angles it hands
    /// over small, so that {{ v.real }} resolves them. Shift by whole counts of the encoder, a turn
    /// or a few at a time{% if v.is_f32 %} (the shift itself is an f32: 2 pi is exact to 1.7e-7 rad){% endif %}{% endif %}{% if v.reference_filter.is_some() %},
    /// and move the reference filter's frame with it ([`ReferenceFilter::rebase`]){% endif %}.
    pub fn rebase(&mut self, shift: &[{{ v.real }}; {{ v.inputs }}]) {
{%- for line in rb %}
        {{ line }}
{%- endfor %}
    }
{%- endif %}

    /// One sample: returns u.
    #[allow(clippy::approx_constant)]
{%- if v.estimator.is_some() %}
    pub fn step(&mut self, w: &[{{ v.real }}; {{ v.n_plus_1 }}], meas: &[{{ v.real }}; {{ v.inputs }}]) -> {{ v.real }} {
        self.faults = 0;
        if w.iter().chain(meas.iter()).any(|v| !v.is_finite()) {
{%- else %}
    pub fn step(&mut self, w: &[{{ v.real }}; {{ v.n_plus_1 }}], x: &[{{ v.real }}; {{ v.n }}]) -> {{ v.real }} {
        self.faults = 0;
        if w.iter().chain(x.iter()).any(|v| !v.is_finite()) {
{%- endif %}
            self.faults |= FAULT_NONFINITE_INPUT;
            return {% if v.fault_hold %}self.u_last{% else %}{{ v.zero }}{% endif %};
        }
{%- if let Some(z) = v.zero_filter %}
        // The reference the law tracks, wz = w / q(s): the series of 1 / q(s) on w.
{%- for line in z.update %}
        {{ line }}
{%- endfor %}
{%- endif %}
{%- if let Some(e) = v.estimator %}
        // The filters start {% if v.gap.is_some() %}at the first readings{% else %}at rest at the first reading{% endif %}.
        if !self.started {
{%- for line in e.start %}
            {{ line }}
{%- endfor %}
            self.started = true;
        }
{%- if v.gap.is_some() %}
        // The motor's filter and the load's take the readings.
{%- else %}
        // The K-filters over the last sample{% if e.reading_stages > 0 %} (fed the reading through 1 / q(s), the compensated zeros){% endif %}, and the state estimate at the current estimates.
{%- endif %}
{%- for line in e.update %}
        {{ line }}
{%- endfor %}
{%- endif %}
{%- if v.gap.is_some() %}
        // The phase at rest, the knock or the flank plan, and the motor's loop (s: its error).
{%- endif %}
{%- for line in v.law %}
        {{ line }}
{%- endfor %}
        let {% if v.limit.is_some() || v.estimator.is_some() %}mut {% endif %}u = num / den;
        if !(u.is_finite() && s.is_finite()) {
            self.faults |= FAULT_NONFINITE_OUTPUT;
{%- if let Some(e) = v.estimator %}
            // The filter{% if v.gap.is_some() %}s take{% else %} of u takes{% endif %} the u applied.
            u = {% if v.fault_hold %}self.u_last{% else %}{{ v.zero }}{% endif %};
{%- for line in e.applied %}
            {{ line }}
{%- endfor %}
            return u;
{%- else %}
            return {% if v.fault_hold %}self.u_last{% else %}{{ v.zero }}{% endif %};
{%- endif %}
        }
{%- match v.limit %}
{%- when Some(limit) %}
        let frozen = u.abs() > {{ limit }};
        if frozen {
            u = u.clamp(-{{ limit }}, {{ limit }});
            self.faults |= FAULT_SATURATED;
{%- if let Some(n) = v.saturation_samples %}
            if self.saturated <= {{ n }} {
                self.saturated += 1;
            }
            if self.saturated > {{ n }} {
                self.faults |= FAULT_SATURATED_LONG;
            }
        } else {
            self.saturated = 0;
{%- endif %}
        }
{%- when None %}
{%- endmatch %}
{%- if let Some((n, width)) = v.layer_fault %}
        if s.abs() > {{ width }} {
            if self.off_layer <= {{ n }} {
                self.off_layer += 1;
            }
            if self.off_layer > {{ n }} {
                self.faults |= FAULT_OFF_LAYER_LONG;
            }
        } else {
            self.off_layer = 0;
        }
{%- endif %}
        self.s = s;
        self.u_last = u;
{%- if let Some(e) = v.estimator %}
{%- for line in e.applied %}
        {{ line }}
{%- endfor %}
{%- endif %}
{%- if v.has_adaptation %}
{%- if v.limit.is_some() %}
        if !frozen {
{%- for line in v.adaptation %}
            {{ line }}
{%- endfor %}
{%- call commit(v, "            ") %}{% endcall %}
        }
{%- else %}
{%- for line in v.adaptation %}
        {{ line }}
{%- endfor %}
{%- call commit(v, "        ") %}{% endcall %}
{%- endif %}
{%- endif %}
        u
    }
}
{%- if let Some(rf) = v.reference_filter %}

/// The reference filter: the set-point r in, w = (w, w', ..., w^({{ v.n }})) out, for
/// [`{{ v.struct_name }}::step`] (all {{ v.n_plus_1 }} poles at -bandwidth, exact for r held over each
/// sample).
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceFilter {
    q: [{{ v.real }}; {{ v.n_plus_1 }}],
}

impl Default for ReferenceFilter {
    fn default() -> Self {
        Self::new()
    }
}

impl ReferenceFilter {
    /// At rest at 0.
    pub const fn new() -> Self {
        ReferenceFilter {
            q: [{{ v.zero }}; {{ v.n_plus_1 }}],
        }
    }

    /// One sample: returns this sample's w (from the set-points before it), then takes `r`.
    #[allow(clippy::approx_constant)]
    pub fn step(&mut self, r: {{ v.real }}) -> [{{ v.real }}; {{ v.n_plus_1 }}] {
        let w = self.q;
{%- for line in rf %}
        {{ line }}
{%- endfor %}
        w
    }
{%- if let Some(rb) = v.reference_rebase %}

    /// Moves the set-point's frame: from the next sample on, `r` is given less `shift`, and w
    /// comes less `shift`.
    pub fn rebase(&mut self, shift: {{ v.real }}) {
{%- for line in rb %}
        {{ line }}
{%- endfor %}
    }
{%- endif %}
}
{%- endif %}
{%- if v.needs_clamp %}

/// `v` clamped to [lo, hi]; a NaN, which lies nowhere in the box, goes to `lo`.
#[inline]
fn project(v: {{ v.real }}, lo: {{ v.real }}, hi: {{ v.real }}) -> {{ v.real }} {
    if v.is_nan() || v < lo {
        lo
    } else if v > hi {
        hi
    } else {
        v
    }
}
{%- endif %}
{%- if v.uses_tanh %}
{%- if v.is_f32 %}

{% include "rust/tanh_f32.rs" %}
{%- else %}

{% include "rust/tanh_f64.rs" %}
{%- endif %}
{%- endif %}
