/* {{ v.provenance }} */
/*
{%- if v.gap.is_some() %}
 * Gap-planning controller for model `{{ v.prefix }}` (`controller.backlash: plan`), {{ v.real }}.
 * Call {{ v.prefix }}_step once per sample period of {{ v.sample_time }} s with w = (w, w', ..., w^({{ v.n }})), the load's
 * reference, and the encoder readings meas[0] = the load's angle y ({{ v.unit }}) and meas[1] = the
 * motor's angle (rad); hold the returned u until the next sample.
 * The motor is placed on the flank of the gap the load's torque presses (a quintic crosses the
 * gap where that torque changes sign) and follows that plan in a collocated loop on a Kalman
 * filter of the motor's reading; at rest a filter of the free load watches it coast, and a
 * planned knock of the motor's flank stops it at w (gearforge's docs/method.md 3.7). The
 * plan's state is `gap` ({{ v.prefix }}_init sets it); the estimates{{ v.estimate_list }} are the adaptive law's,
 * which this step does not run.
{%- else %}
 * Adaptive sliding-mode tracking controller for model `{{ v.prefix }}`: order {{ v.n }}, {{ v.m }} estimate{{ v.plural }}{{ v.estimate_list }}, {{ v.real }}.
 * Call {{ v.prefix }}_step once per sample period of {{ v.sample_time }} s with w = (w, w', ..., w^({{ v.n }}))
{%- endif %}
{%- if v.gap.is_some() %}
{%- else if let Some(e) = v.estimator %}
 * and the sensor reading meas[0] = y ({{ v.unit }}){% if e.second %} and the second sensor's meas[1] (rad){% endif %}; hold the returned u until the next sample.
{%- if e.reading_stages > 0 %}
 * The state x = (y~, y~', ..., y~^({{ v.n_minus_1 }})) of the reduced output y~ = y / q(s) (the
 * {% if e.reading_stages == 1 %}zero{% else %}{{ e.reading_stages }} zeros{% endif %} divided out) is estimated inside the step by K-filters of order {{ e.order }} fed
 * with y through the nominal 1 / q(s) and the u applied (their poles are in the design below).
{%- if e.reading_pairs > 0 %}
 * 1 / q(s) inverts the lightly damped pair{% if e.reading_pairs > 1 %}s{% endif %} of zeros with poles damped to {{ e.pair_damping }} (the same series to first order).
{%- endif %}
{%- else if e.second %}
 * The state x = (y, y', ..., y^({{ v.n_minus_1 }})) is estimated inside the step by the Kalman filter
 * (order {{ e.order }}) of the nominal train fed with both readings and the u applied (its poles are
 * in the design below).
{%- else %}
 * The state x = (y, y', ..., y^({{ v.n_minus_1 }})) is estimated inside the step by K-filters of
 * order {{ e.order }} fed with y and the u applied (their poles are in the design below).
{%- endif %}
{%- if e.held %}
 * The estimates are held at their start (the design's box for them is a point), so the filters
 * are realised as one filter whose state is the estimate itself.
{%- endif %}
{%- if e.second %}
 * Each sample it takes y, then the second reading by its difference from the estimate's image
 * through the nominal train (the map and the gain are in the design below).
{%- endif %}
{%- else if let Some(z) = v.zero_filter %}
 * and the measured x = (y~, y~', ..., y~^({{ v.n_minus_1 }})), the state of the reduced form this
 * design is made for: y~ = (N(0) / N(s)) y, the output with its {% if z.zeros == 1 %}zero{% else %}{{ z.zeros }} zeros{% endif %} divided out;
 * not y's own derivatives, which beyond the relative degree depend on u. The step passes w
 * through 1 / q(s), q(s) = N(s) / N(0) at the nominal parameters (the series of 1 / q(s) on
 * w .. w^({{ v.n }})), and tracks that with y~, so that y itself tracks w
 * (`controller.zeros: compensate`, gearforge's docs/method.md 2.4).
 * Hold the returned u until the next sample.
{%- else if v.reduced %}
 * and the measured x = (y~, y~', ..., y~^({{ v.n_minus_1 }})), the state of the reduced form this
 * design is made for: y~ = (N(0) / N(s)) y, the output with its neglected zeros divided out
 * (`controller.zeros: neglect`, gearforge's docs/method.md 2.4); not y's own derivatives, which
 * beyond the relative degree depend on u. Hold the returned u until the next sample.
{%- else %}
 * and the measured x = (y, y', ..., y^({{ v.n_minus_1 }})); hold the returned u until the next sample.
{%- endif %}
 * No heap, no recursion, no globals: all state is in {{ v.prefix }}_state.
{%- if !v.design_notes.is_empty() %}
 * The design (`gearforge design` prints the rule behind each number):
{%- for line in v.design_notes %}
 *   {{ line }}
{%- endfor %}
{%- endif %}
 * Compile without floating-point contraction (e.g. -ffp-contract=off; the default for -std=c99)
 * to reproduce the reference controller bit for bit: {{ v.prefix }}.mk has the flags.
 */
