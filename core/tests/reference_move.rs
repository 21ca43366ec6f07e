//! `reference: { kind: move, ... }`: the point-to-point move meets its binding limit exactly and
//! the others with room, and it arrives.
#![allow(clippy::unwrap_used)]

use gearforge_core::Project;

fn peaks(reference: &str, duration: f64) -> [f64; 4] {
    let yaml = include_str!("../../models/two_wheel.yaml").replace(
        "scenarios:\n",
        &format!(
            "scenarios:\n  mv:\n    duration: {duration}\n    reference: {reference}\n    plant: physical\n"
        ),
    );
    let p = Project::from_bytes(yaml.as_bytes(), "m.yaml").unwrap_or_else(|e| panic!("{e}"));
    let setup = p.scenario("mv").unwrap_or_else(|e| panic!("{e}"));
    let mut w = vec![0.0; 5];
    let mut peak = [0.0f64; 4];
    for i in 0..=200_000 {
        setup
            .reference
            .eval(duration * f64::from(i) / 200_000.0, &mut w);
        for k in 0..4 {
            peak[k] = peak[k].max(w[k].abs());
        }
    }
    setup.reference.eval(duration, &mut w);
    assert!(
        (w[0].abs() - peak[0]).abs() < 1e-12,
        "arrives: {} vs {}",
        w[0],
        peak[0]
    );
    peak
}

#[test]
fn the_velocity_limit_binds_a_long_slow_move() {
    let p = peaks(
        "{ kind: move, distance: 2, max_velocity: 1, max_acceleration: 100 }",
        6.0,
    );
    assert!((p[0] - 2.0).abs() < 1e-12);
    assert!((p[1] - 1.0).abs() < 1e-4, "velocity peak {}", p[1]);
    assert!(p[2] < 100.0);
}

#[test]
fn the_acceleration_limit_binds_a_short_fast_move() {
    let p = peaks(
        "{ kind: move, distance: -0.5, max_velocity: 100, max_acceleration: 4, start: 0.2 }",
        3.0,
    );
    assert!((p[0] - 0.5).abs() < 1e-12);
    assert!((p[2] - 4.0).abs() < 4e-4, "acceleration peak {}", p[2]);
    assert!(p[1] < 100.0);
}

#[test]
fn the_jerk_limit_binds_when_it_is_the_tightest() {
    let p = peaks(
        "{ kind: move, distance: 1, max_velocity: 100, max_acceleration: 100, max_jerk: 10 }",
        4.0,
    );
    assert!((p[3] - 10.0).abs() < 1e-2, "jerk peak {}", p[3]);
}

#[test]
fn a_move_is_refused_without_a_distance_or_with_a_zero_one() {
    for (reference, needle) in [
        (
            "{ kind: move, max_velocity: 1 }",
            "a `move` reference needs `distance`",
        ),
        (
            "{ kind: move, distance: 0, max_velocity: 1 }",
            "a move of distance 0 goes nowhere",
        ),
        (
            "{ kind: move, distance: 1, max_velocity: 1, amplitude: 2 }",
            "a `move` reference has no `amplitude`",
        ),
        (
            "{ kind: move, distance: 1, max_velocity: -1 }",
            "max_velocity: must be > 0",
        ),
    ] {
        let yaml = include_str!("../../models/two_wheel.yaml").replace(
            "scenarios:\n",
            &format!("scenarios:\n  mv:\n    duration: 2\n    reference: {reference}\n"),
        );
        let e = Project::from_bytes(yaml.as_bytes(), "m.yaml")
            .err()
            .map(|e| e.to_string() + &e.errors.to_string())
            .unwrap_or_default();
        assert!(e.contains(needle), "{reference}: {e}");
    }
}
