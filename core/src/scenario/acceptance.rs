//! A scenario's acceptance: whether a closed-loop run shows what the scenario expects
//! (`expect:` in the model). A run tracks when it does not diverge, its error never runs away
//! (|e| at most [`RUNAWAY_FACTOR`] times the larger of the reference's peak and the initial
//! error), and after the settling time |e| stays within the bound: `max_error`, by default
//! [`DEFAULT_RELATIVE_ERROR`] of that same scale, and with that default, u does not sit at the
//! actuator limit for most of that time ([`SATURATED_FRACTION`]).

use crate::model::Expect;
use crate::sim::Trace;
use std::fmt;

/// The default tracking bound after settling, relative to the larger of the reference's peak
/// |w| and the initial |e|.
pub const DEFAULT_RELATIVE_ERROR: f64 = 0.01;

/// A run whose |e| ever exceeds this many times the reference's scale has run away.
pub const RUNAWAY_FACTOR: f64 = 100.0;

/// The largest fraction of the recorded samples after the settling time at which u may sit at
/// the actuator limit in a run that tracks: beyond it the loop has no authority left, whatever
/// the error (a default bound of 1 % of a long ramp's 10 rad lets a loop that is held at the
/// limit pass on its error alone).
pub const SATURATED_FRACTION: f64 = 0.5;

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
                bound: Some(b),
                after,
            } => write!(
                f,
                "tracks (max|e| after {after:.3} s {error:.3e} <= {b:.3e})"
            ),
            Judgement::Tracks {
                error,
                bound: None,
                after,
            } => write!(
                f,
                "tracks (max|e| after {after:.3} s {error:.3e}; zero reference, only divergence judged)"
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

/// Judges `trace`, run with settling time `after` and the actuator limit `limit`, against
/// `expect`. With the default bound, a run that holds |u| at the limit in more than
/// [`SATURATED_FRACTION`] of its recorded samples after the settling time has lost tracking; an
/// explicit `max_error` is the user's own acceptance and is judged alone.
pub fn judge(expect: &Expect, after: f64, trace: &Trace, limit: Option<f64>) -> Judgement {
    let m = &trace.metrics;
    let scale = m.max_abs_w.max(m.initial_abs_e);
    let bound = match expect {
        Expect::Track {
            max_error: Some(b), ..
        } => Some(b.value),
        _ if scale > 0.0 => Some(DEFAULT_RELATIVE_ERROR * scale),
        _ => None,
    };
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
    };
    match (expect, lost) {
        (Expect::Diverges(_), Some(reason)) => Judgement::DivergedAsExpected { reason },
        (Expect::Diverges(_), None) => Judgement::DidNotDiverge {
            error: m.max_abs_e_after_settle,
        },
        (Expect::Track { .. }, Some(reason)) => Judgement::Lost { reason },
        (Expect::Track { .. }, None) => Judgement::Tracks {
            error: m.max_abs_e_after_settle,
            bound,
            after,
        },
    }
}
