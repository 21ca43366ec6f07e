//! The sampled loop with the state estimator in it (docs/method.md, section 3.6): the linear
//! check of 3.5 closes the loop on the exact state; with sensors the law runs on the
//! estimator's x-hat, exact only at the true coefficients while the estimator runs at the
//! estimates. Inside the layer the loop of train, estimator and law is linear; its matrix is
//! formed column by column from the estimator's own update, at the nominal parameters and every
//! corner of the box, the estimates where the controller starts them.
//!
//! - K-filters: the default disturbance pole moves to the first faster candidate that keeps the
//!   loop stable everywhere; a given one that does not is refused, with the poles (or the
//!   bandwidths) that pass.
//! - The nominal observer: a warning where its loop is unstable (it is the comparison method).

use super::adaptation::offset_coefficients;
use super::backlash::GapPoints;
use super::jitter;
use super::kfilter::{self, KFilter, chain_sum};
use super::physical::{gelfand_radius, layer_gain, round3, scaled_companion};
use super::rules::{self, Notes};
use super::second_reading::{self, SecondReading};
use super::zero_filter::{ReadingStage, ReadingState, ZeroFactor, read, reading_stages};
use super::{
    Choice, ESTIMATOR_BANDWIDTHS, Estimate, EstimatorDesign, Observer, coefficients_from_poles,
    design_observer, err, error_radius, sig,
};
use crate::model::{ControllerSpec, EstimatorKind, Model, Sensor, Surface};
use crate::reduce::NormalForm;
use std::collections::BTreeMap;

/// What the loop checks need of the design so far.
pub(super) struct LoopContext<'a> {
    pub(super) model: &'a Model,
    pub(super) nf: &'a NormalForm,
    pub(super) spec: &'a ControllerSpec,
    /// The surface and the layer's slope beta / phi; `None` without a layer (sign switching) or
    /// where the design already failed: nothing is then checked.
    pub(super) layer: Option<(&'a [f64], f64)>,
    /// The tracking bandwidth (rad/s).
    pub(super) bandwidth: f64,
    /// The train's elastic modes over the box (lowest, highest; rad/s).
    pub(super) modes: Option<(f64, f64)>,
    /// The sample time (s).
    pub(super) ts: f64,
    /// The estimates and their regressors: where the controller starts.
    pub(super) estimates: &'a [Estimate],
    pub(super) regressor: &'a [Vec<f64>],
    pub(super) input_regressor: &'a [f64],
    /// theta_f, theta_g at those estimates.
    pub(super) start: (&'a [f64], f64),
    /// Whether the estimates are projected onto their box.
    pub(super) projection: bool,
    /// The nominal point and every corner of the box, with the train's coefficients at each
    /// (`None` when one does not evaluate: the other checks say why, and nothing is checked).
    pub(super) at_points: Option<AtPoints<'a>>,
    /// What the sensor reads at those points, and how the estimator is fed it.
    pub(super) reading: ReadingPath<'a>,
    /// The declared backlash's points, where the loop with the filters is checked too
    /// ([`gap_checked`]).
    pub(super) gap: Option<&'a GapPoints>,
}

/// The reading the estimator is fed, for the loop checks: with a damper's zero the train's
/// reading y is not the reduced state's first entry, and with `controller.zeros: compensate`
/// it passes through 1 / q(s) at the nominal zeros first.
#[derive(Clone, Copy)]
pub(super) struct ReadingPath<'a> {
    /// y = sum_i q_i x_i at each of the points of `at_points`, in the same order (empty: y = x1
    /// everywhere).
    pub(super) maps: &'a [Vec<f64>],
    /// The factors of the nominal q(s) whose 1 / q(s) filters the reading (empty: none).
    pub(super) compensated: &'a [ZeroFactor],
    /// A second sensor: what the filters correct their estimate by, and what it reads at each
    /// of the points (its true map, y_2 = sum_i m_i x_i).
    pub(super) second: Option<(&'a SecondReading, &'a [Vec<f64>])>,
}

/// The shares of each unknown's range, about nominal, that a refusal's hint tries in turn
/// where no bandwidth or sample time helps.
pub const RANGE_SHARES: [f64; 3] = [0.5, 0.25, 0.1];

/// Whether `adaptation.initial` moves an estimate away from nominal.
fn moved_start(estimates: &[Estimate]) -> bool {
    estimates.iter().any(|e| e.initial != e.nominal)
}

/// Where the estimates start, for messages: "at nominal" or "at their initial values".
pub(super) fn estimates_at(estimates: &[Estimate]) -> &'static str {
    if moved_start(estimates) {
        "at their initial values"
    } else {
        "at nominal"
    }
}

/// The estimator of `sensor` (`controller.estimator.kind`), with the loop checks of this module;
/// `delta` the disturbance bound (normal-form units). With the K-filters, also the estimates'
/// projection box where [`estimate_box`] narrows it. `None` when refused (the error is in
/// `notes`).
pub(super) fn estimator(
    cx: &LoopContext,
    sensor: &Sensor,
    delta: f64,
    notes: &mut Notes,
) -> Option<(EstimatorDesign, Option<EstimateBox>)> {
    let (model, nf, spec) = (cx.model, cx.nf, cx.spec);
    // The filters model a train without zeros; the anti-resonances of the part beyond an
    // inner output dominate what its sensor reads (a motor encoder on a collocated train
    // tracked this way lost its loop), so they are refused unless the reading is fed through
    // their 1 / q(s) (`controller.zeros: compensate`).
    if let Some(z) = &nf.internal
        && cx.reading.compensated.is_empty()
    {
        notes.errors.push(err(
            model,
            sensor.body.loc,
            "sensors",
            format!(
                "the estimator models y / u without zeros, and `{}` inside the chain sees the anti-resonances of the part beyond it ({}): the K-filters would estimate the wrong state; set `controller.zeros: compensate` (the reading is then fed through the nominal 1 / q(s)), measure the far end of the chain, or simulate without `sensors` (the state given)",
                sensor.body.value,
                z.bodies.join(", ")
            ),
        ));
        return None;
    }
    let q = sensor.resolution();
    let from = &sensor.body.value;
    let designed = match spec.estimator.kind {
        EstimatorKind::KFilter => kfilter(cx, sensor, (delta, q), notes).map(|k| {
            let narrowed = estimate_box(cx, &k, notes);
            (EstimatorDesign::KFilter(k), narrowed)
        }),
        EstimatorKind::Observer => {
            let bw = spec
                .estimator
                .bandwidth
                .unwrap_or(ESTIMATOR_BANDWIDTHS * cx.bandwidth);
            design_observer(nf, bw, cx.ts, q)
                .map(|o| {
                    observer_check(cx, &o, sensor, notes);
                    notes.rationale.push(Choice::new(
                        "estimator",
                        format!(
                            "observer at {} rad/s, error radius {:.6}",
                            sig(bw),
                            error_radius(&o)
                        ),
                        format!(
                            "from `{from}` alone; every eigenvalue of the nominal estimation \
                             error at exp(-bandwidth Ts) (controller.estimator.bandwidth, \
                             default {ESTIMATOR_BANDWIDTHS} x the tracking bandwidth)"
                        ),
                    ));
                    (EstimatorDesign::Observer(o), None)
                })
                .ok_or_else(|| Some("the observer's numbers overflow f64".to_owned()))
        }
    };
    match designed {
        Ok(e) => Some(e),
        // Refused with its own error already.
        Err(None) => None,
        Err(Some(reason)) => {
            notes.errors.push(err(
                model,
                sensor.body.loc,
                "sensors",
                format!("no estimator can be designed from `{from}`: {reason}"),
            ));
            None
        }
    }
}

