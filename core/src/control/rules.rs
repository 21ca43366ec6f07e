//! The design's rules and checks, one function per part of the design (docs/method.md,
//! sections 3.1 and 3.5): the surface and its poles against the sample time, the train's
//! elastic modes, the switching term from the disturbance, and the sampled loop over the
//! parameter box. Each pushes located errors, warnings and the rationale of what it chose.

use super::physical::{round3, sig};
use super::{
    Choice, LAYER_SAMPLES, MAX_POLE_SAMPLE_PRODUCT, MIN_POLE_SAMPLE_PRODUCT, SWITCHING_MARGIN,
    coefficients_from_poles, disturbance_bound, err, is_hurwitz, roots, sampled_loop_radius,
};
use crate::model::{ControllerSpec, Disturbance, Model, ModelError, Surface};
use crate::reduce::NormalForm;
use std::collections::BTreeMap;

/// What the design's parts report: located errors and warnings, and the rationale.
#[derive(Default)]
pub(super) struct Notes {
    pub(super) errors: Vec<ModelError>,
    pub(super) warnings: Vec<ModelError>,
    pub(super) rationale: Vec<Choice>,
    /// A trial of a remedy ([`super::design`] run again with one key changed): a refusal
    /// skips its hints, whose searches cost many loops and whose text no one reads.
    pub(super) trial: bool,
}

/// The surface coefficients a1..a(n-1): from the bandwidth, the poles or as given.
pub(super) fn surface(
    model: &Model,
    spec: &ControllerSpec,
    n: usize,
    surface_key: &str,
    notes: &mut Notes,
) -> Vec<f64> {
    match &spec.surface.value {
        Surface::Bandwidth(b) => {
            let poles = vec![-b; n - 1];
            notes.rationale.push(Choice::new(
                "surface poles",
                format!("{} x {}", n - 1, sig(-b)),
                "n-1 poles at -bandwidth (controller.bandwidth): on s = 0, e decays like (d/dt + bandwidth)^(n-1) e = 0",
            ));
            coefficients_from_poles(&poles)
        }
        Surface::Poles(p) => {
            if p.len() != n - 1 {
                notes.errors.push(err(
                    model,
                    spec.surface.loc,
                    surface_key,
                    format!(
                        "the order is {n}, so the surface needs {} poles, not {}",
                        n - 1,
                        p.len()
                    ),
                ));
            }
            if let Some(bad) = p.iter().find(|x| x.is_nan() || **x >= 0.0) {
                notes.errors.push(err(
                    model,
                    spec.surface.loc,
                    surface_key,
                    format!("pole {bad} is not in the open left half-plane; every pole must be negative (give complex poles as coefficients)"),
                ));
            }
            notes.rationale.push(Choice::new(
                "surface poles",
                p.iter().map(|x| sig(*x)).collect::<Vec<_>>().join(", "),
                "given (controller.surface.poles)",
            ));
            coefficients_from_poles(p)
        }
        Surface::Coefficients(a) => {
            if a.len() != n - 1 {
                notes.errors.push(err(
                    model,
                    spec.surface.loc,
                    surface_key,
                    format!(
                        "the order is {n}, so the surface needs {} coefficients a1..a{}, not {}",
                        n - 1,
                        n - 1,
                        a.len()
                    ),
                ));
            } else if let Some(why) = hurwitz_problem(a) {
                notes
                    .errors
                    .push(err(model, spec.surface.loc, surface_key, why));
            }
            notes.rationale.push(Choice::new(
                "surface coefficients",
                a.iter().map(|x| sig(*x)).collect::<Vec<_>>().join(", "),
                "given (controller.surface.coefficients)",
            ));
            a.clone()
        }
    }
}

