//! A scenario's acceptance: whether a closed-loop run shows what the scenario expects
//! (`expect:` in the model). A run tracks when it does not diverge, its error never runs away
//! (|e| at most [`RUNAWAY_FACTOR`] times the larger of the reference's excursion from its
//! start, max |w - w(0)|, and the initial error), and after the settling time |e| stays within the bound: `max_error`, by default
//! [`DEFAULT_RELATIVE_ERROR`] of that same scale up to one revolution ([`DEFAULT_SCALE_CAP`]),
//! and with that default, u does not sit at the
//! actuator limit for most of that time ([`SATURATED_FRACTION`]). Whatever the bound, a run
//! whose u keeps oscillating at a frequency the reference does not ask for (at rest, or well
//! above the reference's own while it moves), or whose e does so while u works at that
//! frequency, holds a limit cycle ([`limit_cycle`]): it fails
//! unless the scenario allows one (`allow_limit_cycle: true`), and the verdict says so either
//! way. A run over its bound after settling but back within it over the last fifth of that
//! time misses it in a transient ([`Judgement::Transient`]): it fails too, and the verdict
//! says when the error peaked and that the loop was not lost.

use crate::model::Expect;
use crate::sim::Trace;
use std::fmt;

/// The default tracking bound after settling, relative to the larger of the reference's
/// excursion max |w - w(0)| and the initial |e| (a move of 1 rad from 1000 turns is held to
/// the bound of a move of 1 rad from 0).
pub const DEFAULT_RELATIVE_ERROR: f64 = 0.01;

/// The largest scale of the default bound, rad: one revolution. A drive that runs many turns
/// is held within a share of a turn, not of the distance it has run (a press cylinder run up
/// to 20 rad/s over 10 s moves 190 rad, and 1 % of that, 1.9 rad, would pass a third of a
/// turn of error).
pub const DEFAULT_SCALE_CAP: f64 = std::f64::consts::TAU;

/// A run whose |e| ever exceeds this many times the reference's scale has run away.
pub const RUNAWAY_FACTOR: f64 = 100.0;

/// The largest fraction of the recorded samples after the settling time at which u may sit at
/// the actuator limit in a run that tracks: beyond it the loop has no authority left, whatever
/// the error (a default bound of 1 % of a long ramp's 10 rad lets a loop that is held at the
/// limit pass on its error alone).
pub const SATURATED_FRACTION: f64 = 0.5;

/// The least share of the searched signal's largest excursion (u less its trend, after
/// settling) that one sinusoid must explain for [`limit_cycle`] to call it a cycle. On the
/// shipped trains the cycles through a gap or a friction band explain 0.53 to 0.96 of it, the
/// estimators' answer to an encoder's counts at most 0.21 at rest and 0.11 in motion (a
/// broadband jitter).
pub const CYCLE_PURITY: f64 = 0.4;

/// The fewest periods of a cycle in its window: slower content is the settling trend.
pub const CYCLE_PERIODS: f64 = 5.0;

/// The fewest recorded samples of the reference's rest after settling that [`limit_cycle`]
/// looks at.
pub const CYCLE_MIN_SAMPLES: usize = 64;

/// The least amplitude of a cycle, relative to the run's max |u|: below it the oscillation is
/// rounding, not a drive working.
pub const CYCLE_FLOOR: f64 = 1.0e-3;

/// The recorded signal a [`LimitCycle`] was found in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CycleSignal {
    /// The input u: one sinusoid explains its excursions.
    Input,
    /// The tracking error e, where u's strongest sinusoid explains too little of u: a load
    /// coasting across its gap between short knocks of the motor's teeth puts its cycle in y,
    /// and in u only the knocks.
    Error,
}

