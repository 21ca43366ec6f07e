//! The acceptance of a scenario run (`expect:`), as a table over hand-made metrics: the default
//! bound is 1 % of the larger of the reference's excursion from its start and the initial error, an explicit bound
//! replaces it, a run-away or a diverged run loses tracking, and `diverges` inverts the verdict.

use gearforge_core::model::{Expect, Loc, Located};
use gearforge_core::scenario::{Judgement, judge};
use gearforge_core::sim::{Metrics, Trace};

fn trace(excursion: f64, e0: f64, max_e: f64, after: f64, diverged: Option<f64>) -> Trace {
    Trace {
        metrics: Metrics {
            max_abs_e: max_e,
            max_abs_e_after_settle: after,
            // The error after settling is still there at the end.
            max_abs_e_end: after,
            samples: 100,
            samples_after_settle: 50,
            // The peak |w| does not set the scale: a reference far from 0 moves as far.
            max_abs_w: 1.0e4 + excursion,
            w_excursion: excursion,
            initial_abs_e: e0,
            ..Metrics::default()
        },
        diverged_at: diverged,
        ..Trace::default()
    }
}

fn track(max_error: Option<f64>) -> Expect {
    Expect::Track {
        max_error: max_error.map(|value| Located {
            value,
            loc: Loc::default(),
        }),
        after: None,
        allow_limit_cycle: None,
    }
}

