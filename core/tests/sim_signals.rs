//! References (derivatives by finite differences, knots of the smooth step) and seeded noise.

use gearforge_core::sim::{FnReference, Noise, Reference, Sine, SmoothStep};

/// Checks out[m+1] against the central difference of out[m] at `t`, for m + 1 < len.
fn check_derivatives(r: &dyn Reference, t: f64, len: usize, h: f64, tol: f64) {
    let mut lo = vec![0.0; len];
    let mut mid = vec![0.0; len];
    let mut hi = vec![0.0; len];
    r.eval(t - h, &mut lo);
    r.eval(t, &mut mid);
    r.eval(t + h, &mut hi);
    for m in 0..len - 1 {
        let fd = (hi[m] - lo[m]) / (2.0 * h);
        let scale = 1.0 + mid[m + 1].abs();
        assert!(
            (fd - mid[m + 1]).abs() <= tol * scale,
            "t = {t}, derivative {}: finite difference {fd}, exact {}",
            m + 1,
            mid[m + 1]
        );
    }
}

#[test]
fn sine_derivatives_match_finite_differences() {
    let r = Sine {
        amplitude: 1.5,
        frequency: 0.7,
    };
    for i in 0..20 {
        check_derivatives(&r, -3.0 + 0.77 * i as f64, 7, 1e-4, 1e-7);
    }
    let mut w = [0.0; 5];
    r.eval(0.0, &mut w);
    let expected = [0.0, 1.5 * 0.7, 0.0, -1.5 * 0.7f64.powi(3), 0.0];
    for (a, b) in w.iter().zip(expected) {
        assert!((a - b).abs() < 1e-15, "{w:?}");
    }
}

#[test]
fn smooth_step_derivatives_match_finite_differences() {
    for order in 0..=6 {
        let r = SmoothStep::new(2.0, 1.0, 3.0, order).expect("valid");
        let len = order + 2;
        for i in 1..30 {
            let t = 1.0 + 3.0 * i as f64 / 30.0;
            check_derivatives(&r, t, len, 1e-5, 1e-6);
        }
    }
}

#[test]
fn smooth_step_values_and_knots() {
    for order in 0..=6 {
        let (amp, start, rise) = (2.0, 1.0, 3.0);
        let r = SmoothStep::new(amp, start, rise, order).expect("valid");
        let len = order + 2;
        let mut w = vec![0.0; len];
        // Flat outside the rise.
        for (t, level) in [(-5.0, 0.0), (start, 0.0), (start + rise, amp), (10.0, amp)] {
            r.eval(t, &mut w);
            assert_eq!(w[0], level);
            assert!(
                w[1..].iter().all(|&v| v == 0.0),
                "order {order}, t = {t}: {w:?}"
            );
        }
        // Symmetric: S(1/2) = 1/2.
        r.eval(start + 0.5 * rise, &mut w);
        assert!((w[0] - 0.5 * amp).abs() < 1e-12, "order {order}: {}", w[0]);
        // The jump of derivative order+1 at the knots: (N+1)! C(2N+1, N) amp / rise^(N+1) at
        // the start, (-1)^N times that at the end (S is point-symmetric about tau = 1/2).
        let fact: f64 = (1..=order + 1).map(|i| i as f64).product();
        let binom: f64 = (0..order)
            .map(|i| (2 * order + 1 - i) as f64 / (i + 1) as f64)
            .product();
        let jump = fact * binom * amp / rise.powi(order as i32 + 1);
        let sign_end = if order % 2 == 0 { 1.0 } else { -1.0 };
        // Continuity of w..w^(order) at both knots: just inside, derivative m is the Taylor
        // term jump * (+-eps)^(N+1-m) / (N+1-m)!, so it tends to the outside value 0.
        let eps = 1e-4 * rise;
        for (t, level, dir, top) in [
            (start + eps, 0.0, 1.0, jump),
            (start + rise - eps, amp, -1.0, sign_end * jump),
        ] {
            r.eval(t, &mut w);
            for m in 0..=order + 1 {
                let p = order + 1 - m;
                let fact_p: f64 = (1..=p).map(|i| i as f64).product();
                let predicted = top * (dir * eps).powi(p as i32) / fact_p;
                let got = if m == 0 { w[0] - level } else { w[m] };
                // w itself cannot resolve less than an ulp of the level it approaches.
                let rounding = if m == 0 {
                    4.0 * f64::EPSILON * level
                } else {
                    0.0
                };
                assert!(
                    (got - predicted).abs() <= 1e-2 * predicted.abs() + rounding,
                    "order {order}, derivative {m} at t = {t}: {got:e}, leading term {predicted:e}"
                );
            }
        }
        r.eval(start, &mut w);
        assert!(w.iter().all(|&v| v == 0.0));
    }
}

#[test]
fn smooth_step_order_one_is_the_cubic() {
    let r = SmoothStep::new(1.0, 0.0, 1.0, 1).expect("valid");
    let mut w = [0.0; 5];
    for i in 1..10 {
        let tau = i as f64 / 10.0;
        r.eval(tau, &mut w);
        let expected = [
            3.0 * tau * tau - 2.0 * tau.powi(3),
            6.0 * tau - 6.0 * tau * tau,
            6.0 - 12.0 * tau,
            -12.0,
            0.0,
        ];
        for (a, b) in w.iter().zip(expected) {
            assert!((a - b).abs() < 1e-12, "tau {tau}: {w:?}");
        }
    }
}