/// A limit cycle: after the settling time u keeps oscillating at one frequency that the
/// reference does not ask for (a load rattling in a gap, a motor hunting in a friction band).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct LimitCycle {
    /// The amplitude of u's oscillation at `frequency` (u's unit: N m for a torque).
    pub amplitude: f64,
    /// The amplitude of the error's oscillation at `frequency` (y's unit).
    pub output: f64,
    /// The signal it was found in.
    pub seen_in: CycleSignal,
    /// Its frequency, Hz.
    pub frequency: f64,
    /// Where the window starts: the later of the settling time and the reference's last
    /// change, s.
    pub from: f64,
    /// The share of the largest deviation from its trend in the window of the signal it was
    /// found in that the oscillation explains (1 for a pure sinusoid).
    pub purity: f64,
    /// Whether it was found with the reference at rest (else while it moves, from the
    /// settling time).
    pub at_rest: bool,
}

impl fmt::Display for LimitCycle {
    /// `u swings +-a at f Hz from t s with the reference at rest` (or `while it moves`); found
    /// in the error, `y swings +-b at f Hz from t s ... (u +-a at that frequency)`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (what, amplitude) = match self.seen_in {
            CycleSignal::Input => ("u", self.amplitude),
            CycleSignal::Error => ("y", self.output),
        };
        write!(
            f,
            "{what} swings +-{amplitude:.2e} at {:.1} Hz from {:.3} s {}",
            self.frequency,
            self.from,
            if self.at_rest {
                "with the reference at rest"
            } else {
                "while the reference moves"
            }
        )?;
        match self.seen_in {
            CycleSignal::Input => Ok(()),
            CycleSignal::Error => write!(f, " (u +-{:.2e} at that frequency)", self.amplitude),
        }
    }
}

/// The verdict on one closed-loop run.
#[derive(Clone, Debug, PartialEq)]
pub enum Judgement {
    /// The run tracks: max |e| after `after` seconds is `error`, within `bound` (`None`: the
    /// reference and the initial error are zero, so only divergence is judged).
    Tracks {
        /// max |e| after settling.
        error: f64,
        /// The bound it met.
        bound: Option<f64>,
        /// The settling time, s.
        after: f64,
        /// The limit cycle the scenario allows (`allow_limit_cycle: true`), if the run holds
        /// one.
        cycle: Option<LimitCycle>,
    },
    /// The run meets its error bound, but holds a limit cycle the scenario does not allow.
    Cycles {
        /// The cycle.
        cycle: LimitCycle,
        /// max |e| after settling.
        error: f64,
        /// The settling time, s.
        after: f64,
    },
    /// The run meets its bound at the end but not after settling: max |e| after `after`
    /// seconds is `error` (first at `at` s), above `bound`, and over the last fifth of the
    /// time after settling |e| is at most `end`, within it. Not a lost loop but a transient
    /// the bound does not allow (a later move of the reference, a late friction reversal).
    Transient {
        /// max |e| after settling.
        error: f64,
        /// When it was reached, s.
        at: f64,
        /// The bound it missed.
        bound: f64,
        /// The settling time, s.
        after: f64,
        /// max |e| over the last fifth of the time after settling.
        end: f64,
    },
    /// The run lost tracking.
    Lost {
        /// Why, in words.
        reason: String,
    },
    /// The run lost tracking, as the scenario expects (`expect: { diverges: true }`).
    DivergedAsExpected {
        /// How.
        reason: String,
    },
    /// The scenario expects the run to lose tracking, but it tracked.
    DidNotDiverge {
        /// max |e| after settling.
        error: f64,
    },
}

impl Judgement {
    /// The limit cycle the run holds, allowed or not.
    pub fn cycle(&self) -> Option<&LimitCycle> {
        match self {
            Judgement::Tracks { cycle, .. } => cycle.as_ref(),
            Judgement::Cycles { cycle, .. } => Some(cycle),
            _ => None,
        }
    }

    /// Whether the run showed what the scenario expects.
    pub fn passed(&self) -> bool {
        matches!(
            self,
            Judgement::Tracks { .. } | Judgement::DivergedAsExpected { .. }
        )
    }
}

