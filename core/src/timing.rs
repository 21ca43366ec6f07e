//! Where a derivation spends its time, by stage: what `gearforge derive --timings` prints.
//!
//! Recording is off unless [`record`] is called; a span then reads the clock twice. Time is
//! exclusive: a span nested in another (simplification inside the structure) is counted to its
//! own stage only.
//!
//! ```
//! use gearforge_core::timing::{self, Stage};
//! let (v, t) = timing::record(|| timing::span(Stage::Printing, || 2 + 2));
//! assert_eq!(v, 4);
//! assert_eq!(t.calls(Stage::Printing), 1);
//! assert_eq!(t.calls(Stage::Load), 0);
//! ```

use std::cell::RefCell;
use std::time::{Duration, Instant};

/// A stage of `derive`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// Reading, parsing and validating the model.
    Load,
    /// The Lagrangian and the equations of motion.
    Lagrangian,
    /// Eliminating every coordinate but the output.
    Elimination,
    /// The unknown-parameter structure (lumped unknowns, affine forms), less the two below.
    Structure,
    /// egg's simplification of the printed coefficients, with their verification.
    Simplification,
    /// Interval enclosures (subdivided over the parameter box).
    Intervals,
    /// The report (text, JSON or LaTeX).
    Printing,
}

impl Stage {
    /// Every stage, in pipeline order.
    pub const ALL: [Stage; 7] = [
        Stage::Load,
        Stage::Lagrangian,
        Stage::Elimination,
        Stage::Structure,
        Stage::Simplification,
        Stage::Intervals,
        Stage::Printing,
    ];

    /// Its name in the breakdown.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Load => "load",
            Stage::Lagrangian => "lagrangian",
            Stage::Elimination => "elimination",
            Stage::Structure => "structure",
            Stage::Simplification => "simplification",
            Stage::Intervals => "intervals",
            Stage::Printing => "printing",
        }
    }

    fn index(self) -> usize {
        Stage::ALL.iter().position(|s| *s == self).unwrap_or(0)
    }
}

/// The recorded breakdown: exclusive time and number of spans per stage.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Timings {
    time: [Duration; 7],
    calls: [u64; 7],
}

impl Timings {
    /// The exclusive time of a stage.
    pub fn time(&self, s: Stage) -> Duration {
        self.time[s.index()]
    }

    /// How many spans of a stage were recorded.
    pub fn calls(&self, s: Stage) -> u64 {
        self.calls[s.index()]
    }

    /// The sum over the stages.
    pub fn total(&self) -> Duration {
        self.time.iter().sum()
    }

    /// One line per stage: time in ms, share of the total, number of spans.
    pub fn table(&self) -> String {
        let total = self.total().as_secs_f64().max(f64::MIN_POSITIVE);
        let mut out = String::from("stage             time (ms)  share  spans\n");
        for s in Stage::ALL {
            let t = self.time(s).as_secs_f64();
            out += &format!(
                "{:<16} {:>10.3} {:>5.1}% {:>6}\n",
                s.name(),
                t * 1e3,
                100.0 * t / total,
                self.calls(s)
            );
        }
        out += &format!("{:<16} {:>10.3}\n", "total", total * 1e3);
        out
    }
}

struct Recorder {
    timings: Timings,
    /// Open spans: stage and the time of their children so far.
    stack: Vec<(Stage, Duration)>,
}

thread_local! {
    static RECORDER: RefCell<Option<Recorder>> = const { RefCell::new(None) };
}

/// Runs `f` with recording on (on this thread) and returns its value and the breakdown.
pub fn record<T>(f: impl FnOnce() -> T) -> (T, Timings) {
    let previous = RECORDER.with(|r| {
        r.borrow_mut().replace(Recorder {
            timings: Timings::default(),
            stack: Vec::new(),
        })
    });
    let value = f();
    let rec = RECORDER.with(|r| std::mem::replace(&mut *r.borrow_mut(), previous));
    (value, rec.map(|r| r.timings).unwrap_or_default())
}

/// Runs `f` as a span of `stage` (no clock read when recording is off).
pub fn span<T>(stage: Stage, f: impl FnOnce() -> T) -> T {
    let on = RECORDER.with(|r| {
        r.borrow_mut().as_mut().map(|rec| {
            rec.stack.push((stage, Duration::ZERO));
        })
    });
    if on.is_none() {
        return f();
    }
    let start = Instant::now();
    let value = f();
    let elapsed = start.elapsed();
    RECORDER.with(|r| {
        if let Some(rec) = r.borrow_mut().as_mut()
            && let Some((s, children)) = rec.stack.pop()
        {
            let i = s.index();
            rec.timings.time[i] += elapsed.saturating_sub(children);
            rec.timings.calls[i] += 1;
            if let Some(parent) = rec.stack.last_mut() {
                parent.1 += elapsed;
            }
        }
    });
    value
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nested_time_is_exclusive() {
        // The nested span's time is not counted to its parent as well: the sum over the
        // stages stays within the wall-clock time of the whole.
        let sleep = |ms| std::thread::sleep(Duration::from_millis(ms));
        let start = Instant::now();
        let ((), t) = record(|| {
            span(Stage::Structure, || {
                sleep(20);
                span(Stage::Simplification, || sleep(30));
            })
        });
        let wall = start.elapsed();
        assert!(t.time(Stage::Simplification) >= Duration::from_millis(30));
        assert!(t.time(Stage::Structure) >= Duration::from_millis(20));
        assert!(t.total() <= wall, "{t:?} against {wall:?}");
        assert_eq!(t.calls(Stage::Structure), 1);
        assert_eq!(t.calls(Stage::Simplification), 1);
    }

    #[test]
    fn nothing_is_recorded_outside_record() {
        span(Stage::Load, || ());
        let ((), t) = record(|| ());
        assert_eq!(t.calls(Stage::Load), 0);
    }
}
