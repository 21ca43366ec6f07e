//! A limit cycle at rest (`scenario::limit_cycle`): u that keeps oscillating at one frequency
//! after settling while the reference no longer changes fails the scenario unless it allows
//! one (`expect: { allow_limit_cycle: true }`). Synthetic traces with a known sinusoid, noise,
//! a decaying ring and a trend; then shipped trains whose u at rest is a rattle in a gap or a
//! hunt in a friction band, against the period counted from the true error's crossings.

use gearforge_core::model::{Expect, Loc, Located, load_str};
use gearforge_core::reduce::derive;
use gearforge_core::scenario::{
    self, CYCLE_PURITY, CycleSignal, GROWTH_FACTOR, Judgement, growing, judge, limit_cycle,
};
use gearforge_core::sim::{Metrics, Trace};
use std::f64::consts::TAU;

/// 2 s at 1 kHz: the reference ramps to 1 until `rest`, then holds; u is `u(t)`; settling at
/// 0.5 s.
fn synthetic(rest: f64, u: impl Fn(f64) -> f64) -> Trace {
    let t: Vec<f64> = (0..2000).map(|k| f64::from(k) * 1.0e-3).collect();
    let w: Vec<f64> = t.iter().map(|x| (x / rest).min(1.0)).collect();
    let u: Vec<f64> = t.iter().map(|x| u(*x)).collect();
    let max_u = u.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    Trace {
        metrics: Metrics {
            max_abs_e: 1.0e-3,
            max_abs_e_after_settle: 1.0e-3,
            samples: t.len(),
            samples_after_settle: 1500,
            max_abs_w: 1.0,
            max_abs_u: max_u,
            ..Metrics::default()
        },
        e: vec![0.0; t.len()],
        y: w.clone(),
        t,
        w,
        u,
        ..Trace::default()
    }
}

fn track(allow: bool) -> Expect {
    Expect::Track {
        max_error: Some(Located {
            value: 1.0e-2,
            loc: Loc::default(),
        }),
        after: None,
        allow_limit_cycle: allow.then(Loc::default),
    }
}

