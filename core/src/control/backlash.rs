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
            let value = super::physical::value_at(model, point);
            let params = crate::scenario::train_params(train, &value).map_err(|e| (coupling, e))?;
            for share in GAP_STIFFNESS_SHARES {
                // y / u with zeros: the law's state is not the train's, and no point is formed
                // (the loop with the filters is then not checked there, and the design says so).
                let Some(at) = softened(model, nf, (&params, link), share, (point, i))
                    .map_err(|e| (coupling, e))?
                else {
                    continue;
                };
                if let Some(map) = at.second_map {
                    gap.second_maps.push(map);
                }
                gap.coefficients.push(at.coefficients);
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

/// The train at one point with a link's stiffness at a share of its value.
struct Softened {
    /// Its linear part, theta_f and theta_g.
    coefficients: (Vec<f64>, f64),
    /// A second sensor's true map there (as [`super::second_reading::map_at`]).
    second_map: Option<Vec<f64>>,
    /// The train itself.
    plant: crate::sim::PhysicalTrain,
}

/// The train `params` (at the point `point`, the `i`-th of [`super::parameter_points`]) with
/// its link `link`'s stiffness at `share`: `Ok(None)` where y / u has zeros there (the law's
/// state is not the train's), `Err` where it does not evaluate.
fn softened(
    model: &Model,
    nf: &NormalForm,
    (params, link): (&crate::sim::TrainParams, usize),
    share: f64,
    (point, i): (&BTreeMap<String, f64>, usize),
) -> Result<Option<Softened>, String> {
    let Some(train) = nf.train.as_ref() else {
        return Ok(None);
    };
    let mut params = params.clone();
    params.links[link].stiffness *= share;
    let plant = crate::sim::PhysicalTrain::new(params.clone()).ok();
    if plant.as_ref().and_then(|t| t.relative_degree()) != Some(nf.order)
        || 2 * train.coordinates.len() != nf.order
    {
        return Ok(None);
    }
    let place = || {
        format!(
            "the train's normal form does not evaluate with this coupling's stiffness at {} % {}",
            super::round3(100.0 * share),
            super::rules::point_place(model, point, i)
        )
    };
    let plant = plant.ok_or_else(place)?;
    let coefficients = plant.normal_coefficients().ok_or_else(place)?;
    let second = model.sensors.get(1).and_then(|s| train.body(&s.body.value));
    let second_map = match second {
        Some((coordinate, ratio)) => {
            let value = super::physical::value_at(model, point);
            let ratio = ratio.eval(&value).map_err(|e| e.to_string())?;
            Some(super::second_reading::map_of(
                nf,
                params,
                (coordinate, ratio),
                point,
            )?)
        }
        None => None,
    };
    Ok(Some(Softened {
        coefficients,
        second_map,
        plant,
    }))
}

/// The smallest share of a backlashed coupling's stiffness [`rattle`] looks at.
pub const RATTLE_LEAST_SHARE: f64 = 1.0e-4;

/// The shares [`rattle`] steps through from 1 down to [`RATTLE_LEAST_SHARE`], before it
/// bisects the first unstable step.
pub const RATTLE_STEPS: usize = 64;

/// The most points of the box [`rattle`] forecasts at (the nominal and 2^6 corners); beyond,
/// at the nominal point alone (each point costs some hundred eigenvalue problems).
pub const RATTLE_BOX_POINTS: usize = 65;

/// The bisections of that step, in the logarithm of the share: a step of 1e-4^(1/64) (a
/// factor 0.866) to within a factor 1 + 2e-6.
pub const RATTLE_BISECTIONS: usize = 16;

/// The limit cycle at a gap that the describing function forecasts ([`rattle`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Rattle {
    /// The backlashed coupling.
    pub coupling: usize,
    /// Its half width w (the coupling's displacement).
    pub half_width: f64,
    /// The largest share of the coupling's stiffness at which the loop is unstable.
    pub share: f64,
    /// The unstable pair's frequency there (Hz).
    pub frequency: f64,
    /// The deflection amplitude, in half widths, at which the dead zone passes that share.
    pub deflection: f64,
    /// The output's swing (rad) in the loop's unstable mode there, at that deflection.
    pub output: f64,
    /// The input's swing (N m) in that mode, where the loop's state holds u.
    pub input: Option<f64>,
    /// The same forecast over the box ([`rattle`]; `None` from [`rattle_at`]).
    pub spread: Option<Spread>,
}