impl fmt::Display for Judgement {
    /// One line: `tracks (...)`, `tracking lost: ...`, ...
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Judgement::Tracks {
                error,
                bound,
                after,
                cycle,
            } => {
                match bound {
                    Some(b) => write!(
                        f,
                        "tracks (max|e| after {after:.3} s {error:.3e} <= {b:.3e})"
                    )?,
                    None => write!(
                        f,
                        "tracks (max|e| after {after:.3} s {error:.3e}; zero reference, only divergence judged)"
                    )?,
                }
                match cycle {
                    Some(c) => write!(f, ", with a limit cycle (allowed): {c}"),
                    None => Ok(()),
                }
            }
            Judgement::Cycles {
                cycle,
                error,
                after,
            } => write!(
                f,
                "limit cycle: {cycle} (max|e| after {after:.3} s {error:.3e}); a drive that \
                 hums fails unless the scenario allows it (`expect: {{ allow_limit_cycle: true }}`)"
            ),
            Judgement::Transient {
                error,
                at,
                bound,
                after,
                end,
            } => write!(
                f,
                "misses its bound in a transient: max|e| after {after:.3} s is {error:.3e} at \
                 {at:.3} s, above the bound {bound:.3e}, and back within it at the end (max|e| \
                 {end:.3e} over the last fifth of the run after settling)"
            ),
            Judgement::Lost { reason } => write!(f, "tracking lost: {reason}"),
            Judgement::DivergedAsExpected { reason } => {
                write!(f, "loses tracking, as expected ({reason})")
            }
            Judgement::DidNotDiverge { error } => write!(
                f,
                "expected to lose tracking, but tracked (max|e| after settling {error:.3e})"
            ),
        }
    }
}

/// Why the run lost tracking at the actuator, if it did: |u| at `limit` in more than
/// [`SATURATED_FRACTION`] of the recorded samples after `after` (`None` without recorded
/// samples there).
fn saturated(after: f64, trace: &Trace, limit: f64) -> Option<String> {
    let late: Vec<f64> = trace
        .t
        .iter()
        .zip(&trace.u)
        .filter(|(t, _)| **t >= after)
        .map(|(_, u)| u.abs())
        .collect();
    if late.is_empty() {
        return None;
    }
    let pinned = late.iter().filter(|u| **u >= limit).count() as f64 / late.len() as f64;
    (pinned > SATURATED_FRACTION).then(|| {
        format!(
            "u sat at the actuator limit {limit:.3e} in {:.0} % of the samples after {after:.3} s \
             (more than {:.0} %): the loop has no authority left",
            100.0 * pinned,
            100.0 * SATURATED_FRACTION
        )
    })
}

/// The recorded samples of `trace` (n), the first after the reference's last change (where
/// it is at rest: |w - w_final| at most 1e-9 of max(1, max |w|) from there on) and the first
/// at or after the settling time `after`; `None` without samples.
fn windows(after: f64, trace: &Trace) -> Option<(usize, usize, usize)> {
    let n = trace.t.len().min(trace.u.len()).min(trace.w.len());
    let w_end = *trace.w.get(n.checked_sub(1)?)?;
    let tol = 1.0e-9 * trace.metrics.max_abs_w.max(1.0);
    let rest = trace.w[..n]
        .iter()
        .rposition(|w| (w - w_end).abs() > tol)
        .map_or(0, |i| i + 1);
    Some((n, rest, trace.t[..n].partition_point(|t| *t < after)))
}

/// u's swing grows by at least this factor from the first to the last fifth of the rest
/// window, and by [`GROWTH_STEP`] from each fifth to the next, for [`growing`] to call the
/// loop unstable.
pub const GROWTH_FACTOR: f64 = 4.0;

/// The least growth of u's swing from one fifth of the rest window to the next in
/// [`growing`]: a loop unstable grows in each (a knock or a load that steps once and then
/// holds does not).
pub const GROWTH_STEP: f64 = 1.1;