/// A deterministic uniform draw in [-1, 1) (a linear congruential generator).
fn noise(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6_364_136_223_846_793_005)
        .wrapping_add(1_442_695_040_888_963_407);
    (*seed >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

#[test]
fn a_sinusoid_at_rest_is_found_with_its_amplitude_and_frequency() {
    // The reference holds from 0.8 s: the window starts there (after the 0.5 s settling), u is
    // a holding torque, a slow trend and 0.05 at 16.3 Hz.
    let t = synthetic(0.8, |t| {
        0.3 + 0.02 * t + 0.05 * (TAU * 16.3 * t + 0.4).sin()
    });
    let c = limit_cycle(0.5, &t).expect("a cycle");
    assert!((c.amplitude - 0.05).abs() < 1.0e-3, "{c:?}");
    assert!((c.frequency - 16.3).abs() < 0.1, "{c:?}");
    assert!((c.from - 0.8).abs() < 2.0e-3, "{c:?}");
    assert!(c.purity > 0.95, "{c:?}");
    // The verdict: failed unless allowed, and it says where and how much.
    let j = judge(&track(false), 0.5, &t, None);
    assert!(matches!(j, Judgement::Cycles { .. }), "{j}");
    assert!(!j.passed());
    let line = j.to_string();
    assert!(line.contains("+-5.00e-2 at 16.3 Hz from 0.800 s"), "{line}");
    assert!(line.contains("allow_limit_cycle"), "{line}");
    let j = judge(&track(true), 0.5, &t, None);
    assert!(j.passed(), "{j}");
    assert!(
        j.to_string().contains("with a limit cycle (allowed)"),
        "{j}"
    );
}

#[test]
fn noise_a_decaying_ring_motion_and_rounding_are_not_cycles() {
    // Broadband: uniform noise of the same peak.
    let mut seed = 7;
    let draws: Vec<f64> = (0..2000).map(|_| noise(&mut seed)).collect();
    let t = synthetic(0.8, |t| 0.3 + 0.05 * draws[(t * 1.0e3).round() as usize]);
    assert_eq!(limit_cycle(0.5, &t), None);
    // A ring that dies away (time constant 50 ms) after the reference stops.
    let t = synthetic(0.8, |t| {
        let s = (t - 0.8).max(0.0);
        0.05 * (-s / 0.05).exp() * (TAU * 16.3 * s).sin()
    });
    assert_eq!(limit_cycle(0.5, &t), None);
    // A ramp that stops at 1.9 s (too short a rest) is too rough to be judged in motion: its
    // kink puts the reference's own frequency at the recording rate.
    let t = synthetic(1.9, |t| 0.05 * (TAU * 16.3 * t).sin() * f64::from(t < 1.9));
    assert_eq!(limit_cycle(0.5, &t), None);
    // Below the floor: 1e-4 of the run's peak u.
    let t = synthetic(0.8, |t| {
        if t < 0.1 {
            1.0
        } else {
            1.0e-4 * (TAU * 16.3 * t).sin()
        }
    });
    assert_eq!(limit_cycle(0.5, &t), None);
    // A sinusoid plus noise of twice its peak: found while it explains CYCLE_PURITY.
    let mut seed = 11;
    let draws: Vec<f64> = (0..2000).map(|_| noise(&mut seed)).collect();
    let t = synthetic(0.8, |t| {
        0.05 * (TAU * 16.3 * t).sin() + 0.01 * draws[(t * 1.0e3).round() as usize]
    });
    let c = limit_cycle(0.5, &t).expect("a cycle under noise");
    assert!(
        c.purity >= CYCLE_PURITY && (c.frequency - 16.3).abs() < 0.1,
        "{c:?}"
    );
}

#[test]
fn a_load_coasting_between_knocks_is_found_in_the_error() {
    // A load crossing its gap at 8 Hz: e is a sinusoid of 2e-4, u only a knock of 2 ms at each
    // contact (0.03 on a holding torque, alternating in sign) and a broadband jitter of the
    // encoder's counts twice the knocks' height. No sinusoid explains u; e's does.
    let mut seed = 3;
    let draws: Vec<f64> = (0..2000).map(|_| noise(&mut seed)).collect();
    let period = 1.0 / 8.0;
    let knocks = |t: f64| {
        let phase = (t / (0.5 * period)).fract() * 0.5 * period;
        let sign = if ((t / (0.5 * period)) as i64) % 2 == 0 {
            1.0
        } else {
            -1.0
        };
        0.1 + if phase < 2.0e-3 { 0.03 * sign } else { 0.0 }
            + 0.06 * draws[(t * 1.0e3).round() as usize]
    };
    let mut t = synthetic(0.8, knocks);
    t.e = t.t.iter().map(|x| 2.0e-4 * (TAU * 8.0 * x).sin()).collect();
    t.metrics.max_abs_e = 2.0e-2;
    let c = limit_cycle(0.5, &t).expect("a cycle in the error");
    assert_eq!(c.seen_in, CycleSignal::Error, "{c:?}");
    assert!((c.frequency - 8.0).abs() < 0.1, "{c:?}");
    assert!((c.output / 2.0e-4 - 1.0).abs() < 0.02, "{c:?}");
    // u's fundamental at 8 Hz: knocks of h = 0.03 for tau = 2 ms every T / 2, alternating,
    // 4 h tau / T = 1.9e-3, and the jitter's share at that frequency (about 2e-3 in 1200
    // samples).
    assert!(c.amplitude > 1.0e-3 && c.amplitude < 5.0e-3, "{c:?}");
    let line = judge(&track(false), 0.5, &t, None).to_string();
    assert!(
        line.contains("y swings +-1.98e-4 at 8.0 Hz") && line.contains("(u +-"),
        "{line}"
    );
    // The same e as noise, or below the floor of the run's max |e|, is no cycle.
    let mut quiet = t.clone();
    quiet.e = draws.iter().map(|d| 2.0e-4 * d).collect();
    assert_eq!(limit_cycle(0.5, &quiet), None);
    quiet.e = t.e.iter().map(|e| e * 1.0e-2).collect();
    assert_eq!(limit_cycle(0.5, &quiet), None);
}

/// `synthetic`, with the reference a 0.5 rad sine at 0.3 Hz throughout.
fn moving(u: impl Fn(f64) -> f64) -> Trace {
    let mut t = synthetic(1.0, u);
    t.w = t.t.iter().map(|x| 0.5 * (TAU * 0.3 * x).sin()).collect();
    t.metrics.max_abs_w = 0.5;
    t
}

#[test]
fn a_cycle_while_the_reference_moves_is_found_above_its_band() {
    // u follows the sine (a feedforward in phase with w'') with a friction's square wave at its
    // reversals: neither is a cycle. With 0.03 at 17 Hz on top, that is found, its amplitude
    // corrected for the moving average's gain.
    let follow = |t: f64| 0.1 * (TAU * 0.3 * t).sin() + 0.02 * (TAU * 0.3 * t).cos().signum();
    assert_eq!(limit_cycle(0.5, &moving(follow)), None);
    let t = moving(|t| follow(t) + 0.03 * (TAU * 17.0 * t).sin());
    let c = limit_cycle(0.5, &t).expect("a cycle in motion");
    assert!(!c.at_rest, "{c:?}");
    assert!((c.frequency - 17.0).abs() < 0.2, "{c:?}");
    assert!((c.amplitude / 0.03 - 1.0).abs() < 0.05, "{c:?}");
    assert!(c.from >= 0.5, "{c:?}");
    let j = judge(&track(false), 0.5, &t, None);
    assert!(j.to_string().contains("while the reference moves"), "{j}");
    // The same oscillation at 2 Hz, under ten times the reference's 0.3 Hz, is left to it.
    let t = moving(|t| follow(t) + 0.03 * (TAU * 2.0 * t).sin());
    assert_eq!(limit_cycle(0.5, &t), None);
}

#[test]
fn allow_limit_cycle_is_read_written_and_refused_beside_diverges() {
    let src = include_str!("../../models/two_wheel_encoder.yaml");
    let m = load_str(src, "m.yaml").expect("the model loads");
    let allowed = |name: &str| {
        matches!(
            m.scenarios[name].expect,
            Expect::Track {
                allow_limit_cycle: Some(_),
                ..
            }
        )
    };
    assert!(allowed("rough_step"));
    assert!(!allowed("coulomb_step"));
    let back = load_str(&gearforge_core::model::to_yaml(&m), "back.yaml").expect("it reloads");
    assert_eq!(back.scenarios, m.scenarios);
    let bad = src.replace(
        "expect: { max_error: 3.0e-3, allow_limit_cycle: true }",
        "expect: { diverges: true, allow_limit_cycle: true }",
    );
    assert_ne!(bad, src);
    let e = load_str(&bad, "bad.yaml").expect_err("refused");
    let text = e.to_string();
    assert!(
        text.contains("scenarios.rough_step.expect.diverges") && text.contains("bad.yaml:"),
        "{text}"
    );
}

/// The period of `x` less its mean over the samples from `from`, from the count of its
/// upward crossings (the first to the last).
fn crossing_frequency(t: &[f64], x: &[f64], from: f64) -> f64 {
    let i0 = t.partition_point(|v| *v < from);
    let mean = x[i0..].iter().sum::<f64>() / (x.len() - i0) as f64;
    let ups: Vec<f64> = (i0 + 1..x.len())
        .filter(|&i| x[i - 1] < mean && x[i] >= mean)
        .map(|i| t[i])
        .collect();
    assert!(ups.len() > 5, "{} crossings", ups.len());
    (ups.len() - 1) as f64 / (ups[ups.len() - 1] - ups[0])
}

#[test]
fn a_rattle_in_a_gap_and_a_hunt_in_friction_are_limit_cycles_and_smooth_rests_are_not() {
    // (model, scenario, a cycle expected). The first four hold cycles at rest (a load bouncing
    // in its gap, a motor hunting in two friction bands, a table coasting across its gap between
    // knocks, found in the error); the last three settle.
    let two_wheel_encoder = include_str!("../../models/two_wheel_encoder.yaml");
    let two_encoders = include_str!("../../tests/fixtures/three_body_two_encoders.yaml");
    let turret = include_str!("../../tests/fixtures/turret_ring_gear.yaml");
    let table = include_str!("../../tests/fixtures/index_table.yaml");
    let rows = [
        (two_wheel_encoder, "rough_step", true),
        (two_encoders, "coulomb_step", true),
        (turret, "slew", true),
        (table, "index_rough", true),
        (table, "index", false),
        (two_wheel_encoder, "coulomb_step", false),
        (two_wheel_encoder, "setpoint_steps", false),
    ];
    for (src, name, cycles) in rows {
        let m = load_str(src, "m.yaml").expect("the model loads");
        let d = derive(&m).expect("the model derives");
        let mut s = scenario::setup(&m, &d, name).expect("it sets up");
        let t = s.run_reference(1).expect("it runs");
        let found = limit_cycle(s.cfg.settle_time, &t);
        assert_eq!(found.is_some(), cycles, "{name}: {found:?}");
        let Some(c) = found else { continue };
        // The true output error rattles at the frequency the search finds in u.
        let f = crossing_frequency(&t.t, &t.e, c.from);
        assert!(
            (c.frequency / f - 1.0).abs() < 0.02,
            "{name}: {c:?}, crossings {f}"
        );
        // u's own range after settling bounds the amplitude, e's largest value the output's.
        let (lo, hi) = t.metrics.u_range_after_settle;
        assert!(c.amplitude <= 0.5 * (hi - lo) * 1.01, "{name}: {c:?}");
        assert!(
            c.output > 0.0 && c.output <= t.metrics.max_abs_e_after_settle * 1.01,
            "{name}: {c:?}"
        );
        // Only the table's knocks leave u without a sinusoid that explains it.
        let signal = if name == "index_rough" {
            CycleSignal::Error
        } else {
            CycleSignal::Input
        };
        assert_eq!(c.seen_in, signal, "{name}: {c:?}");
        // Allowed where the model says so (the turret's and the table's are failures).
        assert_eq!(
            s.judge(&t).passed(),
            name != "slew" && name != "index_rough",
            "{name}: {}",
            s.judge(&t)
        );
    }
}

#[test]
fn u_growing_at_rest_is_an_unstable_loop_and_a_held_swing_or_a_decay_is_not() {
    // At rest from 0.8 s (the window 0.8 .. 2 s, fifths of 0.24 s): a 40 Hz oscillation
    // growing at 3 1/s swings e^(3 * 0.24) = 2.05 times more each fifth, 17.8 times over the
    // window's first to last fifth; judged against a bound it is well within, it fails.
    let grow = synthetic(0.8, |t| 1.0e-2 * (3.0 * t).exp() * (TAU * 40.0 * t).sin());
    let why = growing(0.5, &grow, None).expect("growing");
    assert!(
        why.contains("the loop is unstable") && why.contains("from 0.800 s"),
        "{why}"
    );
    let ratio: f64 = why
        .split(", ")
        .last()
        .and_then(|s| s.split(' ').next())
        .and_then(|s| s.parse().ok())
        .expect("a ratio");
    let expected = (3.0_f64 * 4.0 * 0.24).exp();
    assert!(
        ratio > GROWTH_FACTOR && (ratio - expected).abs() < 0.1 * expected,
        "{why}"
    );
    match judge(&track(false), 0.5, &grow, None) {
        Judgement::Lost { reason } => assert_eq!(reason, why),
        other => panic!("{other}"),
    }
    // Clipped at an actuator limit of 1, its swing stops growing at 2 in the last fifths: it
    // still grows where u reaches the limit, and only then.
    let clipped = synthetic(0.8, |t| {
        (1.0e-2 * (3.0 * t).exp() * (TAU * 40.0 * t).sin()).clamp(-1.0, 1.0)
    });
    assert!(growing(0.5, &clipped, Some(1.0)).is_some());
    assert_eq!(growing(0.5, &clipped, None), None);
    // Growing too slowly (1 1/s: 1.27 times a fifth, 2.6 over the window), decaying, holding
    // its swing, or stepping once and holding (a load applied): not unstable.
    for (what, u) in [
        (
            "slow",
            Box::new(|t: f64| 1.0e-2 * t.exp() * (TAU * 40.0 * t).sin()) as Box<dyn Fn(f64) -> f64>,
        ),
        (
            "decaying",
            Box::new(|t: f64| (-3.0 * t).exp() * (TAU * 40.0 * t).sin()),
        ),
        ("held", Box::new(|t: f64| 0.1 * (TAU * 40.0 * t).sin())),
        (
            "a step",
            Box::new(|t: f64| if t < 1.0 { 1.0e-3 } else { 0.5 } * (TAU * 40.0 * t).sin()),
        ),
    ] {
        let trace = synthetic(0.8, u);
        assert_eq!(growing(0.5, &trace, None), None, "{what}");
    }
}
