//! Declared backlash (`train.couplings[i].backlash`, docs/method.md 3.6, "Declared backlash"):
//! the loop checked where the gap leaves only part of a coupling's stiffness.
//!
//! A dead zone of half width w driven at a deflection amplitude A >= w passes on, in its
//! fundamental, the share
//!
//! ```text
//! N(A) / k = 1 - (2 / pi) (asin(w / A) + (w / A) sqrt(1 - (w / A)^2))
//! ```
//!
//! of the stiffness k (its describing function): near the gap the train behaves as a softer
//! one, down to no stiffness at all. A loop that is unstable with the stiffness at some share
//! holds a limit cycle at the amplitude where N(A) / k is that share (the describing-function
//! estimate), and on two_wheel read at the load the K-filters designed for the box lost their
//! loop below about 25 % of the mesh's stiffness: a cycle of 190 counts at 50 Hz. The design
//! therefore also checks the loop with each backlashed coupling's stiffness at the shares
//! [`GAP_STIFFNESS_SHARES`] of its value at the nominal point and every corner of the box.

use super::Choice;
use crate::model::{Model, ModelError};
use crate::reduce::NormalForm;
use std::collections::BTreeMap;

/// The shares of a backlashed coupling's stiffness at which the loop is checked besides the
/// box (1). Down to a tenth: a limit cycle the describing function allows then needs a
/// deflection amplitude below 1.24 w, and on two_wheel the K-filters that pass trust the
/// encoder 256 times less than its step. At 5 % (below 1.09 w) no filter of the search keeps
/// two_wheel's every corner stable.
pub const GAP_STIFFNESS_SHARES: [f64; 3] = [0.5, 0.2, 0.1];

/// The train's linear part with a backlashed coupling's stiffness at a share of its value, at
/// the nominal point and every corner of the box.
#[derive(Clone, Debug, PartialEq)]
pub struct GapPoints {
    /// theta_f, theta_g at each (the train's own matrices, [`crate::sim::PhysicalTrain`]);
    /// none where y / u has zeros.
    pub coefficients: Vec<(Vec<f64>, f64)>,
    /// Where each is, for messages.
    pub places: Vec<String>,
    /// A second sensor's true map at each (its angle in the law's state, as
    /// [`super::second_reading::map_at`]); empty without one.
    pub second_maps: Vec<Vec<f64>>,
    /// The backlashed couplings: index and half width.
    pub couplings: Vec<(usize, f64)>,
    /// The shares checked.
    pub shares: Vec<f64>,
}

/// The describing function of a dead zone as a share of its stiffness, at a deflection
/// amplitude `a_over_w` times its half width (0 at or below 1: the gap passes nothing).
pub fn dead_zone_share(a_over_w: f64) -> f64 {
    if a_over_w <= 1.0 {
        return 0.0;
    }
    let x = 1.0 / a_over_w;
    1.0 - (2.0 / std::f64::consts::PI) * (x.asin() + x * (1.0 - x * x).sqrt())
}