/// Why the loop is unstable in `trace`, if u's oscillation grows at rest: over the recorded
/// samples after `after` where the reference no longer changes (as [`limit_cycle`] finds them,
/// at least [`CYCLE_MIN_SAMPLES`]), u's swing (max - min) in each fifth is at least
/// [`GROWTH_STEP`] times the fifth's before (or u reaches the actuator `limit` in it, which
/// caps its swing), the last is at least [`GROWTH_FACTOR`] times the first and at least
/// [`CYCLE_FLOOR`] of the run's max |u|. A loop unstable by a few 1/s grows so within a run
/// and ends within its bound, where the bound alone would pass it; a settling transient
/// shrinks, and a limit cycle holds its swing.
pub fn growing(after: f64, trace: &Trace, limit: Option<f64>) -> Option<String> {
    let (n, rest, settled) = windows(after, trace)?;
    let start = rest.max(settled);
    if n.saturating_sub(start) < CYCLE_MIN_SAMPLES {
        return None;
    }
    let len = (n - start) / 5;
    // Each fifth's swing, and whether u reaches the actuator limit in it.
    let fifths: Vec<(f64, bool)> = (0..5)
        .map(|k| {
            let part = &trace.u[start + k * len..start + (k + 1) * len];
            let (lo, hi) = part
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), u| {
                    (lo.min(*u), hi.max(*u))
                });
            let pinned = limit.is_some_and(|l| lo <= -l || hi >= l);
            (hi - lo, pinned)
        })
        .collect();
    let swings: Vec<f64> = fifths.iter().map(|f| f.0).collect();
    let (first, last) = (swings[0], swings[4]);
    // A fifth at the actuator limit has its swing capped: it counts as growing on.
    let rising = fifths
        .windows(2)
        .all(|p| p[1].1 || p[1].0 >= GROWTH_STEP * p[0].0);
    (rising
        && last >= GROWTH_FACTOR * first
        && last >= CYCLE_FLOOR * trace.metrics.max_abs_u
        && last.is_finite())
    .then(|| {
        let shown: Vec<String> = swings.iter().map(|s| format!("{s:.2e}")).collect();
        format!(
            "the loop is unstable: with the reference at rest from {:.3} s, u's swing grows in \
             each fifth of the rest of the run ({}), {:.1} times from the first to the last",
            trace.t[start],
            shown.join(", "),
            last / first.max(f64::MIN_POSITIVE)
        )
    })
}

/// The limit cycle of `trace` after the settling time `after`, if it holds one.
///
/// - *At rest.* Over the recorded samples after `after` where the reference no longer changes
///   (|w - w_final| at most 1e-9 of max(1, max |w|)), when there are at least
///   [`CYCLE_MIN_SAMPLES`] of them: u less its least-squares line (the holding torque and the
///   settling trend) is searched for its strongest sinusoid between [`CYCLE_PERIODS`] periods
///   in the window and a quarter of the recording rate.
/// - *In motion*, when the reference does not come to rest so: over every sample after
///   `after`, the reference's own frequency is f_w = max |w''| / (2 pi max |w'|) (differences
///   of the recorded w; a sine's frequency exactly); u less its centred moving average over
///   1 / (2 f_lo) is searched from f_lo = max([`CYCLE_PERIODS`] / window, [`CYCLE_MOTION_FACTOR`]
///   f_w), and the amplitude found is divided by that filter's gain there. A reference too
///   rough for that band (f_lo above an eighth of the recording rate) is not judged in motion.
///
/// The search is a geometric grid refined about its best point. A cycle is a sinusoid that
/// explains at least [`CYCLE_PURITY`] of the searched signal's largest excursion and is at
/// least [`CYCLE_FLOOR`] of the run's max |u|. Where u holds none, the error e is searched the
/// same way ([`CycleSignal::Error`]): a sinusoid that explains [`CYCLE_PURITY`] of e's
/// excursions, at least [`CYCLE_FLOOR`] of the run's max |e|, and with u's own amplitude at
/// its frequency at least [`CYCLE_FLOOR`] of max |u| (the drive works at it). Windows longer
/// than 20,000 samples are strided.
pub fn limit_cycle(after: f64, trace: &Trace) -> Option<LimitCycle> {
    let (n, rest, settled) = windows(after, trace)?;
    let (start, at_rest) = if n.saturating_sub(rest.max(settled)) >= CYCLE_MIN_SAMPLES {
        (rest.max(settled), true)
    } else {
        (settled, false)
    };
    let u = deviation(trace, &trace.u, start, n, at_rest)?;
    let e = (trace.e.len() >= n)
        .then(|| deviation(trace, &trace.e, start, n, at_rest))
        .flatten();
    let m = &trace.metrics;
    let cycle = |seen_in: CycleSignal, (peak, frequency, purity): (f64, f64, f64)| {
        let amplitude = match seen_in {
            CycleSignal::Input => peak,
            CycleSignal::Error => u.amplitude_at(frequency),
        };
        LimitCycle {
            amplitude,
            output: match (seen_in, &e) {
                (CycleSignal::Error, _) => peak,
                (CycleSignal::Input, Some(e)) => e.amplitude_at(frequency),
                (CycleSignal::Input, None) => 0.0,
            },
            seen_in,
            frequency,
            from: u.from,
            purity,
            at_rest,
        }
    };
    let in_u = u
        .strongest()
        .map(|found| cycle(CycleSignal::Input, found))
        .filter(|c| c.purity >= CYCLE_PURITY && c.amplitude >= CYCLE_FLOOR * m.max_abs_u);
    in_u.or_else(|| {
        let found = e.as_ref()?.strongest()?;
        Some(cycle(CycleSignal::Error, found)).filter(|c| {
            c.purity >= CYCLE_PURITY
                && c.output >= CYCLE_FLOOR * m.max_abs_e
                && c.amplitude >= CYCLE_FLOOR * m.max_abs_u
        })
    })
}