/// The range of the [`Rattle`] forecast over the [`super::parameter_points`].
#[derive(Clone, Debug, PartialEq)]
pub struct Spread {
    /// The least and the largest output swing (rad).
    pub output: (f64, f64),
    /// The least and the largest frequency (Hz).
    pub frequency: (f64, f64),
    /// At how many of the points a cycle is forecast.
    pub forecast: usize,
    /// Of how many points.
    pub points: usize,
}

/// A loop's sampled matrix at the train's (theta_f, theta_g) and a second sensor's map there,
/// its state's first n entries the train's normal-form state x_k scaled by omega^(k-1), and the
/// index of the applied u in it, if it holds one. `None` where the loop does not form.
pub type LoopAt<'a> =
    dyn Fn(&[f64], f64, Option<&[f64]>) -> Option<(nalgebra::DMatrix<f64>, Option<usize>)> + 'a;

/// The describing function's limit cycle at the declared backlash, at the nominal point: for
/// each backlashed coupling the largest share of its stiffness at which the loop `loop_at`
/// (state scaled by `omega`, sample time `ts`) is unstable, found by stepping the share down
/// from 1 ([`RATTLE_STEPS`] geometric steps to [`RATTLE_LEAST_SHARE`]) and bisecting
/// ([`RATTLE_BISECTIONS`]). There the
/// loop's unstable pair is the cycle: a deflection amplitude A at which the dead zone passes
/// that share (A grows with the share, so a larger A decays and a smaller one grows: the
/// cycle is stable), at the pair's frequency, and the output's and the input's swings in the
/// pair's mode at that deflection. The coupling with the largest output swing; `None` where
/// the loop is stable at every share looked at, already unstable at the full stiffness, or
/// unstable without an oscillating pair. The same at every point of the box gives its
/// [`Spread`] ([`rattle_at`] at each; at the nominal point alone where the box has more than
/// [`RATTLE_BOX_POINTS`]).
pub fn rattle(
    model: &Model,
    nf: &NormalForm,
    gap: &GapPoints,
    loop_at: &LoopAt,
    omega: f64,
    ts: f64,
) -> Option<Rattle> {
    let mut points = super::parameter_points(model);
    if points.len() > RATTLE_BOX_POINTS {
        points.truncate(1);
    }
    let all: Vec<Option<Rattle>> = points
        .iter()
        .enumerate()
        .map(|(i, p)| rattle_at(model, nf, gap, loop_at, (omega, ts), (p, i)))
        .collect();
    let mut nominal = all.first()?.clone()?;
    let range = |f: &dyn Fn(&Rattle) -> f64| {
        all.iter()
            .flatten()
            .map(f)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            })
    };
    nominal.spread = Some(Spread {
        output: range(&|r| r.output),
        frequency: range(&|r| r.frequency),
        forecast: all.iter().flatten().count(),
        points: points.len(),
    });
    Some(nominal)
}