/// The deflection amplitude, in half widths, at which the dead zone passes `share` of its
/// stiffness ([`dead_zone_share`] inverted by bisection; `share` in (0, 1)).
pub fn amplitude_at_share(share: f64) -> f64 {
    let (mut lo, mut hi) = (1.0_f64, 2.0_f64);
    while dead_zone_share(hi) < share && hi < 1e12 {
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if dead_zone_share(mid) < share {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The [`GapPoints`] of the model's declared backlash at `points` (the nominal point first,
/// then the corners, as [`super::parameter_points`]). `Ok(None)` without declared backlash or
/// without a `train:`; `Err((coupling, reason))` where the train does not evaluate there.
pub fn gap_points(
    model: &Model,
    nf: &NormalForm,
    points: &[BTreeMap<String, f64>],
) -> Result<Option<GapPoints>, (usize, String)> {
    let Some(train) = nf.train.as_ref() else {
        return Ok(None);
    };
    let declared: Vec<(usize, f64)> = match &model.plant {
        crate::model::Plant::Train(t) => t
            .couplings
            .iter()
            .enumerate()
            .filter_map(|(i, c)| c.backlash.as_ref().map(|b| (i, b.value)))
            .collect(),
        _ => Vec::new(),
    };
    if declared.is_empty() {
        return Ok(None);
    }
    let mut gap = GapPoints {
        coefficients: Vec::new(),
        places: Vec::new(),
        second_maps: Vec::new(),
        couplings: declared.clone(),
        shares: GAP_STIFFNESS_SHARES.to_vec(),
    };
    let second = model.sensors.get(1).and_then(|s| train.body(&s.body.value));
    for &(coupling, _) in &declared {
        let link = train
            .links
            .iter()
            .position(|l| l.coupling == coupling)
            .ok_or_else(|| {
                (
                    coupling,
                    "this coupling is not an elastic link of the reduced train".to_owned(),
                )
            })?;
        for (i, point) in points.iter().enumerate() {
            let value = |s: &str| {
                point
                    .get(s)
                    .copied()
                    .or_else(|| model.parameters.get(s).map(|p| p.nominal()))
            };
            let params = crate::scenario::train_params(train, &value).map_err(|e| (coupling, e))?;
            for share in GAP_STIFFNESS_SHARES {
                let mut softened = params.clone();
                softened.links[link].stiffness *= share;
                let plant = crate::sim::PhysicalTrain::new(softened.clone()).ok();
                // y / u with zeros: the law's state is not the train's, and no point is formed
                // (the loop with the filters is then not checked there, and the design says so).
                if plant.as_ref().and_then(|t| t.relative_degree()) != Some(nf.order)
                    || 2 * train.coordinates.len() != nf.order
                {
                    continue;
                }
                let at = plant.and_then(|t| t.normal_coefficients()).ok_or_else(|| {
                    (
                        coupling,
                        format!(
                            "the train's normal form does not evaluate with this coupling's \
                                 stiffness at {} % {}",
                            super::round3(100.0 * share),
                            super::rules::point_place(model, point, i)
                        ),
                    )
                })?;
                if let Some((coordinate, ratio)) = second {
                    let ratio = ratio.eval(&value).map_err(|e| (coupling, e.to_string()))?;
                    let map =
                        super::second_reading::map_of(nf, softened, (coordinate, ratio), point)
                            .map_err(|e| (coupling, e))?;
                    gap.second_maps.push(map);
                }
                gap.coefficients.push(at);
                gap.places.push(format!(
                    "{} with coupling {coupling}'s stiffness at {} % (its backlash)",
                    super::rules::point_place(model, point, i),
                    super::round3(100.0 * share)
                ));
            }
        }
    }
    Ok(Some(gap))
}

/// The design's `backlash` line, or a warning where the loop is not checked at the gap:
/// (whether the design has an estimator, whether its loop was checked at `gap`: the
/// K-filters' where [`super::estimated_loop`] could, the observer's never),
/// `state_loop` the worst place and spectral radius of the loop on the exact state there.
pub(super) fn notes(
    model: &Model,
    gap: &GapPoints,
    (estimator, checked): (bool, bool),
    state_loop: Option<(String, f64)>,
    (rationale, warnings): (&mut Vec<Choice>, &mut Vec<ModelError>),
) {
    let couplings: Vec<String> = gap
        .couplings
        .iter()
        .map(|(i, w)| format!("coupling {i}, half width {}", super::sig(*w)))
        .collect();
    let shares: Vec<String> = gap
        .shares
        .iter()
        .map(|s| super::round3(100.0 * s).to_string())
        .collect();
    let least = gap.shares.iter().copied().fold(1.0, f64::min);
    let loc = |model: &Model| match &model.plant {
        crate::model::Plant::Train(t) => gap
            .couplings
            .first()
            .and_then(|(i, _)| t.couplings[*i].backlash.as_ref())
            .map_or(t.couplings[0].loc, |b| b.loc),
        _ => crate::model::Loc::default(),
    };
    let key = gap
        .couplings
        .first()
        .map_or("train.couplings".to_owned(), |(i, _)| {
            format!("train.couplings[{i}].backlash")
        });
    let what = if estimator {
        "the loop with the estimator"
    } else {
        "the sampled loop on the exact state"
    };
    if !checked {
        let why = if gap.coefficients.is_empty() {
            "y / u has zeros, and the law's state is not the train's"
        } else if estimator {
            "the reading is fed through 1 / q(s), or the estimator is the observer, which is \
             checked at the box's points alone"
        } else {
            "the loop does not evaluate"
        };
        warnings.push(super::err(
            model,
            loc(model),
            &key,
            format!(
                "{what} is checked at the gap's share of the stiffness only where the law's \
                 state is the train's and the first sensor reads y itself (here {why}): near \
                 the gap this loop may hold a limit cycle"
            ),
        ));
        return;
    }
    if !estimator {
        match state_loop {
            Some((place, r)) if r >= 1.0 => {
                warnings.push(super::err(
                    model,
                    loc(model),
                    &key,
                    format!(
                        "the sampled loop on the exact state is unstable {place} (modulus \
                         {r:.6}): near the gap the loop may hold a limit cycle"
                    ),
                ));
                return;
            }
            Some(_) => {}
            None => return,
        }
    }
    rationale.push(Choice::new(
        "backlash",
        format!(
            "{}: {what} stable with its stiffness at {} %",
            couplings.join("; "),
            shares.join(", ")
        ),
        format!(
            "train.couplings[i].backlash: near the gap the train is a softer one, down to no \
             stiffness (the dead zone's describing function, N(A) / k = 1 - (2 / pi) (asin(w / A) \
             + (w / A) sqrt(1 - (w / A)^2)) at deflection amplitude A); a loop unstable at some \
             share of the stiffness holds a limit cycle where the gap passes that share, and \
             stable down to {} % such a cycle needs A below {:.3} w (docs/method.md 3.6)",
            super::round3(100.0 * least),
            amplitude_at_share(least)
        ),
    ));
}