#[test]
fn smooth_step_degenerate_inputs() {
    assert!(SmoothStep::new(1.0, 0.0, 0.0, 2).is_err());
    assert!(SmoothStep::new(1.0, 0.0, -1.0, 2).is_err());
    assert!(SmoothStep::new(f64::NAN, 0.0, 1.0, 2).is_err());
    assert!(SmoothStep::new(1.0, 0.0, 1.0, SmoothStep::MAX_ORDER + 1).is_err());
    assert!(SmoothStep::new(1.0, 0.0, 1.0, SmoothStep::MAX_ORDER).is_ok());
    // Ideal step for a zero rise time.
    let ideal = SmoothStep {
        amplitude: 3.0,
        start: 1.0,
        rise_time: 0.0,
        order: 2,
    };
    let mut w = [9.0; 3];
    ideal.eval(0.5, &mut w);
    assert_eq!(w, [0.0; 3]);
    ideal.eval(1.0, &mut w);
    assert_eq!(w, [3.0, 0.0, 0.0]);
    // Too high an order: NaN, no panic.
    let huge = SmoothStep {
        amplitude: 1.0,
        start: 0.0,
        rise_time: 1.0,
        order: usize::MAX,
    };
    huge.eval(0.5, &mut w);
    assert!(w.iter().all(|v| v.is_nan()));
    // Empty output: nothing to do.
    huge.eval(0.5, &mut []);
}

#[test]
fn fn_reference_fills_and_reports_length() {
    let r = FnReference::new(vec![Box::new(|t: f64| t.exp()), Box::new(|t: f64| t.exp())]);
    assert_eq!(r.max_len(), Some(2));
    let mut w = [0.0; 3];
    r.eval(0.0, &mut w);
    assert_eq!(&w[..2], &[1.0, 1.0]);
    assert!(w[2].is_nan());
    check_derivatives(&r, 0.3, 2, 1e-5, 1e-8);
    assert_eq!(
        Sine {
            amplitude: 1.0,
            frequency: 1.0
        }
        .max_len(),
        None
    );
}

#[test]
fn noise_matches_splitmix64() {
    let mut n = Noise::new(0, 1.0).expect("valid");
    assert_eq!(n.next_u64(), 0xe220_a839_7b1d_cdaf);
    assert_eq!(n.next_u64(), 0x6e78_9e6a_a1b9_65f4);
    assert_eq!(n.next_u64(), 0x06c4_5d18_8009_454f);
    // Golden values: the same on every machine.
    let mut n = Noise::new(42, 0.1).expect("valid");
    assert_eq!(n.sample(), 0.04831297575436466);
    assert_eq!(n.sample(), -0.06801792142461598);
    assert_eq!(n.sample(), -0.04427977394897227);
}

#[test]
fn noise_is_deterministic_and_resettable() {
    let mut a = Noise::new(7, 0.5).expect("valid");
    let mut b = Noise::new(7, 0.5).expect("valid");
    let first: Vec<f64> = (0..1000).map(|_| a.sample()).collect();
    let second: Vec<f64> = (0..1000).map(|_| b.sample()).collect();
    assert_eq!(first, second);
    a.reset();
    assert_eq!(a.sample(), first[0]);
    let mut c = Noise::new(8, 0.5).expect("valid");
    let other: Vec<f64> = (0..1000).map(|_| c.sample()).collect();
    assert_ne!(first, other);
    assert_eq!((a.seed(), a.bound()), (7, 0.5));
}

#[test]
fn noise_bounds_and_moments() {
    let bound = 0.1;
    let mut n = Noise::new(12345, bound).expect("valid");
    let count = 200_000;
    let values: Vec<f64> = (0..count).map(|_| n.sample()).collect();
    assert!(values.iter().all(|v| v.abs() <= bound));
    let mean = values.iter().sum::<f64>() / count as f64;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / count as f64;
    // Uniform on [-b, b]: mean 0 (std error b / sqrt(3 N)), variance b^2 / 3.
    assert!(
        mean.abs() < 5.0 * bound / (3.0 * count as f64).sqrt(),
        "mean {mean}"
    );
    assert!(
        (var / (bound * bound / 3.0) - 1.0).abs() < 0.02,
        "variance {var}"
    );
    let max = values.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let min = values.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(max > 0.999 * bound && min < -0.999 * bound);
    let mut unit = Noise::new(1, 1.0).expect("valid");
    assert!(
        (0..10_000)
            .map(|_| unit.next_unit())
            .all(|u| (0.0..1.0).contains(&u))
    );
}

#[test]
fn noise_validation() {
    assert!(Noise::new(0, -1.0).is_err());
    assert!(Noise::new(0, f64::NAN).is_err());
    assert!(Noise::new(0, f64::INFINITY).is_err());
    let mut zero = Noise::new(3, 0.0).expect("valid");
    assert!((0..100).all(|_| zero.sample() == 0.0));
}