/// How far above the reference's own frequency a cycle in motion is looked for: u follows the
/// reference and its low harmonics (a friction's reversal), which this keeps out.
pub const CYCLE_MOTION_FACTOR: f64 = 10.0;

/// A recorded signal after settling, less its trend, ready for the search.
struct Deviation {
    /// The signal less its least-squares line (at rest) or its centred moving average (in
    /// motion).
    dev: Vec<f64>,
    /// The spacing, s.
    dt: f64,
    /// The lowest frequency searched, Hz.
    lo: f64,
    /// Where the deviation starts, s.
    from: f64,
    /// In motion, the moving average's length in samples (its gain is corrected for).
    average: Option<usize>,
}

impl Deviation {
    /// The strongest sinusoid: (amplitude, frequency, amplitude over max |dev|).
    fn strongest(&self) -> Option<(f64, f64, f64)> {
        let (amplitude, frequency, purity) = strongest(&self.dev, self.dt, self.lo)?;
        Some((amplitude / self.gain(frequency), frequency, purity))
    }

    /// The amplitude of the signal's sinusoid at `f`.
    fn amplitude_at(&self, f: f64) -> f64 {
        amplitude_at(&self.dev, self.dt, f) / self.gain(f)
    }

    /// The detrending's gain at `f`: 1 less a centred moving average's sinc(pi f T), T its
    /// length (1 at rest: the line takes out only what is slower than the window).
    fn gain(&self, f: f64) -> f64 {
        self.average.map_or(1.0, |len| {
            let x = std::f64::consts::PI * f * len as f64 * self.dt;
            1.0 - x.sin() / x
        })
    }
}