#[test]
fn judgement_table() {
    let diverges = Expect::Diverges(Loc::default());
    // (expect, max |w - w(0)|, |e0|, max|e|, max|e| after, diverged, passed, what the line says)
    type Row = (Expect, f64, f64, f64, f64, Option<f64>, bool, &'static str);
    let rows: Vec<Row> = vec![
        (track(None), 2.0, 0.0, 0.5, 0.019, None, true, "<= 2.000e-2"),
        (
            track(None),
            2.0,
            0.0,
            0.5,
            0.021,
            None,
            false,
            "above the bound 2.000e-2",
        ),
        // The initial error sets the scale when it is larger than the reference.
        (track(None), 0.0, 3.0, 3.0, 0.029, None, true, "<= 3.000e-2"),
        (
            track(Some(0.5)),
            2.0,
            0.0,
            0.5,
            0.4,
            None,
            true,
            "<= 5.000e-1",
        ),
        (
            track(Some(0.5)),
            2.0,
            0.0,
            0.5,
            0.6,
            None,
            false,
            "above the bound 5.000e-1",
        ),
        // |e| once over 100 x the scale: ran away, however small it is later.
        (track(None), 1.0, 0.0, 150.0, 0.0, None, false, "ran away"),
        (
            track(None),
            1.0,
            0.0,
            0.5,
            0.0,
            Some(1.25),
            false,
            "diverged at t = 1.2500 s",
        ),
        // Zero reference and zero start: only divergence is judged.
        (
            track(None),
            0.0,
            0.0,
            1e-3,
            1e-3,
            None,
            true,
            "only divergence judged",
        ),
        (
            diverges.clone(),
            1.0,
            0.0,
            0.5,
            0.0,
            Some(2.0),
            true,
            "loses tracking, as expected",
        ),
        (
            diverges,
            1.0,
            0.0,
            0.5,
            0.001,
            None,
            false,
            "expected to lose tracking",
        ),
    ];
    for (expect, w, e0, max_e, after, div, passed, says) in rows {
        let j = judge(&expect, 2.5, &trace(w, e0, max_e, after, div), None);
        assert_eq!(j.passed(), passed, "{j}");
        assert!(j.to_string().contains(says), "{j} should say {says}");
    }
}

#[test]
fn the_default_bound_of_a_long_run_is_a_share_of_one_revolution() {
    // A run-up of 190 rad: 1 % of one revolution, 6.283e-2, not 1.9 rad; a 3 rad move keeps
    // 1 % of its own excursion. The run-away scale stays the excursion.
    let turn = std::f64::consts::TAU;
    for (excursion, late, passed) in [
        (190.0, 0.06, true),
        (190.0, 0.07, false),
        (3.0, 0.029, true),
        (3.0, 0.031, false),
    ] {
        let j = judge(
            &track(None),
            2.5,
            &trace(excursion, 0.0, late, late, None),
            None,
        );
        assert_eq!(j.passed(), passed, "{excursion} {late}: {j}");
        let bound = 0.01 * f64::min(excursion, turn);
        assert!(j.to_string().contains(&format!("{bound:.3e}")), "{j}");
    }
    // 150 rad of error is over the capped bound but not a run-away of a 190 rad run.
    let j = judge(
        &track(None),
        2.5,
        &trace(190.0, 0.0, 150.0, 150.0, None),
        None,
    );
    assert!(!j.to_string().contains("ran away"), "{j}");
}

#[test]
fn an_error_over_the_bound_that_is_gone_at_the_end_is_a_transient_not_a_lost_loop() {
    // max |e| after settling 0.6 at t = 3.1 s against the bound 0.5: at the end 0.2 is a
    // transient, 0.5 (the bound itself) still is, 0.55 is not.
    for (end, transient) in [(0.2, true), (0.5, true), (0.55, false)] {
        let mut t = trace(2.0, 0.0, 0.6, 0.6, None);
        t.metrics.t_max_abs_e_after_settle = 3.1;
        t.metrics.max_abs_e_end = end;
        let j = judge(&track(Some(0.5)), 2.5, &t, None);
        assert!(!j.passed(), "{j}");
        assert_eq!(matches!(j, Judgement::Transient { .. }), transient, "{j}");
        let says = j.to_string();
        if transient {
            assert!(
                says.contains("misses its bound in a transient")
                    && says.contains("at 3.100 s")
                    && says.contains("above the bound 5.000e-1"),
                "{says}"
            );
        } else {
            assert!(says.starts_with("tracking lost: "), "{says}");
        }
    }
    // A run-away or a diverged run is lost, whatever its end.
    for (max_e, diverged) in [(250.0, None), (0.6, Some(2.9))] {
        let mut t = trace(2.0, 0.0, max_e, 0.6, diverged);
        t.metrics.max_abs_e_end = 0.1;
        let j = judge(&track(Some(0.5)), 2.5, &t, None);
        assert!(matches!(j, Judgement::Lost { .. }), "{j}");
    }
}

#[test]
fn a_run_that_ends_before_settling_does_not_track() {
    let mut t = trace(1.0, 0.0, 0.1, 0.0, None);
    t.metrics.samples_after_settle = 0;
    let j = judge(&track(None), 2.5, &t, None);
    assert!(matches!(j, Judgement::Lost { .. }), "{j}");
}

#[test]
fn a_run_that_holds_u_at_the_actuator_limit_has_lost_tracking_whatever_its_error() {
    // 100 samples, the second half after the settling time; u at the 2 N m limit in the last k
    // of those 50. With the default bound, above half of them the run is lost; at half, or
    // without a limit, the error decides.
    use gearforge_core::scenario::SATURATED_FRACTION;
    let run = |k: usize| {
        let mut t = trace(1.0, 0.0, 1e-3, 1e-3, None);
        t.t = (0..100).map(|i| f64::from(i) * 0.05).collect();
        t.u = (0..100)
            .map(|i| if i >= 100 - k { -2.0 } else { 0.5 })
            .collect();
        t
    };
    let tracks = |k: usize, limit: Option<f64>| {
        let t = run(k);
        judge(&track(None), 2.5, &t, limit)
    };
    assert!((SATURATED_FRACTION - 0.5).abs() < 1e-12);
    assert!(tracks(10, Some(2.0)).passed());
    assert!(tracks(25, Some(2.0)).passed(), "half is not more than half");
    let lost = tracks(26, Some(2.0));
    assert!(!lost.passed());
    assert!(
        lost.to_string()
            .contains("in 52 % of the samples after 2.500 s"),
        "{lost}"
    );
    assert!(tracks(50, None).passed());
    // A bound the user gave is their own acceptance: it stands alone.
    let t = run(50);
    let given = track(Some(0.5));
    assert!(judge(&given, 2.5, &t, Some(2.0)).passed());
    assert!(
        tracks(50, Some(2.5)).passed(),
        "below the limit is not at it"
    );
    // A run already lost stays lost, with its own reason.
    let mut t = run(50);
    t.metrics.max_abs_e_after_settle = 1.0;
    let j = judge(&track(None), 2.5, &t, Some(2.0));
    assert!(j.to_string().contains("above the bound"), "{j}");
}
