//! A refused design's remedy, checked as a whole.
//!
//! Each check that refuses a design names what would pass it: the sampled loop the bandwidths
//! and sample times at which it is stable, the K-filters the sample time their poles need.
//! Each names what passes its own check, and another check may still refuse it (a ball-screw
//! stage's sampled loop passes at T_s / 2 where its K-filters need T_s <= 6.19e-5 s). So where
//! a design is refused at its sampling or its loops, it is run again as a whole, first at
//! shorter sample times (T_s halved down to T_s / 256 and the common drive loop rates between,
//! the longest first), then at the other bandwidths of the hints, and the first change with
//! which every check passes is added to the errors, or, where the refusal has several errors
//! and nothing passes, that the hints hold for their own check alone.

use super::rules::{SAMPLE_TIME_HALVINGS, bandwidth_candidates};
use super::short;
use crate::model::{Model, ModelError, ModelErrors, Surface};

/// The keys at which a refusal concerns the sampling or the loops.
const LOOP_KEYS: [&str; 5] = [
    "controller.sample_time",
    "controller.bandwidth",
    "sensors",
    "controller.estimator.disturbance_bandwidth",
    "controller.estimator.noise_factor",
];

/// `errors` of a refused design of `model`, with the remedy that `passes` (the design run
/// again as a whole on the changed model) accepts, if any.
pub(super) fn search(
    model: &Model,
    errors: ModelErrors,
    passes: impl Fn(&Model) -> bool,
) -> ModelErrors {
    let Some(spec) = model.controller.as_ref() else {
        return errors;
    };
    // Where another check refuses the design too, no change of the sampling passes it.
    if !errors
        .errors
        .iter()
        .all(|e| LOOP_KEYS.contains(&e.key.as_str()))
    {
        return errors;
    }
    let ts = spec.sample_time.value;
    if !(ts > 0.0 && ts.is_finite()) {
        return errors;
    }
    let with = |change: &dyn Fn(&mut crate::model::ControllerSpec)| {
        let mut m = model.clone();
        if let Some(c) = m.controller.as_mut() {
            change(c);
        }
        m
    };
    let mut out = errors.errors.clone();
    let note =
        |loc, key: &str, message: String| ModelError::new(model.file.clone(), loc, key, message);
    let shorter = sample_times(ts)
        .into_iter()
        .find(|t| passes(&with(&|c| c.sample_time.value = *t)));
    if let Some(t) = shorter {
        out.push(note(
            spec.sample_time.loc,
            "controller.sample_time",
            format!(
                "run again as a whole, the design passes every check at a sample time of \
                 {t:e} s ({} kHz) with the rest as it is{}; the hints above hold for their \
                 own check alone",
                short(1.0e-3 / t),
                steps_note(model, t)
            ),
        ));
        return ModelErrors::new(out);
    }
    let given = match spec.surface.value {
        Surface::Bandwidth(b) => Some(b),
        _ => None,
    };
    let mut tried = Vec::new();
    if let Some(b0) = given {
        let mut others: Vec<f64> = bandwidth_candidates(b0, ts).filter(|b| *b != b0).collect();
        // The nearest first.
        others.sort_by(|x, y| (x / b0).ln().abs().total_cmp(&(y / b0).ln().abs()));
        for b in others {
            tried.push(b);
            if passes(&with(&|c| c.surface.value = Surface::Bandwidth(b))) {
                out.push(note(
                    spec.surface.loc,
                    "controller.bandwidth",
                    format!(
                        "run again as a whole, the design passes every check at a bandwidth \
                         of {} rad/s with the rest as it is (no sample time down to T_s / \
                         {} passes at {} rad/s); the hints above hold for their own check \
                         alone",
                        short(b),
                        1u32 << SAMPLE_TIME_HALVINGS,
                        short(b0)
                    ),
                ));
                return ModelErrors::new(out);
            }
        }
    }
    if errors.len() > 1 {
        tried.sort_by(f64::total_cmp);
        out.push(note(
            spec.loc,
            "controller",
            format!(
                "run again as a whole with a sample time down to T_s / {} ({:.3e} s){}, the \
                 design still fails a check: the hints above hold for their own check alone",
                1u32 << SAMPLE_TIME_HALVINGS,
                ts / f64::from(1u32 << SAMPLE_TIME_HALVINGS),
                if tried.is_empty() {
                    String::new()
                } else {
                    format!(
                        " or a bandwidth of {} rad/s",
                        tried
                            .iter()
                            .map(|b| short(*b))
                            .collect::<Vec<_>>()
                            .join(", ")
                    )
                }
            ),
        ));
    }
    ModelErrors::new(out)
}

/// Drive loop rates (Hz) a remedy tries besides T_s halved: the slowest that passes is the
/// one named, so that a drive is not asked for 32 kHz where 20 kHz does.
const LOOP_RATES: [f64; 12] = [
    2.0e3, 4.0e3, 5.0e3, 8.0e3, 1.0e4, 1.6e4, 2.0e4, 2.5e4, 3.2e4, 4.0e4, 5.0e4, 6.4e4,
];

/// The sample times a remedy tries, the longest first: T_s / 2 .. T_s / 256 and the
/// [`LOOP_RATES`] between them.
fn sample_times(ts: f64) -> Vec<f64> {
    let shortest = ts / f64::from(1u32 << SAMPLE_TIME_HALVINGS);
    let mut t: Vec<f64> = (1..=SAMPLE_TIME_HALVINGS)
        .map(|k| ts / f64::from(1u32 << k))
        .chain(
            LOOP_RATES
                .iter()
                .map(|f| 1.0 / f)
                .filter(|t| *t < ts && *t >= shortest),
        )
        .collect();
    t.sort_by(|a, b| b.total_cmp(a));
    t.dedup_by(|a, b| (*a - *b).abs() <= 1e-12 * b.abs());
    t
}

/// The scenarios whose integration `step` does not divide the sample time `t`, for the
/// remedy's message (empty where all do).
fn steps_note(model: &Model, t: f64) -> String {
    let off: Vec<String> = model
        .scenarios
        .values()
        .filter_map(|s| {
            let step = s.step.as_ref()?.value;
            let k = t / step;
            ((k.round() - k).abs() > 1e-9 * k.max(1.0) || k.round() < 1.0)
                .then(|| format!("`{}` ({} s)", s.name.value, step))
        })
        .collect();
    if off.is_empty() {
        String::new()
    } else {
        format!(
            " (the integration `step` of scenario {} must then divide it)",
            off.join(", ")
        )
    }
}