/// The signal `x` of `trace` over samples `start .. n` (strided to at most 20,000), less its
/// trend:
/// - at rest, less its least-squares line (the holding torque and the settling trend),
///   searched from [`CYCLE_PERIODS`] periods in the window;
/// - in motion, less its centred moving average over 1 / (2 f_lo), searched from f_lo =
///   max([`CYCLE_PERIODS`] / window, [`CYCLE_MOTION_FACTOR`] f_w), f_w = max |w''| / (2 pi
///   max |w'|) the reference's own frequency (`None` where f_lo is above an eighth of the
///   recording rate).
fn deviation(trace: &Trace, x: &[f64], start: usize, n: usize, at_rest: bool) -> Option<Deviation> {
    let stride = (n - start).div_ceil(20_000).max(1);
    let idx: Vec<usize> = (start..n).step_by(stride).collect();
    let t: Vec<f64> = idx.iter().map(|&i| trace.t[i]).collect();
    let u: Vec<f64> = idx.iter().map(|&i| x[i]).collect();
    let w: Vec<f64> = idx.iter().map(|&i| trace.w[i]).collect();
    let m = t.len();
    if m < CYCLE_MIN_SAMPLES || !u.iter().chain(&w).all(|v| v.is_finite()) {
        return None;
    }
    let dt = (t[m - 1] - t[0]) / (m - 1) as f64;
    if dt <= 0.0 {
        return None;
    }
    let span = t[m - 1] - t[0];
    if at_rest {
        let mf = m as f64;
        let (tm, um) = (t.iter().sum::<f64>() / mf, u.iter().sum::<f64>() / mf);
        let stt: f64 = t.iter().map(|x| (x - tm) * (x - tm)).sum();
        let stu: f64 = t.iter().zip(&u).map(|(x, v)| (x - tm) * (v - um)).sum();
        let slope = stu / stt;
        let dev = t
            .iter()
            .zip(&u)
            .map(|(x, v)| v - um - slope * (x - tm))
            .collect();
        return Some(Deviation {
            dev,
            dt,
            lo: CYCLE_PERIODS / span,
            from: t[0],
            average: None,
        });
    }
    let d1: Vec<f64> = w.windows(2).map(|p| (p[1] - p[0]) / dt).collect();
    let d2 = d1
        .windows(2)
        .fold(0.0_f64, |a, p| a.max((p[1] - p[0]).abs() / dt));
    let d1 = d1.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    let f_w = if d1 > 0.0 {
        d2 / (std::f64::consts::TAU * d1)
    } else {
        0.0
    };
    let lo = (CYCLE_PERIODS / span).max(CYCLE_MOTION_FACTOR * f_w);
    if lo > 0.125 / dt {
        return None;
    }
    // A centred moving average over 1 / (2 lo), an odd count of samples.
    let half = ((0.25 / lo / dt).round() as usize).max(1);
    let len = 2 * half + 1;
    if u.len() < len + CYCLE_MIN_SAMPLES {
        return None;
    }
    let mut sum: f64 = u[..len].iter().sum();
    let mut dev = Vec::with_capacity(u.len() - len + 1);
    for k in half..u.len() - half {
        if k > half {
            sum += u[k + half] - u[k - half - 1];
        }
        dev.push(u[k] - sum / len as f64);
    }
    Some(Deviation {
        dev,
        dt,
        lo,
        from: t[half],
        average: Some(len),
    })
}

/// The amplitude of `dev`'s sinusoid at `f` (samples `dt` apart): 2 |sum dev_k z^k| / m with
/// z = e^(-i 2 pi f dt), z^k by recurrence.
fn amplitude_at(dev: &[f64], dt: f64, f: f64) -> f64 {
    let (zs, zc) = (-std::f64::consts::TAU * f * dt).sin_cos();
    let (mut re, mut im, mut pr, mut pi) = (0.0, 0.0, 1.0, 0.0);
    for v in dev {
        re += v * pr;
        im += v * pi;
        (pr, pi) = (pr * zc - pi * zs, pr * zs + pi * zc);
    }
    2.0 * f64::hypot(re, im) / dev.len() as f64
}

/// The strongest sinusoid of `dev` (samples `dt` apart) between `lo` and a quarter of the
/// sample rate: (amplitude, frequency, amplitude over max |dev|), `None` when the band is
/// empty or `dev` is zero.
fn strongest(dev: &[f64], dt: f64, lo: f64) -> Option<(f64, f64, f64)> {
    let peak = dev.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    let hi = 0.25 / dt;
    if !(peak > 0.0 && lo > 0.0 && hi > lo) {
        return None;
    }
    let amplitude = |f: f64| amplitude_at(dev, dt, f);
    const GRID: usize = 400;
    let ratio = (hi / lo).powf(1.0 / (GRID - 1) as f64);
    let best = |fs: &mut dyn Iterator<Item = f64>| {
        fs.map(|f| (amplitude(f), f))
            .fold((0.0, lo), |b, x| if x.0 > b.0 { x } else { b })
    };
    let (_, f0) = best(&mut (0..GRID).map(|i| lo * ratio.powi(i as i32)));
    // Refined over the grid's step either side.
    let (amp, f) = best(&mut (0..=40).map(|i| f0 * ratio.powf(f64::from(i) / 20.0 - 1.0)));
    Some((amp, f, amp / peak))
}

