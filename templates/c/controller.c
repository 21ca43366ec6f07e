{%- macro commit(v, pad) %}
{%- if !v.commit.is_empty() %}
{{ pad }}/* The updated estimates are committed only when all are finite. */
{{ pad }}if ({% for c in v.commit_checked %}{% if !loop.first %}
{{ pad }}    && {% endif %}({{ v.prefix }}_finite({{ c }}) != 0){% endfor %}) {
{%- for line in v.commit %}
{{ pad }}    {{ line }}
{%- endfor %}
{{ pad }}} else {
{{ pad }}    st->faults |= {{ v.upper }}_FAULT_NONFINITE_ESTIMATE;
{{ pad }}}
{%- endif %}
{%- endmacro -%}
/* {{ v.provenance }} */
/* Adaptive sliding-mode tracking controller for model `{{ v.prefix }}` ({{ v.real }}); see {{ v.prefix }}.h. */
#include "{{ v.prefix }}.h"
{%- if v.needs_math %}
#include <math.h>
{%- endif %}

/* Nonzero iff v is neither NaN nor infinite (v - v is NaN exactly then). */
static int {{ v.prefix }}_finite({{ v.real }} v)
{
    return (v - v) == {{ v.zero }};
}
{%- if v.needs_clamp %}

/* v clamped to [lo, hi]; a NaN, which lies nowhere in the box, goes to lo. */
static {{ v.real }} {{ v.prefix }}_clamp({{ v.real }} v, {{ v.real }} lo, {{ v.real }} hi)
{
    {{ v.real }} r = v;
    if (!(r >= lo)) {
        r = lo;
    }
    if (r > hi) {
        r = hi;
    }
    return r;
}
{%- endif %}

void {{ v.prefix }}_init({{ v.prefix }}_state *st)
{
{%- for e in v.estimates %}
    st->rho[{{ e.index }}] = {{ e.initial }}; /* {{ e.name }} */
{%- endfor %}
{%- if v.m == 0 %}
    st->rho[0] = {{ v.zero }}; /* unused: no estimates */
{%- endif %}
    st->s = {{ v.zero }};
    st->u_last = {{ v.zero }};
    st->faults = 0u;
{%- if v.saturation_samples.is_some() %}
    st->saturated = 0u;
{%- endif %}
{%- if v.layer_fault.is_some() %}
    st->off_layer = 0u;
{%- endif %}
{%- if let Some(g) = v.gap %}
{%- for value in g %}
    st->gap[{{ loop.index0 }}] = {{ value }};
{%- endfor %}
    st->started = 0u;
{%- else if let Some(e) = v.estimator %}
{%- for i in 0..e.order %}
{%- if e.held %}
    st->xs[{{ i }}] = {{ v.zero }};
{%- else %}
    st->eta[{{ i }}] = {{ v.zero }};
    st->lambda[{{ i }}] = {{ v.zero }};
{%- endif %}
{%- endfor %}
{%- if e.y_prev %}
    st->y_prev = {{ v.zero }};
{%- endif %}
    st->u_prev = {{ v.zero }};
{%- if e.second %}
    st->y2_offset = {{ v.zero }};
{%- endif %}
{%- for j in 0..e.reading_stages %}
    st->zd[{{ j }}] = {{ v.zero }};
{%- endfor %}
{%- if e.reading_stages > 0 %}
    st->y_read = {{ v.zero }};
{%- endif %}
    st->started = 0u;
{%- endif %}
}