#ifndef {{ v.upper }}_CONTROLLER_H
#define {{ v.upper }}_CONTROLLER_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* The order n of the normal form: {% if v.estimator.is_some() %}w has n + 1 entries{% else %}x has n entries, w has n + 1{% endif %}. */
#define {{ v.upper }}_ORDER {{ v.n }}
/* The length of the measurement {{ v.prefix }}_step takes: {% if let Some(e) = v.estimator %}{% if e.second || v.gap.is_some() %}the two sensor readings{% else %}the one sensor reading y{% endif %}{% else %}the state x{% endif %}. */
#define {{ v.upper }}_INPUTS {{ v.inputs }}
/* The number of adapted estimates. */
#define {{ v.upper }}_ESTIMATES {{ v.m }}
/* Fault flag: an input was NaN or infinite; {% if v.fault_hold %}the last good u{% else %}0{% endif %} was returned, nothing updated. */
#define {{ v.upper }}_FAULT_NONFINITE_INPUT 1u
/* Fault flag: the computed u or s was not finite; {% if v.fault_hold %}the last good u{% else %}0{% endif %} was returned, {% if v.estimator.is_some() %}the estimates and s not updated (the filters took the reading and that u){% else %}nothing updated{% endif %}. */
#define {{ v.upper }}_FAULT_NONFINITE_OUTPUT 2u
/* Status flag: u was clamped to the actuator limit{% if !v.gap.is_some() %}; the adaptation was frozen{% endif %}. */
#define {{ v.upper }}_FAULT_SATURATED 4u
{%- if !v.commit.is_empty() %}
/* Fault flag: an updated estimate was not finite; u was applied, the estimates were kept. */
#define {{ v.upper }}_FAULT_NONFINITE_ESTIMATE 16u
{%- endif %}
{%- if let Some(n) = v.saturation_samples %}
/* Fault flag: u has been clamped on more than {{ n }} consecutive samples. */
#define {{ v.upper }}_FAULT_SATURATED_LONG 8u
{%- endif %}
{%- if let Some((n, _)) = v.layer_fault %}
/* Fault flag: |s| has exceeded the boundary layer on more than {{ n }} consecutive samples (the
   law no longer slides). */
#define {{ v.upper }}_FAULT_OFF_LAYER_LONG 32u
{%- endif %}

/* The controller state; initialise it with {{ v.prefix }}_init. */
typedef struct {{ v.prefix }}_state {
    /* The estimates{{ v.estimate_list }}. */
    {{ v.real }} rho[{{ m_alloc }}];
    /* {% if v.gap.is_some() %}The motor's position error (rad) of the last good step{% else %}The sliding surface of the last good step{% endif %}. */
    {{ v.real }} s;
    /* The last good u (0 before the first). */
    {{ v.real }} u_last;
    /* The fault flags of the last step. */
    uint32_t faults;
{%- if v.saturation_samples.is_some() %}
    /* Consecutive samples with u clamped (counted up to the limit + 1). */
    uint32_t saturated;
{%- endif %}
{%- if v.layer_fault.is_some() %}
    /* Consecutive samples with |s| outside the layer (counted up to the limit + 1). */
    uint32_t off_layer;
{%- endif %}
{%- if let Some(g) = v.gap %}
    /* The gap plan: the motor's filter (angle, velocity, torque), the flank sigma, the
       crossing's flanks and its sample count, the load's filter and its covariance, whether a
       flank is pressed, the phase at rest, its clocks, the knock and its gain. */
    {{ v.real }} gap[{{ g.len() }}];
    /* Nonzero once the filters have seen a reading. */
    uint32_t started;
{%- else if let Some(e) = v.estimator %}
{%- if e.held %}
    /* The K-filters at the held estimates, one filter of the estimate, time-scaled: its
       deviation from the reading, its derivatives over omega^i, and the disturbance's part. */
    {{ v.real }} xs[{{ e.order }}];
{%- else %}
    /* The K-filters of y and of u. */
    {{ v.real }} eta[{{ e.order }}];
    {{ v.real }} lambda[{{ e.order }}];
{%- endif %}
{%- if e.y_prev %}
    /* The last reading and the last u applied. */
    {{ v.real }} y_prev;
{%- else %}
    /* The last u applied. */
{%- endif %}
    {{ v.real }} u_prev;
{%- if e.second %}
    /* The second reading less the first's image at the first sample. */
    {{ v.real }} y2_offset;
{%- endif %}
{%- if e.reading_stages > 0 %}
    /* The reading through 1 / q(s) (the compensated zeros): each stage's deviation from its
       input, and the last raw reading. */
    {{ v.real }} zd[{{ e.reading_stages }}];
    {{ v.real }} y_read;
{%- endif %}
    /* Nonzero once the filters have seen a reading. */
    uint32_t started;
{%- endif %}
} {{ v.prefix }}_state;