/// [`rattle`] at one point of the box, `point` (the `i`-th of [`super::parameter_points`],
/// for messages), with the loop's state scaled by `omega` and sampled at `ts`.
pub fn rattle_at(
    model: &Model,
    nf: &NormalForm,
    gap: &GapPoints,
    loop_at: &LoopAt,
    (omega, ts): (f64, f64),
    (point, i): (&BTreeMap<String, f64>, usize),
) -> Option<Rattle> {
    let train = nf.train.as_ref()?;
    let value = super::physical::value_at(model, point);
    let params = crate::scenario::train_params(train, &value).ok()?;
    let n = nf.order;
    gap.couplings
        .iter()
        .filter_map(|&(coupling, w)| {
            let link = train.links.iter().position(|l| l.coupling == coupling)?;
            let at = |share: f64| -> Option<(Softened, nalgebra::DMatrix<f64>, Option<usize>)> {
                let s = softened(model, nf, (&params, link), share, (point, i)).ok()??;
                let (f, g) = &s.coefficients;
                let (m, u) = loop_at(f, *g, s.second_map.as_deref())?;
                Some((s, m, u))
            };
            let unstable = |share: f64| {
                at(share).is_some_and(|(_, m, _)| super::physical::matrix_radius(m) >= 1.0)
            };
            let step = RATTLE_LEAST_SHARE.powf(1.0 / RATTLE_STEPS as f64);
            let mut hi = 1.0;
            if unstable(hi) {
                return None;
            }
            let lo = (1..=RATTLE_STEPS).map(|j| step.powi(j as i32)).find(|s| {
                let found = unstable(*s);
                if !found {
                    hi = *s;
                }
                found
            })?;
            // Bisected in the logarithm of the share, `lo` kept unstable.
            let mut lo = lo;
            for _ in 0..RATTLE_BISECTIONS {
                let mid = (lo * hi).sqrt();
                if unstable(mid) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            let (s, m, u) = at(lo)?;
            let (re, im) = dominant_pair(&m)?;
            let mode = eigenvector(&m, (re, im))?;
            // The physical state of the mode's train state: x_k = y^(k) = C A^k z, with
            // z = (q, q'), solved in the loop's scaled x_k / omega^(k-1) and (q, q' / omega).
            let dim = n;
            let half = dim / 2;
            let mut t = nalgebra::DMatrix::<f64>::zeros(dim, dim);
            for k in 0..dim {
                let row = s.plant.normal_row(k)?;
                for j in 0..dim {
                    let col = if j < half { 1.0 } else { omega };
                    t[(k, j)] = row[j] * col / omega.powi(k as i32);
                }
            }
            let t = t.map(|v| nalgebra::Complex::new(v, 0.0));
            let xs = nalgebra::DVector::from_fn(dim, |k, _| mode[k]);
            let z = t.lu().solve(&xs)?;
            let l = &params.links[link];
            let deflection = (z[l.a] * l.ga - z[l.b] * l.gb).norm();
            if deflection.is_nan() || deflection <= 0.0 {
                return None;
            }
            let a = amplitude_at_share(lo) * w;
            let scale = a / deflection;
            Some(Rattle {
                coupling,
                half_width: w,
                share: lo,
                frequency: im.atan2(re).abs() / (2.0 * std::f64::consts::PI * ts),
                deflection: amplitude_at_share(lo),
                output: mode[0].norm() * scale,
                input: u.map(|i| mode[i].norm() * scale),
                spread: None,
            })
        })
        .max_by(|a, b| a.output.total_cmp(&b.output))
}

/// The warning of a [`rattle`]: the cycle the describing function forecasts at rest.
pub(super) fn rattle_warning(
    model: &Model,
    gap: &GapPoints,
    r: &Rattle,
    warnings: &mut Vec<ModelError>,
) {
    let (key, loc) = coupling_key(model, r.coupling);
    let counts_of = |y: f64| {
        model
            .sensors
            .first()
            .map(crate::model::Sensor::resolution)
            .filter(|q| *q > 0.0)
            .map_or(String::new(), |q| format!(" ({:.0} counts)", y / q))
    };
    let counts = counts_of(r.output);
    let input = r.input.map_or(String::new(), |u| {
        format!(" and u +-{u:.2e} {}", model.input_motion().effort())
    });
    let unit = model.output_motion().position();
    let least = gap.shares.iter().copied().fold(1.0, f64::min);
    // Over the box, where it has more than the nominal point.
    let spread = r
        .spread
        .as_ref()
        .filter(|s| s.points > 1)
        .map_or(String::new(), |s| {
            let (f0, f1) = (super::round3(s.frequency.0), super::round3(s.frequency.1));
            let frequency = if f0 == f1 {
                format!("about {f0}")
            } else {
                format!("{f0} to {f1}")
            };
            format!(
                "; over the box ({} of its {} points), +-{:.2e} to +-{:.2e} {unit}{} at {frequency} Hz",
                s.forecast,
                s.points,
                s.output.0,
                s.output.1,
                counts_of(s.output.1).replace(" (", " (up to "),
            )
        });
    let why = if model.sensors.len() > 1 {
        "The law holds y through y's normal form, which the second encoder only helps \
         estimate: it does not damp the gap's soft resonance either"
    } else {
        "From y's reading alone no linear law that holds y keeps the gap's soft resonance \
         damped"
    };
    warnings.push(super::err(
        model,
        loc,
        &key,
        format!(
            "at rest the gap holds a limit cycle: at nominal the loop is unstable with the \
             coupling's stiffness below {} % of its value (under the {} % the design checks), \
             and the describing function forecasts y swinging +-{:.2e} {unit}{counts}{input} at \
             about {} Hz (a deflection of {:.3} w){spread}. {why} (docs/method.md 3.6, \"The \
             rattle's forecast\"); \
             a scenario that meets the cycle fails unless it allows it \
             (expect.allow_limit_cycle)",
            super::round3(100.0 * r.share),
            super::round3(100.0 * least),
            r.output,
            super::round3(r.frequency),
            r.deflection,
        ),
    ));
}

/// The key and location of coupling `i`'s `backlash`.
fn coupling_key(model: &Model, i: usize) -> (String, crate::model::Loc) {
    let loc = match &model.plant {
        crate::model::Plant::Train(t) => t
            .couplings
            .get(i)
            .map(|c| c.backlash.as_ref().map_or(c.loc, |b| b.loc))
            .unwrap_or_default(),
        _ => crate::model::Loc::default(),
    };
    (format!("train.couplings[{i}].backlash"), loc)
}

/// The eigenvalue of largest modulus of `m` with a positive imaginary part (an oscillating
/// pair), if the largest modulus is one's.
fn dominant_pair(m: &nalgebra::DMatrix<f64>) -> Option<(f64, f64)> {
    let ev = super::eigenvalues(m.clone())?;
    let (re, im) = ev
        .iter()
        .copied()
        .max_by(|a, b| a.0.hypot(a.1).total_cmp(&b.0.hypot(b.1)))?;
    // A real eigenvalue, or one well short of a sampled pair's angle: no cycle to forecast.
    (im.abs() > 1e-9 * re.hypot(im)).then_some((re, im.abs()))
}

/// The eigenvector of `m` at its eigenvalue `lambda`, by inverse iteration (normalised).
fn eigenvector(
    m: &nalgebra::DMatrix<f64>,
    (re, im): (f64, f64),
) -> Option<nalgebra::DVector<nalgebra::Complex<f64>>> {
    use nalgebra::{Complex, DMatrix, DVector};
    let dim = m.nrows();
    let shift = Complex::new(re, im) * (1.0 + 1e-10);
    let a = DMatrix::from_fn(dim, dim, |i, j| {
        Complex::new(m[(i, j)], 0.0)
            - if i == j {
                shift
            } else {
                Complex::new(0.0, 0.0)
            }
    })
    .lu();
    let mut v = DVector::from_element(dim, Complex::new(1.0, 0.0));
    for _ in 0..4 {
        v = a.solve(&v)?;
        let norm = v.norm();
        if !(norm.is_finite() && norm > 0.0) {
            return None;
        }
        v /= Complex::new(norm, 0.0);
    }
    Some(v)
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
