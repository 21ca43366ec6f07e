//! The reference filter against the closed-form step response of bandwidth^N / (s + bandwidth)^N.

use gearforge_core::control::reference_filter::{ReferenceFilter, design};

/// d^m/dt^m of the unit step response 1 - e^(-a t) sum_(k<N) (a t)^k / k!, m = 0..N-1, at t.
fn step_response(order: usize, a: f64, t: f64) -> Vec<f64> {
    let fact = |k: usize| (1..=k).fold(1.0, |p, i| p * i as f64);
    let binom = |n: usize, k: usize| fact(n) / (fact(k) * fact(n - k));
    let mut out = vec![0.0; order];
    out[0] = 1.0
        - (-a * t).exp()
            * (0..order)
                .map(|k| (a * t).powi(k as i32) / fact(k))
                .sum::<f64>();
    // w' = a^N t^(N-1) e^(-a t) / (N-1)!; w^(m) = d^(m-1)/dt^(m-1) of it (Leibniz).
    let p = order - 1;
    for (m, slot) in out.iter_mut().enumerate().skip(1) {
        let j = m - 1;
        let mut v = 0.0;
        for i in 0..=j.min(p) {
            let falling = fact(p) / fact(p - i);
            v += binom(j, i) * falling * t.powi((p - i) as i32) * (-a).powi((j - i) as i32);
        }
        *slot = a.powi(order as i32) * v * (-a * t).exp() / fact(p);
    }
    out
}

#[test]
fn a_step_set_point_gives_the_filters_exact_response_at_the_samples() {
    for (n, bandwidth, ts) in [(4, 20.0, 1e-4), (2, 50.0, 1e-3), (6, 10.0, 2e-4)] {
        let mut f = ReferenceFilter::new(design(n, bandwidth, ts).unwrap());
        let mut w = vec![0.0; n + 1];
        let mut worst = vec![0.0f64; n + 1];
        let steps = (25.0 / (bandwidth * ts)) as usize;
        for k in 0..steps {
            f.step(1.0, &mut w);
            let want = step_response(n + 1, bandwidth, k as f64 * ts);
            for i in 0..=n {
                // Relative to the derivative's own scale, bandwidth^i.
                let scale = bandwidth.powi(i as i32);
                worst[i] = worst[i].max((w[i] - want[i]).abs() / scale);
            }
        }
        assert!(worst.iter().all(|e| *e < 1e-9), "n {n}: {worst:?}");
        // At rest at the set-point in the end.
        assert!((w[0] - 1.0).abs() < 1e-3, "n {n}: w {}", w[0]);
    }
}

#[test]
fn a_filter_too_fast_for_the_sample_time_is_refused_at_its_key() {
    let src = include_str!("../../models/two_wheel_encoder.yaml").replace(
        "reference_filter: { bandwidth: 20 }",
        "reference_filter: { bandwidth: 9000 }",
    );
    let m = gearforge_core::model::load_str(&src, "rf.yaml").unwrap();
    let d = gearforge_core::reduce::derive(&m).unwrap();
    let e = gearforge_core::control::design(&m, &d.normal_form, None)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("controller.reference_filter.bandwidth") && e.contains("too fast"),
        "{e}"
    );
}