/* Restores the initial state: initial estimates, s = 0, u_last = 0, no faults{% if v.estimator.is_some() %}, filters at rest{% endif %}. */
void {{ v.prefix }}_init({{ v.prefix }}_state *st);

/* One sample: returns u. */
{%- if v.estimator.is_some() %}
{{ v.real }} {{ v.prefix }}_step({{ v.prefix }}_state *st, const {{ v.real }} w[{{ v.n_plus_1 }}], const {{ v.real }} meas[{{ v.inputs }}]);
{%- else %}
{{ v.real }} {{ v.prefix }}_step({{ v.prefix }}_state *st, const {{ v.real }} w[{{ v.n_plus_1 }}], const {{ v.real }} x[{{ v.n }}]);
{%- endif %}

/* The {{ v.m }} current estimate{{ v.plural }}. */
const {{ v.real }} *{{ v.prefix }}_estimates(const {{ v.prefix }}_state *st);

/* The fault flags of the last step ({{ v.upper }}_FAULT_*). */
uint32_t {{ v.prefix }}_faults(const {{ v.prefix }}_state *st);

/* {% if v.gap.is_some() %}The motor's position error of the last good step (the gap plan's s){% else %}The sliding surface s of the last good step{% endif %}. */
{{ v.real }} {{ v.prefix }}_surface(const {{ v.prefix }}_state *st);
{%- if v.rebase.is_some() %}

/* Moves the frame of the readings, between two steps: from the next step on, meas[i] is
{%- if v.linear %}
 * given less shift[i] and w[0] less shift[0] (the law is the same in any frame: no spring
 * holds this train to ground). Firmware on a long track calls it to keep the positions it
 * hands over small, so that {{ v.real }} resolves them: {% if v.is_f32 %}an f32 position of 100 m has steps of 7.6e-6 m{% else %}f64 resolves 1e-9 m up to 8e6 m{% endif %}. Shift by
 * whole counts of the scale{% else %}
 * given less shift[i] and w[0] less shift[0] (the law is the same in any frame: this train
 * turns freely). Firmware that counts turns calls it to keep the angles it hands over small,
 * so that {{ v.real }} resolves them: {% if v.is_f32 %}an f32 angle of 1e4 rad has steps of 1e-3 rad{% else %}f64 resolves 1e-9 rad up to 1e7 rad{% endif %}. Shift by whole
 * counts of the encoder, a turn or a few at a time{% if v.is_f32 %} (the shift itself is a float: 2 pi is
 * exact to 1.7e-7 rad){% endif %}{% endif %}{% if v.reference_filter.is_some() %}, and move the reference filter's frame with it ({{ v.prefix }}_reference_rebase){% endif %}. */
void {{ v.prefix }}_rebase({{ v.prefix }}_state *st, const {{ v.real }} shift[{{ v.inputs }}]);
{%- endif %}
{%- if v.reference_filter.is_some() %}

/* The reference filter: the set-point r in, w = (w, w', ..., w^({{ v.n }})) out, for
 * {{ v.prefix }}_step (all {{ v.n_plus_1 }} poles at -bandwidth, exact for r held over each sample). */
typedef struct {{ v.prefix }}_reference_state {
    /* w, w', ..., w^({{ v.n }}) of the next sample. */
    {{ v.real }} q[{{ v.n_plus_1 }}];
} {{ v.prefix }}_reference_state;

/* At rest at 0 (initialise it with the drive at rest at 0). */
void {{ v.prefix }}_reference_init({{ v.prefix }}_reference_state *st);

/* One sample: writes this sample's w (from the set-points before it), then takes r. */
void {{ v.prefix }}_reference_step({{ v.prefix }}_reference_state *st, {{ v.real }} r, {{ v.real }} w[{{ v.n_plus_1 }}]);
{%- if v.reference_rebase.is_some() %}

/* Moves the set-point's frame: from the next sample on, r is given less shift, and w comes
 * less shift. */
void {{ v.prefix }}_reference_rebase({{ v.prefix }}_reference_state *st, {{ v.real }} shift);
{%- endif %}
{%- endif %}

#ifdef __cplusplus
}
#endif

#endif /* {{ v.upper }}_CONTROLLER_H */
