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

/// The scenario `setpoint_steps` of two_wheel_encoder.yaml: the law is given the filter's
/// response to the set-point steps. Each step of size d at time tau is taken by the filter at
/// the first sample k0 with k0 Ts >= tau and held from there, so at sample k the filter's w is
/// the continuous filter's response sum_j d_j S((k - k0_j) Ts) (S: the unit step response).
#[test]
fn a_steps_scenario_gives_the_law_the_filters_response_to_the_set_point() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/two_wheel_encoder.yaml");
    let model = gearforge_core::model::load(&path).unwrap();
    let d = gearforge_core::reduce::derive(&model).unwrap();
    let mut s = gearforge_core::scenario::setup(&model, &d, "setpoint_steps").unwrap();
    let gearforge_core::model::Reference::Steps(steps) =
        &model.scenarios["setpoint_steps"].reference.value
    else {
        panic!("setpoint_steps is a steps reference");
    };
    let bandwidth = s.reference_filter.as_ref().unwrap().bandwidth;
    let n = d.normal_form.order;
    let ts = s.cfg.sample_time;
    let trace = s.run_reference(1).unwrap();
    let mut before = 0.0;
    let jumps: Vec<(usize, f64)> = steps
        .iter()
        .map(|(tau, value)| {
            let k0 = (0..).find(|k| *k as f64 * ts >= *tau).unwrap();
            let jump = (k0, value - before);
            before = *value;
            jump
        })
        .collect();
    let mut worst = 0.0f64;
    for (k, w) in trace.w.iter().enumerate() {
        let want: f64 = jumps
            .iter()
            .filter(|(k0, _)| k > *k0)
            .map(|(k0, jump)| jump * step_response(n + 1, bandwidth, (k - k0) as f64 * ts)[0])
            .sum();
        worst = worst.max((w - want).abs());
    }
    assert!(worst < 1e-9, "w deviates from the closed form by {worst:e}");
    // And the law tracks it from the encoder (the scenario's own acceptance: 20 counts).
    let verdict = s.judge(&trace);
    assert!(verdict.passed(), "{verdict:?}");
}

#[test]
fn set_point_keys_are_checked_with_locations() {
    let src = include_str!("../../models/two_wheel_encoder.yaml");
    let table = [
        (
            "    reference: { kind: steps, steps: [[0.1, 1.0]] }\n",
            "scenarios.extra.reference",
            "reference_filter: true",
        ),
        (
            "    reference: { kind: steps, steps: [[0.5, 1.0], [0.2, 0.0]] }\n    reference_filter: true\n",
            "scenarios.extra.reference.steps[1]",
            "must increase",
        ),
        (
            "    reference: { kind: steps, steps: [[0.5, 1.0, 2.0]] }\n    reference_filter: true\n",
            "scenarios.extra.reference.steps[0]",
            "pair",
        ),
        (
            "    reference: { kind: steps, steps: [] }\n    reference_filter: true\n",
            "scenarios.extra.reference.steps",
            "at least one",
        ),
        (
            "    reference: { kind: sine, amplitude: 1, frequency: 2, steps: [[0, 1]] }\n",
            "scenarios.extra.reference.steps",
            "has no `steps`",
        ),
    ];
    for (lines, key, needle) in table {
        let text = format!("{src}  extra:\n    duration: 1\n{lines}");
        let line = src.lines().count() as u32 + 3;
        let e = gearforge_core::model::load_str(&text, "s.yaml").unwrap_err();
        let hit = e
            .iter()
            .find(|x| x.key == key)
            .unwrap_or_else(|| panic!("no {key} in {e}"));
        assert!(hit.message.contains(needle), "{hit}");
        assert_eq!(hit.loc.line, line, "{hit}");
        assert!(hit.loc.column > 4, "{hit}");
    }
    // `reference_filter: true` without a filter in the controller: at the scenario's key.
    let text = src.replace("  reference_filter: { bandwidth: 20 }\n", "");
    let e = gearforge_core::model::load_str(&text, "s.yaml").unwrap_err();
    let hit = e
        .iter()
        .find(|x| x.key == "scenarios.setpoint_steps.reference_filter")
        .unwrap_or_else(|| panic!("no reference_filter error in {e}"));
    let want = text
        .lines()
        .position(|l| l.trim() == "reference_filter: true")
        .unwrap() as u32
        + 1;
    assert_eq!(hit.loc.line, want, "{hit}");
    assert!(hit.message.contains("controller.reference_filter"), "{hit}");
}