/// The surface's poles against the sample time (too fast to follow, too slow to converge);
/// returns the design motion's frequency: the bandwidth, or the slowest pole of a given surface.
pub(super) fn pole_checks(
    model: &Model,
    spec: &ControllerSpec,
    n: usize,
    surface: &[f64],
    surface_key: &str,
    notes: &mut Notes,
) -> f64 {
    let ts = spec.sample_time.value;
    // A bandwidth places every pole at -bandwidth (its expanded coefficients may overflow).
    let speeds: Vec<f64> = match &spec.surface.value {
        Surface::Bandwidth(b) => vec![*b; n.saturating_sub(1)],
        _ => roots(surface)
            .iter()
            .map(|(re, im)| re.hypot(*im))
            .collect(),
    };
    let fastest = speeds.iter().copied().fold(0.0, f64::max);
    let slowest = speeds.iter().copied().fold(f64::INFINITY, f64::min);
    if notes.errors.is_empty() && ts > 0.0 && fastest * ts > MAX_POLE_SAMPLE_PRODUCT {
        notes.errors.push(err(
            model,
            spec.surface.loc,
            surface_key,
            format!(
                "the fastest surface pole, {fastest:.6e} rad/s, is too fast for the sample time {ts} s \
                 (|p| Ts = {:.3e} > {MAX_POLE_SAMPLE_PRODUCT}): the sampled loop cannot follow it; \
                 use poles slower than {:.6e} rad/s or a shorter sample time",
                fastest * ts,
                MAX_POLE_SAMPLE_PRODUCT / ts
            ),
        ));
    }
    if notes.errors.is_empty() && ts > 0.0 && n > 1 && slowest * ts < MIN_POLE_SAMPLE_PRODUCT {
        notes.errors.push(err(
            model,
            spec.surface.loc,
            surface_key,
            format!(
                "the slowest surface pole, {slowest:.6e} rad/s, is too slow for the sample time {ts} s \
                 (|p| Ts = {:.3e} < {MIN_POLE_SAMPLE_PRODUCT:e}): the error would take more than a \
                 million samples per time constant to decay; use poles faster than {:.6e} rad/s",
                slowest * ts,
                MIN_POLE_SAMPLE_PRODUCT / ts
            ),
        ));
    }
    match &spec.surface.value {
        Surface::Bandwidth(b) => *b,
        _ if n > 1 => slowest,
        _ => 1.0 / (20.0 * ts),
    }
}

/// The train's elastic modes against the Nyquist frequency (an error) and the bandwidth (a
/// warning).
pub(super) fn mode_checks(
    model: &Model,
    modes: Option<(f64, f64)>,
    spec: &ControllerSpec,
    bandwidth: f64,
    surface_key: &str,
    notes: &mut Notes,
) {
    let ts = spec.sample_time.value;
    if matches!(
        model.plant,
        crate::model::Plant::Train(_) | crate::model::Plant::Equations(_)
    ) && ts > 0.0
        && let Some((lo, hi)) = modes
    {
        let nyquist = std::f64::consts::PI / ts;
        if hi > nyquist {
            notes.errors.push(err(
                model,
                spec.sample_time.loc,
                "controller.sample_time",
                format!(
                    "the train's fastest elastic mode, {hi:.6e} rad/s over the parameter ranges, is \
                     above the Nyquist frequency pi/Ts = {nyquist:.6e} rad/s: the sampled law cannot \
                     see it; use a sample time below {:.6e} s",
                    std::f64::consts::PI / hi
                ),
            ));
        } else if lo < bandwidth {
            notes.warnings.push(err(
                model,
                spec.surface.loc,
                surface_key,
                format!(
                    "the train's slowest elastic mode, {lo:.6e} rad/s over the parameter ranges, is \
                     inside the tracking bandwidth {bandwidth:.6e} rad/s: the law cancels the \
                     resonance with the model's numbers instead of staying below it, so tracking \
                     near that frequency rests on the model; run `gearforge sweep` over the \
                     parameter ranges"
                ),
            ));
        }
        notes.rationale.push(Choice::new(
            "elastic modes",
            format!("{} .. {} rad/s", sig(lo), sig(hi)),
            format!(
                "over the parameter box; Nyquist pi/Ts = {} rad/s",
                sig(nyquist)
            ),
        ));
    }
}