/// Judges `trace`, run with settling time `after` and the actuator limit `limit`, against
/// `expect`. With the default bound, a run that holds |u| at the limit in more than
/// [`SATURATED_FRACTION`] of its recorded samples after the settling time has lost tracking; an
/// explicit `max_error` is the user's own acceptance and is judged alone.
pub fn judge(expect: &Expect, after: f64, trace: &Trace, limit: Option<f64>) -> Judgement {
    let m = &trace.metrics;
    let scale = m.w_excursion.max(m.initial_abs_e);
    let bound = match expect {
        Expect::Track {
            max_error: Some(b), ..
        } => Some(b.value),
        _ if scale > 0.0 => Some(DEFAULT_RELATIVE_ERROR * scale.min(DEFAULT_SCALE_CAP)),
        _ => None,
    };
    // Over the bound after settling, but within it at the end: a transient, not a lost loop.
    let transient = bound.filter(|b| {
        trace.diverged_at.is_none()
            && !(scale > 0.0 && m.max_abs_e > RUNAWAY_FACTOR * scale)
            && m.samples_after_settle > 0
            && m.max_abs_e_after_settle > *b
            && m.max_abs_e_end <= *b
    });
    let lost = if let Some(t) = trace.diverged_at {
        Some(format!(
            "the run diverged at t = {t:.4} s (the state became non-finite or |y - w| exceeded 1e6)"
        ))
    } else if scale > 0.0 && m.max_abs_e > RUNAWAY_FACTOR * scale {
        Some(format!(
            "|e| ran away to {:.3e}, over {RUNAWAY_FACTOR} times the reference's scale {scale:.3e}",
            m.max_abs_e
        ))
    } else if m.samples_after_settle == 0 {
        Some(format!("the run ended before the settling time {after} s"))
    } else {
        let default_bound = matches!(
            expect,
            Expect::Track {
                max_error: None,
                ..
            }
        );
        bound
            // A NaN error fails the bound too.
            .filter(|b| m.max_abs_e_after_settle.is_nan() || m.max_abs_e_after_settle > *b)
            .map(|b| {
                format!(
                    "max|e| after {after:.3} s is {:.3e}, above the bound {b:.3e}",
                    m.max_abs_e_after_settle
                )
            })
            .or_else(|| {
                limit
                    .filter(|_| default_bound)
                    .and_then(|l| saturated(after, trace, l))
            })
            .or_else(|| growing(after, trace, limit))
    };
    match (expect, lost) {
        (Expect::Diverges(_), Some(reason)) => Judgement::DivergedAsExpected { reason },
        (Expect::Diverges(_), None) => Judgement::DidNotDiverge {
            error: m.max_abs_e_after_settle,
        },
        (Expect::Track { .. }, Some(reason)) => match transient {
            Some(bound) => Judgement::Transient {
                error: m.max_abs_e_after_settle,
                at: m.t_max_abs_e_after_settle,
                bound,
                after,
                end: m.max_abs_e_end,
            },
            None => Judgement::Lost { reason },
        },
        (
            Expect::Track {
                allow_limit_cycle, ..
            },
            None,
        ) => {
            let error = m.max_abs_e_after_settle;
            match limit_cycle(after, trace) {
                Some(cycle) if allow_limit_cycle.is_none() => Judgement::Cycles {
                    cycle,
                    error,
                    after,
                },
                cycle => Judgement::Tracks {
                    error,
                    bound,
                    after,
                    cycle,
                },
            }
        }
    }
}