{% if v.estimator.is_some() -%}
{{ v.real }} {{ v.prefix }}_step({{ v.prefix }}_state *st, const {{ v.real }} w[{{ v.n_plus_1 }}], const {{ v.real }} meas[{{ v.inputs }}])
{%- else -%}
{{ v.real }} {{ v.prefix }}_step({{ v.prefix }}_state *st, const {{ v.real }} w[{{ v.n_plus_1 }}], const {{ v.real }} x[{{ v.n }}])
{%- endif %}
{
    st->faults = 0u;
    if (!({{ finite_inputs }})) {
        st->faults |= {{ v.upper }}_FAULT_NONFINITE_INPUT;
        return {% if v.fault_hold %}st->u_last{% else %}{{ v.zero }}{% endif %};
    }
{%- if let Some(z) = v.zero_filter %}
    /* The reference the law tracks, wz = w / q(s): the series of 1 / q(s) on w. */
{%- for line in z.update %}
    {{ line }}
{%- endfor %}
{%- endif %}
{%- if let Some(e) = v.estimator %}
    /* The filters start {% if v.gap.is_some() %}at the first readings{% else %}at rest at the first reading{% endif %}. */
    if (st->started == 0u) {
{%- for line in e.start %}
        {{ line }}
{%- endfor %}
        st->started = 1u;
    }
{%- if v.gap.is_some() %}
    /* The motor's filter and the load's take the readings. */
{%- else %}
    /* The K-filters over the last sample{% if e.reading_stages > 0 %} (fed the reading through 1 / q(s), the compensated zeros){% endif %}, and the state estimate at the current estimates. */
{%- endif %}
{%- for line in e.update %}
    {{ line }}
{%- endfor %}
{%- endif %}
{%- if v.gap.is_some() %}
    /* The phase at rest, the knock or the flank plan, and the motor's loop (s: its error). */
{%- endif %}
{%- for line in v.law %}
    {{ line }}
{%- endfor %}
    {{ v.real }} u = num / den;
    if (!({{ v.prefix }}_finite(u) && {{ v.prefix }}_finite(s))) {
        st->faults |= {{ v.upper }}_FAULT_NONFINITE_OUTPUT;
{%- if let Some(e) = v.estimator %}
        /* The filter{% if v.gap.is_some() %}s take{% else %} of u takes{% endif %} the u applied. */
        u = {% if v.fault_hold %}st->u_last{% else %}{{ v.zero }}{% endif %};
{%- for line in e.applied %}
        {{ line }}
{%- endfor %}
        return u;
{%- else %}
        return {% if v.fault_hold %}st->u_last{% else %}{{ v.zero }}{% endif %};
{%- endif %}
    }
{%- match v.limit %}
{%- when Some(limit) %}
{%- if v.has_adaptation %}
    int frozen = 0;
{%- endif %}
    if ((u > {{ limit }}) || (u < -{{ limit }})) {
        u = (u > {{ limit }}) ? {{ limit }} : -{{ limit }};
{%- if v.has_adaptation %}
        frozen = 1;
{%- endif %}
        st->faults |= {{ v.upper }}_FAULT_SATURATED;
{%- if let Some(n) = v.saturation_samples %}
        if (st->saturated <= {{ n }}u) {
            st->saturated += 1u;
        }
        if (st->saturated > {{ n }}u) {
            st->faults |= {{ v.upper }}_FAULT_SATURATED_LONG;
        }
    } else {
        st->saturated = 0u;
{%- endif %}
    }
{%- when None %}
{%- endmatch %}
{%- if let Some((n, width)) = v.layer_fault %}
    if ((s > {{ width }}) || (s < -{{ width }})) {
        if (st->off_layer <= {{ n }}u) {
            st->off_layer += 1u;
        }
        if (st->off_layer > {{ n }}u) {
            st->faults |= {{ v.upper }}_FAULT_OFF_LAYER_LONG;
        }
    } else {
        st->off_layer = 0u;
    }
{%- endif %}
    st->s = s;
    st->u_last = u;
{%- if let Some(e) = v.estimator %}
{%- for line in e.applied %}
    {{ line }}
{%- endfor %}
{%- endif %}
{%- if v.has_adaptation %}
{%- if v.limit.is_some() %}
    if (!frozen) {
{%- for line in v.adaptation %}
        {{ line }}
{%- endfor %}
{%- call commit(v, "        ") %}{% endcall %}
    }
{%- else %}
{%- for line in v.adaptation %}
    {{ line }}
{%- endfor %}
{%- call commit(v, "    ") %}{% endcall %}
{%- endif %}
{%- endif %}
    return u;
}

const {{ v.real }} *{{ v.prefix }}_estimates(const {{ v.prefix }}_state *st)
{
    return st->rho;
}

uint32_t {{ v.prefix }}_faults(const {{ v.prefix }}_state *st)
{
    return st->faults;
}

{{ v.real }} {{ v.prefix }}_surface(const {{ v.prefix }}_state *st)
{
    return st->s;
}
{%- if let Some(rb) = v.rebase %}

void {{ v.prefix }}_rebase({{ v.prefix }}_state *st, const {{ v.real }} shift[{{ v.inputs }}])
{
{%- for line in rb %}
    {{ line }}
{%- endfor %}
}
{%- endif %}
{%- if let Some(rf) = v.reference_filter %}

void {{ v.prefix }}_reference_init({{ v.prefix }}_reference_state *st)
{
{%- for i in 0..v.n_plus_1 %}
    st->q[{{ i }}] = {{ v.zero }};
{%- endfor %}
}

void {{ v.prefix }}_reference_step({{ v.prefix }}_reference_state *st, {{ v.real }} r, {{ v.real }} w[{{ v.n_plus_1 }}])
{
{%- for i in 0..v.n_plus_1 %}
    w[{{ i }}] = st->q[{{ i }}];
{%- endfor %}
{%- for line in rf %}
    {{ line }}
{%- endfor %}
}
{%- if let Some(rb) = v.reference_rebase %}

void {{ v.prefix }}_reference_rebase({{ v.prefix }}_reference_state *st, {{ v.real }} shift)
{
{%- for line in rb %}
    {{ line }}
{%- endfor %}
}
{%- endif %}
{%- endif %}