/// The smallest |z| / bandwidth at which `controller.zeros: neglect` is accepted: the dropped
/// factor prod (1 - s / z) then shifts the phase by at most atan(0.1), 5.7 degrees, per zero
/// at the bandwidth.
pub const MIN_ZERO_BANDWIDTHS: f64 = 10.0;

/// The zeros of y / u (damped couplings, an output inside the chain): refused without
/// `controller.zeros`, and with `neglect` only when every zero is at least
/// [`MIN_ZERO_BANDWIDTHS`] bandwidths from the origin; the rationale states the phase the
/// reduced form gives up, at most sum_k asin(w / |z_k|) at a frequency w below every |z_k|.
/// The magnitudes of a damper's zero come from its interval over the box; those of the
/// sub-chain beyond an inner output from its roots at the nominal parameters and at every
/// corner of the box (their stability is proven by the derivation, their distance sampled).
pub(super) fn zero_checks(
    model: &Model,
    nf: &NormalForm,
    spec: &ControllerSpec,
    bandwidth: f64,
    modes: Option<(f64, f64)>,
    notes: &mut Notes,
) {
    // The smallest |z| of each zero over the box (a pair of complex roots counts twice).
    let mut magnitudes: Vec<f64> = nf.zeros.iter().map(|z| -z.interval.hi()).collect();
    let mut listed: Vec<String> = nf
        .zeros
        .iter()
        .map(|z| {
            format!(
                "{} at z = {} in [{}, {}] rad/s (nominal {})",
                z.coupling,
                z.expr,
                sig(z.interval.lo()),
                sig(z.interval.hi()),
                sig(z.nominal)
            )
        })
        .collect();
    if let Some(internal) = &nf.internal {
        let degree = internal.exact.len().saturating_sub(1);
        let mut nearest = vec![f64::INFINITY; degree];
        let mut nominal_roots = Vec::new();
        for (i, point) in super::physical::parameter_points(model).iter().enumerate() {
            let value = |s: &str| point.get(s).copied();
            let c: Vec<f64> = internal
                .exact
                .iter()
                .map(|f| nf.eval_exact(f, &value))
                .collect();
            let Some(lead) = c.last().copied().filter(|l| *l != 0.0 && l.is_finite()) else {
                continue;
            };
            // `roots` takes the monic polynomial's lower coefficients, the constant first.
            let monic: Vec<f64> = c[..degree].iter().map(|x| x / lead).collect();
            let mut mags: Vec<f64> = super::roots(&monic)
                .iter()
                .map(|(re, im)| re.hypot(*im))
                .collect();
            mags.sort_by(f64::total_cmp);
            for (n, m) in nearest.iter_mut().zip(&mags) {
                *n = n.min(*m);
            }
            if i == 0 {
                nominal_roots = super::roots(&monic);
            }
        }
        magnitudes.extend(nearest);
        listed.push(format!(
            "the part of the chain beyond the output ({}) held at the output: {} zero{} at {} rad/s (nominal), proven stable over the box by Kharitonov's theorem",
            internal.bodies.join(", "),
            degree,
            if degree == 1 { "" } else { "s" },
            nominal_roots
                .iter()
                .map(|(re, im)| if *im == 0.0 {
                    sig(*re)
                } else {
                    format!("{} {} {}i", sig(*re), if *im < 0.0 { "-" } else { "+" }, sig(im.abs()))
                })
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    let Some(nearest) = magnitudes.iter().copied().min_by(f64::total_cmp) else {
        if let Some(z) = &spec.zeros {
            notes.warnings.push(err(
                model,
                z.loc,
                "controller.zeros",
                "y / u has no zeros (no damped coupling between the input and the output, the output at the far end): `zeros` has no effect",
            ));
        }
        return;
    };
    // The phase of prod (1 - j w / z) at w is at most sum asin(w / |z|) for w below every |z|.
    let phase = |w: f64| -> f64 {
        magnitudes
            .iter()
            .map(|m| (w / m).min(1.0).asin().to_degrees())
            .sum()
    };
    let ratio = nearest / bandwidth;
    let at_mode = modes.map_or(String::new(), |(_, hi)| {
        if hi < nearest {
            format!(
                " and {:.1} deg at the fastest elastic mode ({} rad/s)",
                phase(hi),
                sig(hi)
            )
        } else {
            format!(
                ", and the fastest elastic mode ({} rad/s) lies beyond the nearest zero",
                sig(hi)
            )
        }
    });
    let cost = format!("{:.2} deg at the bandwidth{at_mode}", phase(bandwidth));
    let r = nf.relative_degree();
    let n = nf.order;
    let count = nf.zero_count();
    let (loc, key) = match nf.zeros.first() {
        Some(z) => (z.loc, z.key.clone()),
        None => match &model.plant {
            crate::model::Plant::Train(t) => (t.output.loc, "train.output".to_owned()),
            _ => (model.name.loc, "train".to_owned()),
        },
    };
    match &spec.zeros {
        None => {
            let offer = if ratio >= MIN_ZERO_BANDWIDTHS {
                format!(
                    "the nearest zero lies {ratio:.0} x beyond the bandwidth, so `controller.zeros: neglect` designs on the reduced form (the poles and the static gain kept, the zeros dropped), which shifts the phase of y / u by at most {cost}; `controller.zeros: compensate` also passes the reference through the inverse of the nominal zeros, so that y itself tracks w"
                )
            } else {
                format!(
                    "the nearest zero is only {ratio:.1} x the bandwidth, too close to neglect (`controller.zeros: neglect` needs {MIN_ZERO_BANDWIDTHS} x); `controller.zeros: compensate` designs on the reduced form and passes the reference through the inverse of the nominal zeros, so that y itself tracks w"
                )
            };
            notes.errors.push(err(
                model,
                loc,
                &key,
                format!(
                    "y / u has {count} zero{}: {}; the internal dynamics are stable over the whole parameter box, and the relative degree is {r} < {n}. The law is designed on the normal form (5), which has no zeros: say how to treat them; {offer}",
                    if count == 1 { "" } else { "s" },
                    listed.join("; ")
                ),
            ));
        }
        Some(z) if z.value == crate::model::ZeroHandling::Compensate => {
            notes.rationale.push(Choice::new(
                "zeros (compensated)",
                format!("{count}, nearest |z| {} rad/s (relative degree {r} < {n})", sig(nearest)),
                format!(
                    "controller.zeros: compensate; {}. The law is designed on the reduced form (theta_f exact, theta_g = the numerator at s = 0) and tracks w / q(s), q(s) = N(s) / N(0) at the nominal parameters, so that y tracks w: exactly at the nominal zeros, and elsewhere in the box off by (q(s) / q_nominal(s) - 1) w. Neglecting them instead would shift the phase of y / u by up to {cost}",
                    listed.join("; ")
                ),
            ));
        }
        Some(z) if ratio < MIN_ZERO_BANDWIDTHS => notes.errors.push(err(
            model,
            z.loc,
            "controller.zeros",
            format!(
                "the nearest zero of y / u ({}) is only {ratio:.1} x the bandwidth {} rad/s; neglecting it would shift the phase by {cost}, and `neglect` needs {MIN_ZERO_BANDWIDTHS} x: lower the bandwidth, or use `controller.zeros: compensate`",
                listed.join("; "),
                sig(bandwidth)
            ),
        )),
        Some(_) => notes.rationale.push(Choice::new(
            "zeros (neglected)",
            format!("{count}, nearest |z| {} rad/s (relative degree {r} < {n})", sig(nearest)),
            format!(
                "controller.zeros: neglect; {}. The law is designed on the reduced form (theta_f exact, theta_g = the numerator at s = 0). The nearest zero lies {ratio:.0} x beyond the bandwidth (at least {MIN_ZERO_BANDWIDTHS} x), and dropping the zeros shifts the phase of y / u by at most {cost}; the scenarios on the physical train carry the zeros",
                listed.join("; ")
            ),
        )),
    }
}

/// The switching term's numbers.
pub(super) struct Switched {
    /// beta.
    pub(super) beta: f64,
    /// The boundary-layer width (1 for sign).
    pub(super) width: f64,
    /// The layer the adaptation sees: phi, or the chatter amplitude beta Ts of sign.
    pub(super) layer: f64,
    /// delta_d, the disturbance bound in normal-form units.
    pub(super) delta: f64,
}

/// delta_d, beta and the boundary layer, given or chosen, with their checks.
pub(super) fn switching(
    model: &Model,
    nf: &NormalForm,
    spec: &ControllerSpec,
    disturbance: &Disturbance,
    surface: &[f64],
    notes: &mut Notes,
) -> Switched {
    let ts = spec.sample_time.value;
    let (delta, delta_rule) = disturbance_bound(model, nf, disturbance);
    notes
        .rationale
        .push(Choice::new("delta_d", sig(delta), delta_rule.clone()));
    if !delta.is_finite() {
        notes.errors.push(err(
            model,
            model.name.loc,
            "disturbance",
            format!(
                "the disturbance bound in normal-form units is not finite ({}): {delta_rule}",
                sig(delta)
            ),
        ));
    }
    let sw = &spec.switching;
    let (beta, beta_loc, beta_key) = match (&sw.gain, &sw.margin) {
        (Some(g), _) => {
            notes.rationale.push(Choice::new(
                "beta",
                sig(g.value),
                "given (controller.switching.gain)",
            ));
            (g.value, g.loc, "controller.switching.gain")
        }
        (None, m) => {
            let margin = m.as_ref().map_or(SWITCHING_MARGIN, |m| m.value);
            let loc = m.as_ref().map_or(spec.loc, |m| m.loc);
            notes.rationale.push(Choice::new(
                "beta",
                sig(round3(margin * delta)),
                format!("{margin} x delta_d (controller.switching.margin, default {SWITCHING_MARGIN}): V' <= -(beta - delta_d)|s|"),
            ));
            if delta <= 0.0 {
                notes.errors.push(err(
                    model,
                    loc,
                    "controller.switching",
                    "the disturbance bound is 0, so beta = margin x delta_d would be 0; give a positive disturbance or `switching.gain`",
                ));
            }
            (round3(margin * delta), loc, "controller.switching.margin")
        }
    };
    if delta.is_finite() && !beta.is_finite() {
        notes.errors.push(err(
            model,
            beta_loc,
            beta_key,
            format!(
                "beta = margin x delta_d overflows ({}); give a smaller margin",
                sig(beta)
            ),
        ));
    }
    if sw.gain.is_some() && (beta.is_nan() || beta <= delta) {
        notes.errors.push(err(
            model,
            beta_loc,
            beta_key,
            format!("beta = {beta} must exceed the disturbance bound delta_d = {} ({}), or V' <= -(beta - delta_d)|s| fails", sig(delta), disturbance_key(disturbance)),
        ));
    }
    let width = if sw.function.needs_width() {
        match &sw.width {
            Some(w) => {
                notes.rationale.push(Choice::new(
                    "boundary layer phi",
                    sig(w.value),
                    "given (controller.switching.width)",
                ));
                if ts > 0.0 && w.value < beta * ts / 2.0 {
                    notes.errors.push(err(
                        model,
                        w.loc,
                        "controller.switching.width",
                        format!(
                            "the boundary layer {} is thinner than beta Ts / 2 = {}: inside it the sampled \
                             surface is multiplied by 1 - Ts beta / phi = {:.3} per sample, so it oscillates \
                             and the loop chatters at about beta Ts; use a width of at least {} \
                             (the design's choice is {LAYER_SAMPLES} beta Ts = {})",
                            sig(w.value),
                            sig(beta * ts / 2.0),
                            1.0 - ts * beta / w.value,
                            sig(beta * ts / 2.0),
                            sig(LAYER_SAMPLES * beta * ts)
                        ),
                    ));
                }
                w.value
            }
            None => {
                let w = round3(LAYER_SAMPLES * beta * ts);
                notes.rationale.push(Choice::new(
                    "boundary layer phi",
                    sig(w),
                    format!("{LAYER_SAMPLES} x beta x Ts: inside the layer s contracts by 1 - Ts beta / phi = {} per sample, no chatter", 1.0 - 1.0 / LAYER_SAMPLES),
                ));
                w
            }
        }
    } else {
        notes.rationale.push(Choice::new(
            "switching",
            "sign",
            "given (controller.switching.function): the sampled law chatters at about beta Ts",
        ));
        1.0
    };
    let layer = if sw.function.needs_width() {
        width
    } else {
        beta * ts
    };
    if let Some(a1) = surface.first().filter(|a| **a > 0.0)
        && beta > 0.0
    {
        notes.rationale.push(Choice::new(
            "steady |e| under delta_d",
            format!(
                "{} {}",
                sig(layer * delta / (beta * a1)),
                model.output_motion().position()
            ),
            "inside the layer |s| <= phi delta_d / beta, and a steady s leaves e = s / a1: raise the bandwidth or shorten Ts to tighten it",
        ));
    }
    Switched {
        beta,
        width,
        layer,
        delta,
    }
}

/// The sampled loop inside the boundary layer (estimates where the controller starts them, u
/// held over T_s) must be
/// stable on the nominal train and at every corner of the parameter box: a loop that is
/// unstable with frozen estimates somewhere in the box diverges there (the adaptation is far too
/// slow to rescue it), so the design does not hold over the box. The error names the point and
/// the bandwidths (same sample time) or sample times that would pass.
pub(super) fn sampled_loop_check(
    (model, nf): (&Model, &crate::reduce::NormalForm),
    (points, coefficients): super::estimated_loop::AtPoints,
    spec: &crate::model::ControllerSpec,
    (surface, slope, bandwidth): (&[f64], f64, f64),
    (est_f, est_g, estimates): (&[f64], f64, &str),
    modes: Option<(f64, f64)>,
    notes: &mut Notes,
) {
    let ts = spec.sample_time.value;
    let n = surface.len() + 1;
    let omega = modes.map_or(bandwidth, |(_, hi)| hi.max(bandwidth));
    // The worst point (index, spectral radius) for a surface, layer slope and sample time.
    let worst = |surface: &[f64], slope: f64, ts: f64| {
        state_loop_worst(coefficients, (surface, slope), (est_f, est_g), ts, omega)
    };
    let (at, radius) = worst(surface, slope, ts);
    notes.rationale.push(Choice::new(
        "sampled loop",
        format!("largest spectral radius {radius:.6} over {} points", points.len()),
        format!("inside the layer, estimates {estimates}, u held over Ts, at the nominal parameters and every corner of the box: below 1 is stable"),
    ));
    if radius < 1.0 {
        return;
    }
    let place = point_place(model, &points[at], at);
    // What would pass: other bandwidths at this sample time (when the design places the
    // poles), or shorter sample times (when it also chooses the layer, slope = 1 / (2 Ts)).
    // A remedy's trial skips the searches: its hints are not read.
    let hints = if notes.trial {
        vec![TRIAL_HINT.to_owned()]
    } else {
        let chosen_layer = spec.switching.width.is_none();
        let mut hints = Vec::new();
        if matches!(spec.surface.value, Surface::Bandwidth(_)) && n > 1 {
            // Slower and faster, up to what the sample time allows: a faster loop can dominate
            // the nominal estimates' mismatch that a slower one cannot.
            let passing: Vec<String> = bandwidth_candidates(bandwidth, ts)
                .filter(|b| worst(&coefficients_from_poles(&vec![-b; n - 1]), slope, ts).1 < 1.0)
                .map(|b| format!("{b}"))
                .collect();
            if !passing.is_empty() {
                hints.push(format!(
                    "bandwidths that pass: {} rad/s",
                    passing.join(", ")
                ));
            }
        }
        if let Some(t) = (1..=SAMPLE_TIME_HALVINGS)
            .map(|k| ts / f64::from(1u32 << k))
            .find(|t| {
                let slope = if chosen_layer { slope * ts / t } else { slope };
                worst(surface, slope, *t).1 < 1.0
            })
        {
            hints.push(format!("a sample time of {t:.3e} s passes"));
        }
        if hints.is_empty() {
            // The widest box about nominal over which this loop passes; share 0, the nominal
            // train alone: whether narrowing further could help at all.
            let narrowed = |shares: &[f64]| {
                shares.iter().find_map(|share| {
                    let (points, ranges) = super::physical::narrowed_points(model, *share);
                    let at = super::physical::coefficients_over(nf, &points)?;
                    let r = state_loop_worst(&at, (surface, slope), (est_f, est_g), ts, omega).1;
                    (r < 1.0).then_some((*share, ranges))
                })
            };
            hints.push(match narrowed(&super::estimated_loop::RANGE_SHARES) {
                Some((share, ranges)) => format!(
                    "narrow the parameter ranges: at {} % of their width about nominal ({}) it \
                     passes",
                    round3(100.0 * share),
                    ranges.join(", ")
                ),
                None if narrowed(&[0.0]).is_some() => narrow_further(),
                None => nothing_passes(
                    bandwidth,
                    ts,
                    matches!(spec.surface.value, Surface::Bandwidth(_)) && n > 1,
                ),
            });
        }
        hints
    };
    notes.errors.push(err(
        model,
        spec.sample_time.loc,
        "controller.sample_time",
        format!(
            "the sampled loop is unstable {place}: inside the boundary layer, with the estimates \
             {estimates} and u held over Ts = {ts} s, it has an eigenvalue of modulus {radius:.4} >= 1, \
             so the design does not hold there (the train's modes reach {omega:.4e} rad/s); {}",
            hints.join("; ")
        ),
    ));
}

/// The end of a refusal's hint where a box narrowed to a tenth of its width about nominal
/// still fails but the nominal train alone passes.
pub(super) fn narrow_further() -> String {
    format!(
        "narrow the parameter ranges below {} % of their width about nominal (the nominal \
         train alone passes)",
        round3(
            100.0
                * super::estimated_loop::RANGE_SHARES
                    .iter()
                    .fold(1.0, |a: f64, b| a.min(*b))
        )
    )
}

/// The end of a refusal's hint where nothing the design tries passes, not even the nominal
/// train alone: what it tried (the
/// bandwidths of [`BANDWIDTH_HINTS`] whose poles fit the sample time `ts`, when the design
/// places the poles, the sample times down to `ts` / 256, the box narrowed to
/// [`super::estimated_loop::RANGE_SHARES`] of its width about nominal), so that the user
/// does not narrow a box that cannot help.
pub(super) fn nothing_passes(bandwidth: f64, ts: f64, bandwidths: bool) -> String {
    let tried: Vec<String> = bandwidth_candidates(bandwidth, ts)
        .map(|b| b.to_string())
        .collect();
    let shares: Vec<String> = super::estimated_loop::RANGE_SHARES
        .iter()
        .map(|s| round3(100.0 * s).to_string())
        .collect();
    format!(
        "nothing the design tries passes: {}no sample time down to {:.3e} s, and no box \
         narrowed to {} % of its width about nominal, nor the nominal train alone",
        if bandwidths && !tried.is_empty() {
            format!("no bandwidth of {} rad/s, ", tried.join(", "))
        } else {
            String::new()
        },
        ts / f64::from(1u32 << SAMPLE_TIME_HALVINGS),
        shares.join(", ")
    )
}

/// How many times a refused loop's hint halves the sample time (down to T_s / 256), and a
/// refused design's remedy with it.
pub(super) const SAMPLE_TIME_HALVINGS: u32 = 8;

/// What a remedy's trial puts where a refusal's hints would be ([`Notes::trial`]).
pub(super) const TRIAL_HINT: &str = "(a trial: no hints)";

/// The bandwidths a refused loop's hint tries, from `bandwidth` by [`BANDWIDTH_HINTS`]
/// (rounded to three digits), those whose poles fit the sample time `ts`.
pub(super) fn bandwidth_candidates(bandwidth: f64, ts: f64) -> impl Iterator<Item = f64> {
    BANDWIDTH_HINTS
        .iter()
        .map(move |k| round3(bandwidth * k))
        .filter(move |b| b * ts <= MAX_POLE_SAMPLE_PRODUCT)
}

/// The bandwidths, as multiples of the given one, that a refused sampled loop tries for its
/// hint (those whose poles fit the sample time).
pub(super) const BANDWIDTH_HINTS: [f64; 15] = [
    0.125, 0.25, 0.35, 0.5, 0.7, 1.4, 2.0, 2.8, 4.0, 5.6, 8.0, 11.0, 16.0, 22.0, 32.0,
];

/// Where a [`parameter_points`] point is, for messages: the nominal train (index 0) or the
/// corner with its values of the unknown parameters.
pub(super) fn point_place(model: &Model, point: &BTreeMap<String, f64>, index: usize) -> String {
    if index == 0 {
        return "on the nominal train".to_owned();
    }
    let v: Vec<String> = model
        .parameters
        .iter()
        .filter(|(_, p)| !p.is_known())
        .map(|(k, _)| format!("{k} = {}", point[k]))
        .collect();
    format!("at the corner {} of the parameter box", v.join(", "))
}

/// The worst point of the sampled loop on the exact state ([`sampled_loop_radius`]) over the
/// train's `coefficients` at the nominal point and every corner of the box, the estimates at
/// `est` (the controller's start): (its index, its spectral radius; a NaN counts as infinite).
pub(super) fn state_loop_worst(
    coefficients: &[(Vec<f64>, f64)],
    (surface, slope): (&[f64], f64),
    (est_f, est_g): (&[f64], f64),
    ts: f64,
    omega: f64,
) -> (usize, f64) {
    coefficients
        .iter()
        .enumerate()
        .map(|(i, (f, g))| {
            let r = sampled_loop_radius(surface, slope, ts, f, *g, est_f, est_g, omega);
            (i, if r.is_nan() { f64::INFINITY } else { r })
        })
        .fold((0, 0.0), |acc, x| if x.1 > acc.1 { x } else { acc })
}

/// The key that gave delta_d, for messages.
fn disturbance_key(d: &Disturbance) -> &'static str {
    match d {
        Disturbance::Bound(_) => "disturbance.bound",
        Disturbance::Torques(_) => "from the disturbance torques",
    }
}

/// A root as `re` or `re+imi`.
/// Why the surface polynomial with lower coefficients `a` is not Hurwitz, if it is not (the
/// loader and the design give the same message).
pub(crate) fn hurwitz_problem(a: &[f64]) -> Option<String> {
    if is_hurwitz(a) {
        return None;
    }
    let r: Vec<String> = roots(a).iter().map(|&(re, im)| show_root(re, im)).collect();
    Some(format!(
        "p(lambda) is not Hurwitz: its roots are {}; every root must have a negative real part",
        r.join(", ")
    ))
}

pub(super) fn show_root(re: f64, im: f64) -> String {
    if im.abs() < 1e-12 {
        format!("{re:.6}")
    } else {
        format!("{re:.6}{im:+.6}i")
    }
}