/// Designs the K-filters from `sensor` (its step `q`, rad) with the disturbance bound `delta`
/// (normal-form units), the loop with them checked over the box. `Err(None)` when refused with
/// an error already in `notes`, `Err(Some(reason))` when the filter itself cannot be designed.
pub(super) fn kfilter(
    cx: &LoopContext,
    sensor: &Sensor,
    (delta, q): (f64, f64),
    notes: &mut Notes,
) -> Result<KFilter, Option<String>> {
    let LoopContext {
        model,
        nf,
        spec,
        layer,
        bandwidth,
        modes,
        ts,
        start,
        ..
    } = *cx;
    let n = nf.order;
    let from = &sensor.body.value;
    let moved_start = moved_start(cx.estimates);
    let estimates_at = estimates_at(cx.estimates);
    let f: Vec<f64> = nf.theta_f.iter().map(|c| c.nominal).collect();
    let given = spec.estimator.disturbance_bandwidth.as_ref();
    // The noise factor given, or the sensor's own noise first.
    let given_scale = spec.estimator.noise_factor.as_ref();
    let scale0 = given_scale.map_or(1.0, |s| s.value);
    let second = cx.reading.second.map(|(s, _)| Box::new(s.clone()));
    let with_second = |k: KFilter| KFilter {
        second: second.clone(),
        ..k
    };
    let filter = |pole: Option<f64>, scale: f64| {
        kfilter::design(
            &f,
            nf.theta_g.nominal,
            delta,
            (q, scale),
            bandwidth,
            pole,
            ts,
        )
        .map(with_second)
    };
    // The loop with the filters in it, inside the layer over the box (only
    // where the law has a layer and the rest of the design holds).
    let omega = modes.map_or(bandwidth, |(_, hi)| hi.max(bandwidth));
    let at_points = cx.at_points;
    let gap = cx.gap.filter(|g| gap_checked(g, &cx.reading));
    // Over the box, and at the declared backlash's points `gap`.
    let worst_with_gap = |at: AtPoints,
                          reading: ReadingPath,
                          gap: Option<&GapPoints>,
                          k: &KFilter,
                          l: (&[f64], f64),
                          t: f64,
                          omega: f64|
     -> (String, f64) {
        let on_box = estimated_loop_worst(model, at, reading, k, l, start, t, omega);
        match gap.map(|g| gap_loop_worst(g, k, l, start, t, omega)) {
            Some(at_gap) if at_gap.1 > on_box.1 => at_gap,
            _ => on_box,
        }
    };
    let worst = |k: &KFilter| {
        layer
            .zip(at_points)
            .map(|(l, b)| worst_with_gap(b, cx.reading, gap, k, l, ts, omega))
    };
    let stable = |k: &KFilter| worst(k).is_none_or(|(_, r)| r < 1.0);
    // The disturbance poles, as multiples of the bandwidth, at which the loop with filters of
    // the noise factor `scale` is stable everywhere, in the order tried (`skip` left out).
    let passing_poles = |skip: Option<f64>, scale: f64| {
        let (filter, stable) = (&filter, &stable);
        kfilter::DISTURBANCE_POLE_CANDIDATES
            .iter()
            .map(|m| m * bandwidth)
            .filter(move |p| skip.is_none_or(|s| (p - s).abs() > 1e-9 * s))
            .filter_map(move |p| filter(Some(p), scale).ok().filter(stable).map(|k| (p, k)))
    };
    // The default first, faster ones where it leaves the loop unstable somewhere.
    let tried =
        |skip: Option<f64>| -> Vec<(f64, KFilter)> { passing_poles(skip, scale0).collect() };
    // Where no pole passes with the sensor's own noise: the first larger noise factor and pole
    // at which the loop is stable everywhere (the reading trusted less).
    let trusting_less = || -> Option<(f64, f64, KFilter)> {
        if given_scale.is_some() {
            return None;
        }
        kfilter::NOISE_SCALES[1..]
            .iter()
            .find_map(|sc| passing_poles(None, *sc).next().map(|(p, k)| (p, *sc, k)))
    };
    // Whether, at the points and coefficients `at` with the reading `reading` (and the gap's
    // points `gap`), at bandwidth `b` with the layer `l` (surface, slope), sample time `t` and
    // the modes' scale `omega`, the loop on the exact state and, for some candidate disturbance
    // pole and noise factor, the loop with the filters are stable at every point.
    let passes = |at: AtPoints,
                  reading: ReadingPath,
                  gap: Option<&GapPoints>,
                  b: f64,
                  l: (&[f64], f64),
                  t: f64,
                  omega: f64| {
        rules::state_loop_worst(at.1, l, start, t, omega).1 < 1.0
            && kfilter::NOISE_SCALES.iter().any(|sc| {
                kfilter::DISTURBANCE_POLE_CANDIDATES.iter().any(|m| {
                    let g = nf.theta_g.nominal;
                    kfilter::design(&f, g, delta, (q, *sc), b, Some(m * b), t)
                        .map(with_second)
                        .is_ok_and(|k| worst_with_gap(at, reading, gap, &k, l, t, omega).1 < 1.0)
                })
            })
    };
    // The same over the box.
    let both_pass = |b: f64, l: (&[f64], f64), t: f64, omega: f64| {
        at_points.is_some_and(|at| passes(at, cx.reading, gap, b, l, t, omega))
    };
    // With a bandwidth surface: the other bandwidths (the sampled loop's hint
    // list) at which both loops pass.
    let other_bandwidths = || -> Vec<String> {
        let Some((_, slope)) = layer else {
            return Vec::new();
        };
        if !matches!(spec.surface.value, Surface::Bandwidth(_)) || n < 2 {
            return Vec::new();
        }
        rules::bandwidth_candidates(bandwidth, ts)
            .filter(|b| *b != bandwidth)
            .filter(|b| {
                let surface = coefficients_from_poles(&vec![-b; n - 1]);
                let omega = modes.map_or(*b, |(_, hi)| hi.max(*b));
                both_pass(*b, (&surface, slope), ts, omega)
            })
            .map(|b| b.to_string())
            .collect()
    };
    // At this bandwidth: the first shorter sample time (T_s / 2 .. T_s / 256, the layer's slope
    // scaled with it where the design chose the layer) at which both loops pass.
    let shorter_sample_time = || -> Option<f64> {
        let (surface, slope) = layer?;
        let chosen_layer = spec.switching.width.is_none();
        (1..=rules::SAMPLE_TIME_HALVINGS)
            .map(|k| ts / f64::from(1u32 << k))
            .find(|t| {
                let l = (surface, if chosen_layer { slope * ts / t } else { slope });
                both_pass(bandwidth, l, *t, omega)
            })
    };
    // The widest of the box narrowed about nominal ([`RANGE_SHARES`] of each unknown's width)
    // over which both loops pass, for some noise factor and pole, and its ranges.
    // Share 0: the nominal train alone (whether narrowing further could help at all).
    let narrower_box = |shares: &[f64]| -> Option<(f64, Vec<String>)> {
        let l = layer?;
        shares.iter().find_map(|share| {
            let (points, ranges) = super::physical::narrowed_points(model, *share);
            let coefficients = super::physical::coefficients_over(nf, &points)?;
            let maps = super::zero_filter::reading_maps(nf, &points);
            let second_maps = cx
                .reading
                .second
                .map(|(s, _)| second_reading::maps_over(model, nf, &s.body, &points));
            let second = match (cx.reading.second, &second_maps) {
                (Some((s, _)), Some(Ok(m))) => Some((s, &m[..])),
                (None, _) => None,
                (Some(_), _) => return None,
            };
            let reading = ReadingPath {
                maps: &maps,
                compensated: cx.reading.compensated,
                second,
            };
            // The gap's points of the narrowed box, where the full box's are checked.
            let narrowed_gap = match gap {
                Some(_) => Some(
                    super::backlash::gap_points(model, nf, &points)
                        .ok()
                        .flatten()
                        .filter(|g| gap_checked(g, &reading))?,
                ),
                None => None,
            };
            passes(
                (&points, &coefficients),
                reading,
                narrowed_gap.as_ref(),
                bandwidth,
                l,
                ts,
                omega,
            )
            .then_some((*share, ranges))
        })
    };
    let show_poles = || {
        kfilter::DISTURBANCE_POLE_CANDIDATES
            .iter()
            .map(|m| m.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let show_scales = || {
        kfilter::NOISE_SCALES[1..]
            .iter()
            .map(|s| s.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let passing = |skip: Option<f64>| -> String {
        let p: Vec<String> = tried(skip)
            .iter()
            .map(|(p, _)| round3(*p).to_string())
            .collect();
        if p.is_empty() {
            let others = other_bandwidths();
            format!(
                "no disturbance pole of {} x the bandwidth passes{}; {}",
                show_poles(),
                if skip.is_none() {
                    format!(
                        ", with the sensor's noise as it is or raised {} x",
                        show_scales()
                    )
                } else {
                    String::new()
                },
                if moved_start {
                    "the estimates start away from nominal: start them nearer \
                     their nominal values (controller.adaptation.initial)"
                        .to_owned()
                } else {
                    let mut hints = Vec::new();
                    if !others.is_empty() {
                        hints.push(format!(
                            "bandwidths at which both loops pass: {} rad/s",
                            others.join(", ")
                        ));
                    }
                    if let Some(t) = shorter_sample_time() {
                        hints.push(format!(
                            "at this bandwidth a sample time of {t:.3e} s passes"
                        ));
                    }
                    if hints.is_empty() {
                        match narrower_box(&RANGE_SHARES) {
                            Some((share, ranges)) => format!(
                                "narrow the parameter ranges: at {} % of their width about \
                                 nominal ({}) both loops pass",
                                round3(100.0 * share),
                                ranges.join(", ")
                            ),
                            None if narrower_box(&[0.0]).is_some() => rules::narrow_further(),
                            None => rules::nothing_passes(
                                bandwidth,
                                ts,
                                matches!(spec.surface.value, Surface::Bandwidth(_)) && n >= 2,
                            ),
                        }
                    } else {
                        hints.join("; ")
                    }
                }
            )
        } else {
            format!("disturbance poles that pass: {} rad/s", p.join(", "))
        }
    };
    // A trial of a remedy skips the hint's searches.
    let trial = notes.trial;
    let hint = |skip: Option<f64>| {
        if trial {
            rules::TRIAL_HINT.to_owned()
        } else {
            passing(skip)
        }
    };
    let unstable = |k: &KFilter, pole: f64| {
        let (place, r) = worst(k).unwrap_or_default();
        format!(
            "with the K-filters' disturbance pole at {} rad/s the sampled loop is \
             unstable {place}: inside the boundary layer, with the estimates \
             {estimates_at} and the filters estimating the state from y, it has \
             an eigenvalue of modulus {r:.6} >= 1 (growth rate {} 1/s)",
            round3(pole),
            round3(r.ln() / ts)
        )
    };
    let chosen = match (filter(given.map(|b| b.value), scale0), given) {
        (Ok(k), _) if stable(&k) => Ok((k, None)),
        (Ok(k), Some(b)) => {
            notes.errors.push(err(
                model,
                b.loc,
                "controller.estimator.disturbance_bandwidth",
                format!("{}; {}", unstable(&k, b.value), hint(Some(b.value))),
            ));
            Err(None)
        }
        (Ok(k), None) => {
            let default = kfilter::DISTURBANCE_POLE_BANDWIDTHS * bandwidth;
            let found = tried(Some(default))
                .into_iter()
                .next()
                .map(|(p, k)| (p, scale0, k))
                .or_else(trusting_less);
            match found {
                Some((p, scale, faster)) => {
                    let (place, r) = worst(&k).unwrap_or_default();
                    Ok((faster, Some((p, scale, place, r))))
                }
                None => {
                    let (loc, key) = match given_scale {
                        Some(s) => (s.loc, "controller.estimator.noise_factor"),
                        None => (sensor.body.loc, "sensors"),
                    };
                    notes.errors.push(err(
                        model,
                        loc,
                        key,
                        format!("{}; {}", unstable(&k, default), hint(None)),
                    ));
                    Err(None)
                }
            }
        }
        (Err(e), _) => Err(Some(e)),
    };
    // u's jitter from the counts at each point of the box, and the first choice that leaves no
    // hum where the chosen one hums (the search only where the design chose the pole).
    let jitter_of = |k: &KFilter| jitter_over(cx, k, q, omega);
    let limit = spec.actuator_limit.as_ref().map_or(0.0, |l| l.value);
    let hum_of = |js: &[Option<jitter::Jitter>]| worst_hum(js, limit);
    let chosen = chosen.map(|(k, moved)| {
        let js = jitter_of(&k);
        let hum = hum_of(&js);
        let quieter = hum
            .filter(|_| given.is_none() && given_scale.is_none())
            .and_then(|_| {
                let default = kfilter::DISTURBANCE_POLE_BANDWIDTHS * bandwidth;
                kfilter::NOISE_SCALES.iter().find_map(|sc| {
                    std::iter::once(default)
                        .chain(
                            kfilter::DISTURBANCE_POLE_CANDIDATES
                                .iter()
                                .map(|m| m * bandwidth)
                                .filter(|p| (p - default).abs() > 1e-9 * default),
                        )
                        .find_map(|p| {
                            let k = filter(Some(p), *sc).ok().filter(stable)?;
                            let js = jitter_of(&k);
                            hum_of(&js).is_none().then_some((k, js))
                        })
                })
            });
        match (quieter, hum) {
            (Some((quiet, quiet_js)), Some(h)) => (quiet, moved, quiet_js, Some((k, h))),
            _ => (k, moved, js, None),
        }
    });
    match chosen {
        Err(e) => Err(e),
        Ok((k, moved, js, hummed)) => {
            let k = KFilter {
                travel: sensor.travel(),
                jitter: cx.at_points.filter(|_| !js.is_empty()).map(|(points, _)| {
                    Box::new(jitter::Forecast {
                        points: points
                            .iter()
                            .enumerate()
                            .map(|(i, p)| rules::point_place(model, p, i))
                            .zip(js.iter().cloned())
                            .collect(),
                        hum: worst_hum(&js, limit),
                        avoided: hummed.as_ref().map(|(_, h)| *h),
                    })
                }),
                ..k
            };
            let poles: Vec<String> = k
                .poles
                .iter()
                .map(|&(re, im)| rules::show_root(re, im))
                .collect();
            notes.rationale.push(Choice::new(
                "estimator",
                format!("kfilter, poles {}", poles.join(", ")),
                format!(
                    "from `{from}` {}: the steady-state Kalman poles of the nominal \
                     train (input torque of intensity delta_d against {}the sensor's \
                     step^2 / 12) and, for the absorbed disturbance, {}",
                    if k.second.is_some() {
                        "(with the second sensor the estimator is the Kalman filter of both \
                         readings, below, at this pole and noise factor)"
                    } else {
                        "alone"
                    },
                    if k.noise_scale == 1.0 {
                        String::new()
                    } else {
                        format!("{} x ", k.noise_scale)
                    },
                    match (given, moved) {
                        (Some(_), _) => "the pole given (controller.estimator.disturbance_bandwidth)".to_owned(),
                        (None, moved) if hummed.is_some() => format!(
                            "{} rad/s, {} x the bandwidth: {}u hummed with the filters first chosen (u jitter from the counts, below); these, the reading trusted {} x less than its step, are the first (noise factors {} in turn, the disturbance poles at each) that keep the loop stable at every point of the box and leave u without a hum",
                            round3(k.disturbance_pole),
                            round3(k.disturbance_pole / bandwidth),
                            match &moved {
                                Some((_, _, place, r)) => format!(
                                    "at the default {} x with the sensor's own noise the sampled loop with the filters is unstable {place} (modulus {r:.6}); ",
                                    kfilter::DISTURBANCE_POLE_BANDWIDTHS
                                ),
                                None => String::new(),
                            },
                            k.noise_scale,
                            kfilter::NOISE_SCALES.map(|s| s.to_string()).join(", "),
                        ),
                        (None, Some((p, scale, place, r))) if scale != 1.0 => format!(
                            "{} rad/s, {} x the bandwidth: with the sensor's own noise the sampled loop with the filters is unstable {place} at the default {} x (modulus {r:.6}) and at every disturbance pole of {} x; with the noise raised {scale} x (the reading trusted less, the Kalman poles slower) this pole is the first that keeps it stable at every point of the box (noise factors {} tried in turn)",
                            round3(p),
                            p / bandwidth,
                            kfilter::DISTURBANCE_POLE_BANDWIDTHS,
                            show_poles(),
                            show_scales(),
                        ),
                        (None, Some((p, _, place, r))) => format!(
                            "{} rad/s, {} x the bandwidth: at the default {} x the sampled loop with the filters is unstable {place} (modulus {r:.6}), and this is the first of {} x that keeps it stable at every point of the box (controller.estimator.disturbance_bandwidth)",
                            round3(p),
                            p / bandwidth,
                            kfilter::DISTURBANCE_POLE_BANDWIDTHS,
                            show_poles(),
                        ),
                        (None, None) => format!(
                            "{} x the bandwidth (controller.estimator.disturbance_bandwidth)",
                            kfilter::DISTURBANCE_POLE_BANDWIDTHS
                        ),
                    }
                ),
            ));
            if let Some((_, r)) = worst(&k) {
                notes.rationale.push(Choice::new(
                    "estimated loop",
                    format!("largest spectral radius {r:.6}"),
                    format!(
                        "the sampled loop with the {} in it (inside the layer, estimates {estimates_at}, u held over Ts), at the nominal parameters and every corner of the box{}: below 1 is stable",
                        if k.second.is_some() { "estimator of both readings" } else { "K-filters" },
                        if gap.is_some() {
                            ", and there with each backlashed coupling's stiffness at the shares of the `backlash` line"
                        } else {
                            ""
                        }
                    ),
                ));
            }
            // Where the jitter is loud, the first larger noise factor (the same disturbance
            // pole) that quiets it, for the warning's hint.
            let top = |js: &[Option<jitter::Jitter>]| {
                js.iter().flatten().map(|j| j.rms).fold(0.0, f64::max)
            };
            let quieter = (limit > 0.0 && top(&js) > jitter::LOUD * limit)
                .then(|| {
                    kfilter::NOISE_SCALES
                        .iter()
                        .filter(|sc| **sc > k.noise_scale)
                        .find_map(|sc| {
                            let q = filter(Some(k.disturbance_pole), *sc).ok().filter(stable)?;
                            let js = jitter_of(&q);
                            let rms = top(&js);
                            (hum_of(&js).is_none() && rms <= jitter::LOUD * limit)
                                .then_some((*sc, rms))
                        })
                })
                .flatten();
            jitter_notes(
                cx,
                sensor,
                &js,
                (hummed.as_ref(), quieter),
                (limit, k.noise_scale),
                notes,
            );
            Ok(k)
        }
    }
}

/// u's jitter from the sensors' counts ([`jitter::forecast`]) in the loop with the filters `kf`
/// at each point of the box (none where the law has no layer or the box was not checked), the
/// first sensor's step `q` and a second's from its reading.
fn jitter_over(cx: &LoopContext, kf: &KFilter, q: f64, omega: f64) -> Vec<Option<jitter::Jitter>> {
    let (Some((surface, slope)), Some((_, coefficients))) = (cx.layer, cx.at_points) else {
        return Vec::new();
    };
    let q2 = cx.reading.second.map_or(0.0, |(s, _)| s.resolution);
    if q == 0.0 && q2 == 0.0 {
        return Vec::new();
    }
    let stages = reading_stages(cx.reading.compensated, cx.ts);
    coefficients
        .iter()
        .enumerate()
        .map(|(i, (f, g))| {
            let map = cx.reading.maps.get(i).map_or(&[1.0][..], |m| &m[..]);
            let second = cx
                .reading
                .second
                .map(|(_, maps)| maps.get(i).map_or(&[][..], |m| &m[..]));
            let l = estimated_loop_matrix(
                kf,
                surface,
                slope,
                cx.ts,
                f,
                *g,
                cx.start.0,
                cx.start.1,
                omega,
                (map, &stages),
                second,
            )?;
            let readings: Vec<_> = l
                .readings
                .into_iter()
                .zip([q * q / 12.0, q2 * q2 / 12.0])
                .collect();
            jitter::forecast(&l.closed, &readings, l.u, cx.ts)
        })
        .collect()
}

/// The hint of a loud-jitter warning where no larger noise factor quiets it: which reading's
/// counts the jitter `j` (RMS `top`) comes from, and how much finer an encoder would bring it
/// to `target` with the filters kept (the variance from a reading scales with its step
/// squared, [`jitter::finer_by`]).
fn finer_hint(
    cx: &LoopContext,
    sensor: &Sensor,
    j: Option<&jitter::Jitter>,
    chosen: f64,
    (top, target): (f64, f64),
) -> String {
    let mut readings = vec![(sensor.body.value.as_str(), sensor.resolution())];
    if let Some((second, _)) = cx.reading.second {
        readings.push((second.body.as_str(), second.resolution));
    }
    let mut hint = format!(
        "no `controller.estimator.noise_factor` larger than the chosen {} (of {}) brings it \
         under {} % with the loop stable and quiet",
        chosen,
        kfilter::NOISE_SCALES.map(|s| s.to_string()).join(", "),
        round3(100.0 * jitter::LOUD)
    );
    let Some(j) = j.filter(|j| j.shares.len() == readings.len()) else {
        return hint + "; a finer encoder";
    };
    if readings.len() > 1 {
        let parts: Vec<String> = readings
            .iter()
            .zip(&j.shares)
            .map(|((body, _), share)| match 100.0 * share {
                p if p < 0.05 => format!("< 0.1 % from `{body}`'s counts"),
                p => format!("{p:.1} % from `{body}`'s counts"),
            })
            .collect();
        hint += &format!("; it comes {}", parts.join(" and "));
    }
    let finer: Vec<String> = readings
        .iter()
        .zip(&j.shares)
        .enumerate()
        .filter(|(_, ((_, step), _))| *step > 0.0)
        .filter_map(|(i, ((body, step), share))| {
            let f = jitter::finer_by(top, *share, target)?;
            // A scale given by its count's size is sized so; an encoder by its bits.
            if i == 0 && sensor.step.is_some() {
                return Some(format!(
                    "`{body}` at a step of {:.3e} {} ({} x finer)",
                    step / f,
                    cx.model.motion_of(body).position(),
                    round3(f)
                ));
            }
            let bits = (std::f64::consts::TAU / step * f).log2().ceil();
            Some(format!(
                "`{body}` at 2^{bits} counts per revolution ({} x finer)",
                round3(f)
            ))
        })
        .collect();
    hint + &if finer.is_empty() {
        "; no one encoder made finer brings it there with these filters".to_owned()
    } else {
        format!(
            "; with these filters {} brings it to {} %",
            finer.join(", or "),
            round3(100.0 * jitter::LOUD)
        )
    }
}

/// The filters the design chose first and their hum (the point's index and the mode), where
/// it chose others to avoid it.
type FirstHum = (KFilter, (usize, jitter::Mode));

/// The loudest hum over the points (index, mode) against the actuator's `limit` (none without
/// a limit: the hum's floor is a share of it).
fn worst_hum(js: &[Option<jitter::Jitter>], limit: f64) -> Option<(usize, jitter::Mode)> {
    if limit <= 0.0 {
        return None;
    }
    js.iter()
        .enumerate()
        .filter_map(|(i, j)| Some((i, j.as_ref()?.hum(limit)?)))
        .max_by(|a, b| a.1.amplitude.total_cmp(&b.1.amplitude))
}

/// A mode's description for the notes.
fn show_mode(m: &jitter::Mode, unit: &str) -> String {
    format!(
        "{} Hz mode (damping {}) carries {} % of the jitter, a tone of +-{} {unit}",
        round3(m.frequency),
        round3(m.damping),
        round3(100.0 * m.share),
        round3(m.amplitude)
    )
}

/// The rationale's line on u's jitter from the counts `js` with the chosen filters, how a hum
/// of the first choice `hummed` (its filters, the point and mode) was avoided, and the warning
/// where the chosen filters themselves hum.
fn jitter_notes(
    cx: &LoopContext,
    sensor: &Sensor,
    js: &[Option<jitter::Jitter>],
    (hummed, quieter): (Option<&FirstHum>, Option<(f64, f64)>),
    (limit, noise_scale): (f64, f64),
    notes: &mut Notes,
) {
    let Some(points) = cx.at_points.map(|(p, _)| p) else {
        return;
    };
    let rms: Vec<(usize, f64)> = js
        .iter()
        .enumerate()
        .filter_map(|(i, j)| Some((i, j.as_ref()?.rms)))
        .collect();
    let Some(&(worst, top)) = rms.iter().max_by(|a, b| a.1.total_cmp(&b.1)) else {
        return;
    };
    let place = |i: usize| rules::point_place(cx.model, &points[i], i);
    let un = cx.model.input_motion().effort();
    let nominal = rms.iter().find(|(i, _)| *i == 0).map(|(_, r)| *r);
    let kick = js
        .iter()
        .flatten()
        .map(|j| j.count_step)
        .fold(0.0, f64::max);
    let mut reason = "the sensors' rounding as white errors of step^2 / 12 on the readings, \
                      through the sampled loop with the filters inside the layer; a mode damped \
                      less than 0.1 whose band carries half of it is a hum where its tone \
                      reaches 0.1 % of the actuator's limit"
        .to_owned();
    if let Some((first, (at, m))) = hummed {
        reason += &format!(
            "; with the filters first chosen (disturbance pole {} rad/s, noise factor {}) the \
             loop's {} {}: a hum; these are the first (noise factors {} in turn, the \
             disturbance poles at each) without one",
            round3(first.disturbance_pole),
            first.noise_scale,
            show_mode(m, un),
            place(*at),
            kfilter::NOISE_SCALES.map(|s| s.to_string()).join(", ")
        );
    }
    notes.rationale.push(Choice::new(
        JITTER,
        match nominal {
            Some(n) if worst != 0 => format!(
                "RMS {} {un} at nominal, up to {} {}",
                sig(n),
                sig(top),
                place(worst)
            ),
            _ => format!("RMS {} {un} {}", sig(top), place(worst)),
        } + &format!(
            "; a change of one count moves u by up to {} {un}",
            sig(kick)
        ),
        reason,
    ));
    if limit > 0.0 && top > jitter::LOUD * limit {
        notes.warnings.push(err(
            cx.model,
            sensor.body.loc,
            "sensors",
            format!(
                "u jitters by {} {un} RMS {} from the sensors' counts alone, {} % of the \
                 actuator's limit (peaks of several times that): {}",
                sig(top),
                place(worst),
                round3(100.0 * top / limit),
                match quieter {
                    Some((factor, rms)) => format!(
                        "with `controller.estimator.noise_factor: {factor}` (the reading \
                         trusted less, tracking a little worse) it is {} {un}; or a finer \
                         encoder",
                        sig(rms)
                    ),
                    None => finer_hint(
                        cx,
                        sensor,
                        js[worst].as_ref(),
                        noise_scale,
                        (top, jitter::LOUD * limit)
                    ),
                }
            ),
        ));
    }
    if let Some((at, m)) = worst_hum(js, limit) {
        let est = &cx.spec.estimator;
        let (loc, key) = match (&est.noise_factor, &est.disturbance_bandwidth) {
            (Some(given), _) => (given.loc, "controller.estimator.noise_factor"),
            (None, Some(given)) => (given.loc, "controller.estimator.disturbance_bandwidth"),
            (None, None) => (sensor.body.loc, "sensors"),
        };
        notes.warnings.push(err(
            cx.model,
            loc,
            key,
            format!(
                "u hums {}: the loop's {} ({} % of the actuator's limit), from the sensors' \
                 counts alone; {}",
                place(at),
                show_mode(&m, cx.model.input_motion().effort()),
                round3(100.0 * m.amplitude / limit),
                if cx.spec.estimator.disturbance_bandwidth.is_some()
                    || cx.spec.estimator.noise_factor.is_some()
                {
                    "with the filters given (controller.estimator.disturbance_bandwidth, \
                     noise_factor); leave them to the design, which looks for filters without a \
                     hum"
                } else {
                    "no disturbance pole and noise factor the design tries removes it: a finer \
                     encoder, a narrower parameter box or a lower bandwidth"
                }
            ),
        ));
    }
}

/// The rationale's name for u's jitter from the counts.
pub const JITTER: &str = "u jitter from the counts";

/// The rationale's name for a projection box that [`estimate_box`] narrowed.
pub const NARROWED_ESTIMATE_BOX: &str = "estimate box (narrowed)";

/// The (lo, hi) of each estimate's projection box.
pub(super) type EstimateBox = Vec<(f64, f64)>;

/// How far the projection lets the estimates move from where they start, as fractions of the
/// distance to each end of their box, tried in turn by [`estimate_box`] (0: held at the start).
pub const ESTIMATE_BOX_FRACTIONS: [f64; 5] = [1.0, 0.5, 0.25, 0.125, 0.0];

/// The most estimates whose box corners [`estimate_box`] checks (2^m of them).
const MAX_BOX_ESTIMATES: usize = 10;

/// The projection box of the estimates, with the K-filters `kf` in the loop. From an encoder
/// the estimates do not identify the train, and they drift (a pan axis's 1/J estimate went
/// from nominal to 0.77 of it in 60 s on a nominal train, its box ending at 0.75): the loop is
/// checked with the estimates at every corner of their box as well as at the start, over the
/// nominal point and every corner of the parameter box. Where it is unstable somewhere, the box
/// is narrowed towards the start, to the first of [`ESTIMATE_BOX_FRACTIONS`] at which every
/// corner passes, and the projection keeps the estimates there. Returns the narrowed (lo, hi) of each estimate,
/// or `None` when the box stands (or nothing is checked: no layer, no projection, more than
/// [`MAX_BOX_ESTIMATES`] estimates, or coefficients that do not evaluate).
pub(super) fn estimate_box(
    cx: &LoopContext,
    kf: &KFilter,
    notes: &mut Notes,
) -> Option<EstimateBox> {
    let LoopContext {
        model,
        layer,
        bandwidth,
        modes,
        ts,
        start,
        estimates,
        regressor,
        input_regressor,
        projection,
        ..
    } = *cx;
    let layer = layer?;
    let m = estimates.len();
    let held = cx.spec.adaptation.hold.as_ref().is_some_and(|h| h.value);
    if !projection || m == 0 || m > MAX_BOX_ESTIMATES || held {
        return None;
    }
    let at_points = cx.at_points?;
    let omega = modes.map_or(bandwidth, |(_, hi)| hi.max(bandwidth));
    let bounds = |c: f64| -> Vec<(f64, f64)> {
        estimates
            .iter()
            .map(|e| {
                (
                    e.initial - c * (e.initial - e.lo),
                    e.initial + c * (e.hi - e.initial),
                )
            })
            .collect()
    };
    // The worst corner of the box `b` of the estimates: (the estimates there, the place of the
    // train's worst point, the spectral radius).
    let worst = |b: &[(f64, f64)]| -> (Vec<f64>, String, f64) {
        let mut out = (Vec::new(), String::new(), 0.0);
        for corner in 0..1usize << m {
            let v: Vec<f64> = b
                .iter()
                .enumerate()
                .map(|(j, (lo, hi))| if corner >> j & 1 == 0 { *lo } else { *hi })
                .collect();
            let moves = v.iter().zip(estimates).map(|(vj, e)| vj - e.initial);
            let (f, g) = offset_coefficients(start, moves, regressor, input_regressor);
            let (place, r) =
                estimated_loop_worst(model, at_points, cx.reading, kf, layer, (&f, g), ts, omega);
            if r > out.2 || out.0.is_empty() {
                out = (v, place, r);
            }
        }
        out
    };
    let show = |v: &[f64]| -> String {
        estimates
            .iter()
            .zip(v)
            .map(|(e, x)| format!("{} = {}", e.name, sig(*x)))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let (at, place, r) = worst(&bounds(1.0));
    if r < 1.0 {
        notes.rationale.push(Choice::new(
            "estimate box",
            format!("as the parameter ranges give it (largest spectral radius {r:.6})"),
            "the sampled loop with the K-filters in it, the estimates at every corner of their \
             box, at the nominal parameters and every corner of the parameter box: below 1 \
             is stable wherever the projection lets the estimates drift",
        ));
        return None;
    }
    let fraction = ESTIMATE_BOX_FRACTIONS[1..]
        .iter()
        .copied()
        .find(|c| *c == 0.0 || worst(&bounds(*c)).2 < 1.0)
        .unwrap_or(0.0);
    let narrowed = bounds(fraction);
    let value = if fraction == 0.0 {
        "held at their initial values".to_owned()
    } else {
        format!(
            "{} of the way to each end: {}",
            fraction,
            estimates
                .iter()
                .zip(&narrowed)
                .map(|(e, (lo, hi))| format!("{} [{}, {}]", e.name, sig(*lo), sig(*hi)))
                .collect::<Vec<_>>()
                .join(", ")
        )
    };
    notes.rationale.push(Choice::new(
        NARROWED_ESTIMATE_BOX,
        value,
        format!(
            "with the estimates at {} the sampled loop with the K-filters is unstable {place} \
             (modulus {r:.6}); from an encoder the estimates do not identify the train and can \
             drift to the ends of their box, so the projection keeps them where the loop with \
             the filters is stable at every corner ({} of the way tried in turn)",
            show(&at),
            ESTIMATE_BOX_FRACTIONS
                .iter()
                .map(|c| c.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    ));
    Some(narrowed)
}

/// The second time scale, as a factor on the first, at which [`estimated_loop_worst`] forms each
/// loop again. The scaling is a similarity, so the two spectral radii differ only by rounding;
/// where the loop's eigenvalues are nearly repeated, they can differ a lot. A 4-body belt
/// conveyor's loop at 50 us, with a belt mode at 1102 rad/s that the filters mirror at a damping
/// of 1e-4, gave 0.999996 in one scaling and 1.00035 in the other while it was formed with both
/// filters (each filter pole then an eigenvalue twice), and it grew in simulation. Formed with
/// the one filter of the estimate, both scalings agree there; counting any difference against
/// the loop still makes an unresolved loop fail, not pass by chance. On the shipped trains the
/// two agree to 1e-9.
pub const RADIUS_PROBE_SCALE: f64 = 1.37;

/// The [`parameter_points`] and the train's theta_f, theta_g at each.
pub(super) type AtPoints<'a> = (&'a [BTreeMap<String, f64>], &'a [(Vec<f64>, f64)]);

/// The sampled loop with the K-filters in it ([`estimated_loop_radius`]), the estimates at
/// `est` (theta_f, theta_g: the controller's start), at the [`parameter_points`] and the train's
/// coefficients there: the worst point's place (for messages) and its spectral radius.
#[allow(clippy::too_many_arguments)]
fn estimated_loop_worst(
    model: &Model,
    (points, coefficients): AtPoints,
    reading: ReadingPath,
    kf: &KFilter,
    layer: (&[f64], f64),
    est: (&[f64], f64),
    ts: f64,
    omega: f64,
) -> (String, f64) {
    let stages = reading_stages(reading.compensated, ts);
    let worst = worst_of(coefficients.iter().enumerate().map(|(i, (f, g))| {
        let q = reading.maps.get(i).map_or(&[1.0][..], |q| &q[..]);
        let second = reading
            .second
            .map(|(_, maps)| maps.get(i).map_or(&[][..], |m| &m[..]));
        probed_radius(kf, layer, est, ts, omega, (f, *g), (q, &stages), second)
    }));
    let (i, r, ab) = worst;
    (
        rules::point_place(model, &points[i], i) + &unresolved(ab),
        r,
    )
}

/// [`estimated_loop_worst`] at the declared backlash's points ([`GapPoints`]): the train's
/// linear part with a backlashed coupling's stiffness at a share of its value, the first
/// sensor reading y itself (the check runs only there, [`gap_checked`]) and a second its true
/// map there.
fn gap_loop_worst(
    gap: &GapPoints,
    kf: &KFilter,
    layer: (&[f64], f64),
    est: (&[f64], f64),
    ts: f64,
    omega: f64,
) -> (String, f64) {
    let worst = worst_of(gap.coefficients.iter().enumerate().map(|(i, (f, g))| {
        let second = kf
            .second
            .as_ref()
            .and_then(|_| gap.second_maps.get(i))
            .map(|m| &m[..]);
        probed_radius(kf, layer, est, ts, omega, (f, *g), (&[1.0], &[]), second)
    }));
    let (i, r, ab) = worst;
    (gap.places[i].clone() + &unresolved(ab), r)
}

/// The index, radius and two scalings' radii of the worst of `radii` ([`probed_radius`] at
/// each point in turn; the first at a tie, index 0 where all are 0).
fn worst_of(radii: impl Iterator<Item = (f64, (f64, f64))>) -> (usize, f64, (f64, f64)) {
    radii.enumerate().fold(
        (0, 0.0, (0.0, 0.0)),
        |w, (i, (r, ab))| {
            if r > w.1 { (i, r, ab) } else { w }
        },
    )
}

/// Whether the loop with the filters is checked at the declared backlash's points: where they
/// exist (y / u without zeros), the first sensor reads y itself (no zeros fed through
/// 1 / q(s)), and a second sensor's map is known there.
pub(super) fn gap_checked(gap: &GapPoints, reading: &ReadingPath) -> bool {
    !gap.coefficients.is_empty()
        && reading.compensated.is_empty()
        && (reading.second.is_none() || gap.second_maps.len() == gap.coefficients.len())
        && reading.maps.iter().all(|q| q[..] == [1.0])
}

/// [`estimated_loop_radius`] at the train's (`f`, `g`) in two scalings of the loop's state
/// ([`RADIUS_PROBE_SCALE`]): the larger plus their difference, and the two.
#[allow(clippy::too_many_arguments)]
fn probed_radius(
    kf: &KFilter,
    (surface, slope): (&[f64], f64),
    (est_f, est_g): (&[f64], f64),
    ts: f64,
    omega: f64,
    (f, g): (&[f64], f64),
    reading: (&[f64], &[ReadingStage]),
    second: Option<&[f64]>,
) -> (f64, (f64, f64)) {
    let radius = |omega: f64| {
        let r = estimated_loop_radius(
            kf, surface, slope, ts, f, g, est_f, est_g, omega, reading, second,
        );
        if r.is_nan() { f64::INFINITY } else { r }
    };
    // The same loop in a second scaling of its state: the eigenvalues are the same, and
    // what the two computations disagree by is counted against the loop.
    let (a, b) = (radius(omega), radius(omega * RADIUS_PROBE_SCALE));
    (a.max(b) + (a - b).abs(), (a, b))
}

/// The note a place gets where the two scalings of its loop disagree (empty where they agree).
fn unresolved((a, b): (f64, f64)) -> String {
    if (a - b).abs() > 1e-6 {
        format!(
            " (two scalings of the loop give {a:.6} and {b:.6}: its eigenvalues are nearly \
             repeated and not resolved, so the larger plus their difference is taken)"
        )
    } else {
        String::new()
    }
}

/// Warns where the loop with the nominal observer `o` is unstable in the box.
pub(super) fn observer_check(cx: &LoopContext, o: &Observer, sensor: &Sensor, notes: &mut Notes) {
    let LoopContext {
        model,
        nf,
        layer,
        bandwidth,
        modes,
        ts,
        start,
        estimates,
        regressor,
        input_regressor,
        ..
    } = *cx;
    let n = nf.order;
    let estimates_at = estimates_at(cx.estimates);
    // A warning, not a refusal: the observer is the comparison method, simulated to show
    // where it fails.
    let Some(layer) = layer else {
        return;
    };
    let moves = estimates.iter().map(|e| e.initial - e.nominal);
    let (c, c_u) = offset_coefficients((&vec![0.0; n], 0.0), moves, regressor, input_regressor);
    let omega = modes.map_or(bandwidth, |(_, hi)| hi.max(bandwidth));
    let Some((points, coefficients)) = cx.at_points else {
        return;
    };
    let worst = coefficients
        .iter()
        .enumerate()
        .map(|(i, (f, g))| {
            let r = observer_loop_radius(o, layer, ts, f, *g, start, (&c, c_u), omega);
            (i, if r.is_nan() { f64::INFINITY } else { r })
        })
        .fold((0, 0.0), |a, x| if x.1 > a.1 { x } else { a });
    if worst.1 >= 1.0 {
        let place = rules::point_place(model, &points[worst.0], worst.0);
        notes.warnings.push(err(
            model,
            sensor.body.loc,
            "controller.estimator",
            format!(
                "the sampled loop with the nominal observer is unstable \
                 {place}: inside the boundary layer, with the estimates \
                 {estimates_at}, it has an eigenvalue of modulus {:.6} >= 1 \
                 (growth rate {} 1/s); the observer's error equation \
                 holds only on the nominal train (the K-filters, the \
                 default, are checked over the box)",
                worst.1,
                round3(worst.1.ln() / ts)
            ),
        ));
    }
}

/// The spectral radius of the sampled loop with the K-filters in it: the law of
/// [`sampled_loop_radius`] evaluated at the filters' estimate (x-hat, and the disturbance
/// estimate it compensates), the filters fed with the reading and the applied u, the estimates
/// at (`est_f`, `est_g`) and the train at (`f`, `g`). `reading` = (q, stages): the train's
/// reading is y = sum_i q_i x_i in its (reduced) state (`[1.0]`: y = x1; a damper's zero
/// adds a term), and the filters are fed it through the `stages` of 1 / q(s) of
/// `controller.zeros: compensate` (none: the reading itself). The loop is linear there and its
/// state is the train's (scaled by omega^(k-1)), the filters' (at these fixed estimates, the
/// one filter of the estimate, [`KFilter::hold`]), the last reading and u, and the stages'
/// deviations and their last reading; its matrix is formed column by column from the filters'
/// own update, so it is the loop the reference controller runs. `second`: the true map of a
/// second sensor's reading at that point (y_2 = sum_i m_i x_i), which corrects the held
/// filter ([`KFilter::second`]; a filter with a second sensor that cannot be held gives
/// infinity). Below 1 the sampled loop is stable at that point.
#[allow(clippy::too_many_arguments)]
pub fn estimated_loop_radius(
    kf: &KFilter,
    surface: &[f64],
    slope: f64,
    ts: f64,
    f: &[f64],
    g: f64,
    est_f: &[f64],
    est_g: f64,
    omega: f64,
    (q, stages): (&[f64], &[ReadingStage]),
    second: Option<&[f64]>,
) -> f64 {
    match estimated_loop_matrix(
        kf,
        surface,
        slope,
        ts,
        f,
        g,
        est_f,
        est_g,
        omega,
        (q, stages),
        second,
    ) {
        Some(l) => super::physical::matrix_radius(l.closed),
        None => f64::INFINITY,
    }
}

/// The sampled loop of [`estimated_loop_matrix`]: x' = closed x + sum_j readings_j n_j, where
/// n_j is an error added to the j-th sensor's reading, and the u applied at a sample is
/// x'[u] (the loop's state stores it).
pub(super) struct LoopMatrix {
    /// The loop's transition.
    pub(super) closed: nalgebra::DMatrix<f64>,
    /// The index of the last applied u in the state.
    pub(super) u: usize,
    /// The state's response to a unit error on each sensor's reading (the first sensor's,
    /// then a second's where there is one).
    pub(super) readings: Vec<nalgebra::DVector<f64>>,
}

/// The matrix of the sampled loop of [`estimated_loop_radius`] (same arguments): its state is
/// the train's normal-form state x_k scaled by omega^(k-1) first, then the filters' and the
/// readings', with the index of the last applied u in it and the state's response to an error
/// on each reading ([`LoopMatrix`]). `None` where a filter with a second sensor cannot be held.
#[allow(clippy::too_many_arguments)]
pub(super) fn estimated_loop_matrix(
    kf: &KFilter,
    surface: &[f64],
    slope: f64,
    ts: f64,
    f: &[f64],
    g: f64,
    est_f: &[f64],
    est_g: f64,
    omega: f64,
    (q, stages): (&[f64], &[ReadingStage]),
    second: Option<&[f64]>,
) -> Option<LoopMatrix> {
    // At the loop's fixed estimates the filters are one filter of the estimate
    // (`KFilter::hold`), and the loop's state holds it alone. With both filters the loop has
    // the same eigenvalues and, besides, the filters' own poles (the estimate does not see the
    // difference of the two filters, which decays with those poles), each then twice: a
    // lightly damped pair near the unit circle, repeated, is not resolved (a conveyor read at
    // its tail drum gave 1.012316 and 0.999984 in two scalings and was refused; held, both
    // agree and its corners track). The modal loop stays where the held filter is singular.
    let mut kf = KFilter {
        held: None,
        ..kf.clone()
    };
    let held = kf.hold(est_f, est_g).is_ok();
    if !held && kf.second.is_some() {
        return None;
    }
    let kf = &kf;
    let n = f.len();
    let na = kf.order();
    // The filters' states: both filters (modal) or the estimate (held).
    let fs = if held { na } else { 2 * na };
    let k_gain = layer_gain(surface, slope, est_f, est_g);
    let e = (scaled_companion(f, g, omega) * ts).exp();
    // The stages' states, one per zero.
    let m: usize = stages.iter().map(ReadingStage::states).sum();
    let filtered = usize::from(m > 0) * (m + 1);
    let dim = n + fs + 2 + filtered;
    // The columns past `dim`: a unit error on the first reading, then on the second's.
    let sensors = 1 + usize::from(second.is_some());
    let mut closed = nalgebra::DMatrix::<f64>::zeros(dim, dim + sensors);
    let mut xhat = vec![0.0; n];
    for col in 0..dim + sensors {
        let z: Vec<f64> = (0..dim).map(|i| if i == col { 1.0 } else { 0.0 }).collect();
        let error = |j: usize| if col == dim + j { 1.0 } else { 0.0 };
        let mut st = kfilter::FilterState::new(na);
        if held {
            st.r.copy_from_slice(&z[n..n + na]);
        } else {
            st.eta.copy_from_slice(&z[n..n + na]);
            st.lambda.copy_from_slice(&z[n + na..n + 2 * na]);
        }
        st.y_prev = z[n + fs];
        st.u_prev = z[n + fs + 1];
        st.started = true;
        st.second_started = true;
        let reads = |q: &[f64]| {
            chain_sum(
                q.iter()
                    .enumerate()
                    .map(|(i, qi)| (*qi, z[i] * omega.powi(i as i32))),
            )
        };
        let mut y = reads(q) + error(0);
        let mut reading = None;
        let mut dy = None;
        if m > 0 {
            let base = n + fs + 2;
            let mut rs = ReadingState::started(z[base..base + m].to_vec(), z[base + m]);
            let (out, d) = read(stages, &mut rs, y);
            (y, dy) = (out, Some(d));
            reading = Some(rs);
        }
        kf.advance(&mut st, y, dy);
        if let Some(m) = second {
            kf.second_reading(&mut st, reads(m) + error(1));
        }
        kf.estimate(&mut st, est_f, est_g);
        let d_hat = kf.chain(&mut st, &mut xhat);
        let u = k_gain.iter().zip(&xhat).map(|(k, x)| k * x).sum::<f64>() - d_hat / est_g;
        kf.applied(&mut st, u);
        for i in 0..n {
            let mut v = e[(i, n)] * u;
            for (j, zj) in z.iter().enumerate().take(n) {
                v += e[(i, j)] * zj;
            }
            closed[(i, col)] = v;
        }
        for i in 0..na {
            if held {
                closed[(n + i, col)] = st.r[i];
            } else {
                closed[(n + i, col)] = st.eta[i];
                closed[(n + na + i, col)] = st.lambda[i];
            }
        }
        closed[(n + fs, col)] = st.y_prev;
        closed[(n + fs + 1, col)] = st.u_prev;
        if let Some(rs) = reading {
            let base = n + fs + 2;
            for (i, d) in rs.deviation.iter().enumerate() {
                closed[(base + i, col)] = *d;
            }
            closed[(base + m, col)] = rs.last;
        }
    }
    Some(LoopMatrix {
        readings: (dim..dim + sensors)
            .map(|c| closed.column(c).into_owned())
            .collect(),
        closed: closed.columns(0, dim).into_owned(),
        u: n + fs + 1,
    })
}

/// The spectral radius of the sampled loop with the nominal observer in it: the law of
/// [`sampled_loop_radius`] at the corrected estimate x-bar = x-hat + L (y - x-hat_1), the
/// prediction x-hat' = Phi x-bar + Gamma u + T_s e_n (c . x-bar + c_u u) with `correction`
/// = (c, c_u) the adapted estimates' first-order correction at the controller's start (zero at
/// nominal), the estimates at (`est_f`, `est_g`) and the train at (`f`, `g`). Its state is the
/// train's and the prediction's, both scaled by omega^(k-1); its matrix is formed column by
/// column from the reference controller's own update. Below 1 the loop is stable there.
#[allow(clippy::too_many_arguments)]
pub fn observer_loop_radius(
    o: &Observer,
    (surface, slope): (&[f64], f64),
    ts: f64,
    f: &[f64],
    g: f64,
    (est_f, est_g): (&[f64], f64),
    correction: (&[f64], f64),
    omega: f64,
) -> f64 {
    let n = f.len();
    let scale = |k: usize| omega.powi(k as i32);
    let k_gain = layer_gain(surface, slope, est_f, est_g);
    let e = (scaled_companion(f, g, omega) * ts).exp();
    let dim = 2 * n;
    let mut closed = nalgebra::DMatrix::<f64>::zeros(dim, dim);
    for col in 0..dim {
        let z: Vec<f64> = (0..dim).map(|i| if i == col { 1.0 } else { 0.0 }).collect();
        let y = z[0];
        let xh: Vec<f64> = (0..n).map(|i| z[n + i] * scale(i)).collect();
        let innovation = y - xh[0];
        let xbar: Vec<f64> = (0..n).map(|i| xh[i] + o.gain[i] * innovation).collect();
        let u: f64 = k_gain.iter().zip(&xbar).map(|(k, x)| k * x).sum();
        for i in 0..n {
            let mut v = e[(i, n)] * u;
            for (j, zj) in z.iter().enumerate().take(n) {
                v += e[(i, j)] * zj;
            }
            closed[(i, col)] = v;
            let mut p = o.gamma[i] * u;
            for (phi, xj) in o.phi[i].iter().zip(&xbar) {
                p += phi * xj;
            }
            if i == n - 1 {
                let c: f64 = correction.0.iter().zip(&xbar).map(|(c, x)| c * x).sum();
                p += ts * (c + correction.1 * u);
            }
            closed[(n + i, col)] = p / scale(i);
        }
    }
    match super::eigenvalues(closed.clone()) {
        Some(ev) => ev.iter().map(|(re, im)| re.hypot(*im)).fold(0.0, f64::max),
        None => gelfand_radius(closed),
    }
}
