//! The sampled-data loop against exact discrete-time solutions, metrics, CSV and errors.

use gearforge_core::sim::{
    Coef, Controller, FnReference, LinearStateFeedback, Metrics, Noise, NormalFormPlant, Plant,
    SimConfig, SimError, Simulation, Sine, Trace,
};

fn plant(theta_f: &[f64], theta_g: f64) -> NormalFormPlant {
    NormalFormPlant::new(
        theta_f.iter().map(|&c| Coef::Const(c)).collect(),
        Coef::Const(theta_g),
    )
    .expect("valid plant")
}

fn cfg(duration: f64, sample_time: f64, step: f64) -> SimConfig {
    SimConfig {
        duration,
        sample_time,
        step,
        record_every: 1,
        settle_time: 0.0,
    }
}

const ZERO: Sine = Sine {
    amplitude: 0.0,
    frequency: 0.0,
};

#[test]
fn first_order_zoh_closed_form() {
    // x' = u, u_k = -K x_k held over Ts: x_{k+1} = (1 - K Ts) x_k exactly.
    let (k, ts, x0) = (3.0, 0.1, 1.0);
    let p = plant(&[0.0], 1.0);
    let mut c = LinearStateFeedback::new(vec![k], 0.0).expect("controller");
    let trace = Simulation::new(&p, &ZERO, &cfg(5.0, ts, 0.025))
        .initial_state(&[x0])
        .run(&mut c)
        .expect("run");
    assert_eq!(trace.metrics.samples, 50);
    assert_eq!(trace.len(), 50);
    assert!(trace.diverged_at.is_none());
    for (i, (&y, &u)) in trace.y.iter().zip(&trace.u).enumerate() {
        let exact = x0 * (1.0 - k * ts).powi(i as i32);
        assert!((y - exact).abs() <= 1e-12, "sample {i}: {y} vs {exact}");
        assert_eq!(u, -k * y);
        assert_eq!(trace.t[i], i as f64 * ts);
        assert_eq!(trace.e[i], -y);
    }
}

#[test]
fn double_integrator_matches_exact_zoh_discretisation() {
    // x'' = u with u_k = -K x_k + kr w(k Ts). exp(A Ts) of the nilpotent A is exact:
    // x_{k+1} = [[1, Ts], [0, 1]] x_k + [Ts^2/2, Ts] u_k.
    let (k1, k2, kr, ts) = (4.0, 3.0, 4.0, 0.05);
    let reference = Sine {
        amplitude: 1.0,
        frequency: 0.5,
    };
    let p = plant(&[0.0, 0.0], 1.0);
    let mut c = LinearStateFeedback::new(vec![k1, k2], kr).expect("controller");
    let x0 = [0.5, -0.25];
    let trace = Simulation::new(&p, &reference, &cfg(10.0, ts, 0.01))
        .initial_state(&x0)
        .run(&mut c)
        .expect("run");
    assert_eq!(trace.metrics.samples, 200);
    let mut x = x0;
    let mut max_err: f64 = 0.0;
    for i in 0..trace.len() {
        let t = i as f64 * ts;
        let w = (0.5 * t).sin();
        let u = -k1 * x[0] - k2 * x[1] + kr * w;
        max_err = max_err
            .max((trace.y[i] - x[0]).abs())
            .max((trace.u[i] - u).abs());
        assert_eq!(trace.w[i], w);
        assert_eq!(trace.e[i], trace.w[i] - trace.y[i]);
        x = [x[0] + ts * x[1] + 0.5 * ts * ts * u, x[1] + ts * u];
    }
    assert!(
        max_err <= 1e-12,
        "max deviation from the exact ZOH solution {max_err:e}"
    );
}

/// x' = u with u = -K x; surface = the measured x; estimates (k, -k) after the k-th step.
#[derive(Debug)]
struct Counting {
    inner: LinearStateFeedback,
    s: f64,
    est: [f64; 2],
}

impl Controller for Counting {
    fn order(&self) -> usize {
        self.inner.order()
    }
    fn estimate_names(&self) -> Vec<String> {
        vec!["count".into(), "neg".into()]
    }
    fn reset(&mut self) {
        self.est = [0.0, 0.0];
    }
    fn step(&mut self, w: &[f64], x: &[f64]) -> f64 {
        self.s = x[0];
        self.est[0] += 1.0;
        self.est[1] -= 1.0;
        self.inner.step(w, x)
    }
    fn surface(&self) -> f64 {
        self.s
    }
    fn estimates(&self) -> &[f64] {
        &self.est
    }
}

fn counting(k: f64) -> Counting {
    // Garbage initial estimates: Simulation must reset them.
    Counting {
        inner: LinearStateFeedback::new(vec![k], 0.0).expect("controller"),
        s: 9.0,
        est: [100.0, 100.0],
    }
}

/// y = 2^-k at t = k / 2 (1 - K Ts = 1/2, from y = 1), w = 0, e = u = -y, over `duration`,
/// every `record_every`-th sample recorded, settled from `settle_time`.
fn halving(duration: f64, record_every: usize, settle_time: f64) -> gearforge_core::sim::Trace {
    let config = SimConfig {
        duration,
        sample_time: 0.5,
        step: 0.5,
        record_every,
        settle_time,
    };
    Simulation::new(&plant(&[0.0], 1.0), &ZERO, &config)
        .initial_state(&[1.0])
        .run(&mut counting(1.0))
        .expect("run")
}

#[test]
fn metrics_on_a_hand_computed_trace() {
    // 1 - K Ts = 1/2: y = 1, 1/2, 1/4, 1/8 at t = 0, 0.5, 1, 1.5; w = 0, e = -y, u = -y.
    let p = plant(&[0.0], 1.0);
    let mut c = counting(1.0);
    let config = SimConfig {
        duration: 2.0,
        sample_time: 0.5,
        step: 0.5,
        record_every: 3,
        settle_time: 1.0,
    };
    let trace = Simulation::new(&p, &ZERO, &config)
        .initial_state(&[1.0])
        .run(&mut c)
        .expect("run");
    // The same run as `halving` makes it, with a fresh controller.
    assert_eq!(halving(2.0, 3, 1.0), trace);
    let rms_all = ((1.0 + 0.25 + 0.0625 + 0.015625) / 4.0f64).sqrt();
    let expected = Metrics {
        max_abs_e: 1.0,
        rms_e: rms_all,
        max_abs_e_after_settle: 0.25,
        // First reached at t = 1; the end window is the last fifth of the two samples after
        // settling, rounded up: t = 1.5 alone.
        t_max_abs_e_after_settle: 1.0,
        max_abs_e_end: 0.125,
        rms_e_after_settle: ((0.0625 + 0.015625) / 2.0f64).sqrt(),
        max_abs_u: 1.0,
        rms_u: rms_all,
        estimate_ranges: vec![(1.0, 4.0), (-4.0, -1.0)],
        samples: 4,
        samples_after_settle: 2,
        max_abs_w: 0.0,
        w_excursion: 0.0,
        initial_abs_e: 1.0,
        // u = -1/4, -1/8 at t = 1, 1.5.
        u_range_after_settle: (-0.25, -0.125),
    };
    assert_eq!(trace.metrics, expected);
    // Recorded: samples 0 and 3 only.
    assert_eq!(trace.t, [0.0, 1.5]);
    assert_eq!(trace.y, [1.0, 0.125]);
    assert_eq!(trace.estimates, [vec![1.0, 4.0], vec![-1.0, -4.0]]);
    assert_eq!(trace.estimate_names, ["count", "neg"]);

    let mut csv = Vec::new();
    trace.write_csv(&mut csv).expect("csv");
    assert_eq!(
        String::from_utf8(csv).expect("utf8"),
        "t,w,y,e,s,u,hat_count,hat_neg\n\
         0.0,0.0,1.0,-1.0,1.0,-1.0,1.0,-1.0\n\
         1.5,0.0,0.125,-0.125,0.125,-0.125,4.0,-4.0\n"
    );
    let json = serde_json::to_string(&trace.metrics).expect("json");
    assert!(json.starts_with("{\"max_abs_e\":1.0,\"rms_e\":"), "{json}");
    assert!(
        json.contains("\"estimate_ranges\":[[1.0,4.0],[-4.0,-1.0]]"),
        "{json}"
    );

    // Running again gives the same trace (the controller is reset).
    let again = Simulation::new(&p, &ZERO, &config)
        .initial_state(&[1.0])
        .run(&mut c)
        .expect("run");
    assert_eq!(again, trace);
}

#[test]
fn the_end_window_is_the_last_fifth_of_the_samples_after_settling() {
    // y halves every sample (1 - K Ts = 1/2): 20 samples, settled from t = 5 (k = 10), so the
    // end window is k = 18, 19 and its max |e| is 2^-18; the largest error after settling is
    // the first one there, 2^-10 at t = 5.
    let m = halving(10.0, 1, 5.0).metrics;
    assert_eq!(m.max_abs_e_end, 0.5f64.powi(18));
    assert_eq!(m.max_abs_e_after_settle, 0.5f64.powi(10));
    assert_eq!(m.t_max_abs_e_after_settle, 5.0);
    // Settled at the very end (t = 9.5): the one sample there is the window.
    assert_eq!(halving(10.0, 1, 9.5).metrics.max_abs_e_end, 0.5f64.powi(19));
}

#[test]
fn the_reference_excursion_is_measured_from_its_start() {
    // w = 1000 + sin(t) over 2 s, sampled at 0.5 s: max |w| = 1000 + sin(1.5), max |w - w(0)|
    // = sin(1.5), whatever the offset.
    let p = plant(&[0.0], 1.0);
    let reference = FnReference::new(vec![
        Box::new(|t: f64| 1000.0 + t.sin()),
        Box::new(|t: f64| t.cos()),
    ]);
    let mut c = LinearStateFeedback::new(vec![1.0], 0.0).expect("controller");
    let trace = Simulation::new(&p, &reference, &cfg(2.0, 0.5, 0.5))
        .initial_state(&[1000.0])
        .run(&mut c)
        .expect("run");
    assert_eq!(trace.metrics.samples, 4);
    assert_eq!(trace.metrics.max_abs_w, 1000.0 + 1.5f64.sin());
    assert!((trace.metrics.w_excursion - 1.5f64.sin()).abs() < 1e-12);
}

#[test]
fn divergence_stops_the_run() {
    // x' = x without control: |y| passes 1e6 between t = 13.5 and t = 14.
    let p = plant(&[1.0], 1.0);
    let mut c = LinearStateFeedback::new(vec![0.0], 0.0).expect("controller");
    let trace = Simulation::new(&p, &ZERO, &cfg(100.0, 0.5, 0.1))
        .initial_state(&[1.0])
        .run(&mut c)
        .expect("run");
    assert_eq!(trace.diverged_at, Some(14.0));
    assert_eq!(trace.metrics.samples, 28);
    assert_eq!(trace.len(), 28);
    assert!(trace.metrics.max_abs_e < 1e6);
    // Diverging within the last interval is detected at t = duration.
    let trace = Simulation::new(&p, &ZERO, &cfg(14.0, 0.5, 0.1))
        .initial_state(&[1.0])
        .run(&mut c)
        .expect("run");
    assert_eq!(trace.diverged_at, Some(14.0));
    assert_eq!(trace.metrics.samples, 28);
}

#[derive(Debug)]
struct NanController;

impl Controller for NanController {
    fn order(&self) -> usize {
        1
    }
    fn estimate_names(&self) -> Vec<String> {
        vec!["g".into()]
    }
    fn reset(&mut self) {}
    fn step(&mut self, _w: &[f64], _x: &[f64]) -> f64 {
        f64::NAN
    }
    fn surface(&self) -> f64 {
        0.0
    }
    fn estimates(&self) -> &[f64] {
        &[1.0]
    }
}

#[test]
fn non_finite_input_is_divergence_not_error() {
    let p = plant(&[0.0], 1.0);
    let trace = Simulation::new(&p, &ZERO, &cfg(1.0, 0.1, 0.1))
        .initial_state(&[0.0])
        .run(&mut NanController)
        .expect("run");
    assert_eq!(trace.diverged_at, Some(0.0));
    assert!(trace.is_empty());
    assert_eq!(trace.metrics.samples, 0);
    assert_eq!(trace.metrics.estimate_ranges, [(0.0, 0.0)]);
    assert_eq!(trace.metrics.rms_e, 0.0);
}

#[test]
fn disturbance_and_measurement_noise_semantics() {
    // x' = u + d, u_k = -K (x_k + n_k): x_{k+1} = x_k + Ts (u_k + d_k), one d draw per sample
    // (after the controller step), one n draw per measured entry.
    let (k, ts) = (2.0, 0.1);
    let p = plant(&[0.0], 1.0);
    let mut c = LinearStateFeedback::new(vec![k], 0.0).expect("controller");
    let mut d = Noise::new(1, 0.3).expect("noise");
    let mut n = Noise::new(2, 0.05).expect("noise");
    let config = cfg(3.0, ts, 0.05);
    let trace = Simulation::new(&p, &ZERO, &config)
        .initial_state(&[1.0])
        .disturbance(&mut d)
        .measurement(&mut n)
        .run(&mut c)
        .expect("run");
    let mut d_replay = Noise::new(1, 0.3).expect("noise");
    let mut n_replay = Noise::new(2, 0.05).expect("noise");
    let mut x = 1.0;
    for i in 0..trace.len() {
        let u = -k * (x + n_replay.sample());
        assert!(
            (trace.y[i] - x).abs() <= 1e-12 && (trace.u[i] - u).abs() <= 1e-12,
            "sample {i}"
        );
        x += ts * (u + d_replay.sample());
    }
    // Same seeds, same trace; another seed, another trace.
    let mut d2 = Noise::new(1, 0.3).expect("noise");
    let mut n2 = Noise::new(2, 0.05).expect("noise");
    let again = Simulation::new(&p, &ZERO, &config)
        .initial_state(&[1.0])
        .disturbance(&mut d2)
        .measurement(&mut n2)
        .run(&mut c)
        .expect("run");
    assert_eq!(again, trace);
    let mut d3 = Noise::new(3, 0.3).expect("noise");
    let other = Simulation::new(&p, &ZERO, &config)
        .initial_state(&[1.0])
        .disturbance(&mut d3)
        .run(&mut c)
        .expect("run");
    assert_ne!(other.y, trace.y);
}

#[test]
fn builder_defaults_and_optional_noise() {
    // Without an initial state the run starts at zero; `None` noise is no noise.
    let p = plant(&[-1.0, -2.0], 1.0);
    let reference = Sine {
        amplitude: 1.0,
        frequency: 1.0,
    };
    let config = cfg(2.0, 0.01, 0.005);
    let mut c = LinearStateFeedback::new(vec![3.0, 4.0], 3.0).expect("controller");
    let zero = Simulation::new(&p, &reference, &config)
        .run(&mut c)
        .expect("run");
    let explicit = Simulation::new(&p, &reference, &config)
        .initial_state(&[0.0, 0.0])
        .disturbance(None)
        .measurement(None)
        .jitter(None)
        .run(&mut c)
        .expect("run");
    assert_eq!(zero, explicit);
    // A jitter of bound 0 keeps the nominal grid up to rounding of the accumulated time.
    let mut j = Noise::new(9, 0.0).expect("noise");
    let jittered = Simulation::new(&p, &reference, &config)
        .jitter(&mut j)
        .run(&mut c)
        .expect("run");
    for (a, b) in jittered.t.iter().zip(&zero.t) {
        assert!((a - b).abs() < 1e-12, "{a} vs {b}");
    }
}

/// w = 1 and all its derivatives.
struct Constant;

impl gearforge_core::sim::Reference for Constant {
    fn eval(&self, _t: f64, out: &mut [f64]) {
        out.fill(1.0);
    }
}

#[test]
fn jitter_stretches_the_sample_intervals() {
    // x' = u with u = w = 1 held: y at each sample is the jittered sample time itself.
    let p = plant(&[0.0], 1.0);
    let mut c = LinearStateFeedback::new(vec![0.0], 1.0).expect("controller");
    let mut j = Noise::new(4, 0.3).expect("noise");
    let config = cfg(1.0, 0.1, 0.025);
    let trace = Simulation::new(&p, &Constant, &config)
        .jitter(&mut j)
        .run(&mut c)
        .expect("run");
    assert_eq!(trace.len(), 10);
    let mut replay = Noise::new(4, 0.3).expect("noise");
    let mut t = 0.0;
    for i in 0..trace.len() {
        assert_eq!(trace.t[i], t, "sample {i}");
        assert!((trace.y[i] - t).abs() <= 1e-12, "sample {i}");
        t += 0.1 * (1.0 + replay.sample());
    }
    let plain = Simulation::new(&p, &Constant, &config)
        .run(&mut c)
        .expect("run");
    assert_ne!(plain.t, trace.t);
    assert_eq!(plain.t[3], 3.0 * 0.1);
}

#[test]
fn trait_objects_are_accepted() {
    let p: Box<dyn Plant> = Box::new(plant(&[0.0, 0.0], 1.0));
    let mut c: Box<dyn Controller> =
        Box::new(LinearStateFeedback::new(vec![1.0, 2.0], 1.0).expect("c"));
    let r = FnReference::new(vec![
        Box::new(|_| 1.0),
        Box::new(|_| 0.0),
        Box::new(|_| 0.0),
    ]);
    let trace = Simulation::new(p.as_ref(), &r, &cfg(20.0, 0.01, 0.01))
        .initial_state(&[0.0, 0.0])
        .run(c.as_mut())
        .expect("run");
    assert!((trace.y[trace.len() - 1] - 1.0).abs() < 1e-6);
}

#[test]
fn sample_count_and_divisor_tolerance() {
    assert_eq!(cfg(1.0, 0.3, 0.1).validate(), Ok((3, 3)));
    assert_eq!(cfg(1.0, 0.1, 0.1 / 3.0).validate(), Ok((10, 3)));
    assert_eq!(cfg(1.0, 1.0, 1.0).validate(), Ok((1, 1)));
    assert_eq!(cfg(700.0, 1e-3, 1e-4).validate(), Ok((700_000, 10)));
}

#[test]
fn invalid_configurations_are_errors() {
    let good = cfg(1.0, 0.1, 0.05);
    let bad = [
        SimConfig {
            duration: 0.0,
            ..good.clone()
        },
        SimConfig {
            duration: f64::NAN,
            ..good.clone()
        },
        SimConfig {
            duration: f64::INFINITY,
            ..good.clone()
        },
        SimConfig {
            sample_time: 0.0,
            ..good.clone()
        },
        SimConfig {
            sample_time: -0.1,
            ..good.clone()
        },
        SimConfig {
            sample_time: 2.0,
            ..good.clone()
        },
        SimConfig {
            step: 0.03,
            ..good.clone()
        },
        SimConfig {
            step: 0.2,
            ..good.clone()
        },
        SimConfig {
            step: 0.0,
            ..good.clone()
        },
        SimConfig {
            step: 1e-300,
            ..good.clone()
        },
        SimConfig {
            record_every: 0,
            ..good.clone()
        },
        SimConfig {
            settle_time: -1.0,
            ..good.clone()
        },
        SimConfig {
            settle_time: f64::NAN,
            ..good.clone()
        },
        SimConfig {
            duration: 1e300,
            sample_time: 1e-300,
            ..good.clone()
        },
    ];
    let p = plant(&[0.0], 1.0);
    for config in &bad {
        let mut c = LinearStateFeedback::new(vec![1.0], 0.0).expect("controller");
        let result = Simulation::new(&p, &ZERO, config)
            .initial_state(&[0.0])
            .run(&mut c);
        assert!(result.is_err(), "{config:?} was accepted");
    }
    assert!(matches!(
        cfg(1.0, 0.1, 0.03).validate(),
        Err(SimError::StepNotDivisor { .. })
    ));
    let msg = cfg(1.0, 0.0, 0.1)
        .validate()
        .expect_err("invalid")
        .to_string();
    assert_eq!(msg, "invalid sample_time: 0.0 is not positive");
}

#[test]
fn mismatched_inputs_are_errors() {
    let p = plant(&[0.0, 0.0], 1.0);
    let config = cfg(1.0, 0.1, 0.1);
    let mut c1 = LinearStateFeedback::new(vec![1.0], 0.0).expect("controller");
    assert_eq!(
        Simulation::new(&p, &ZERO, &config)
            .initial_state(&[0.0, 0.0])
            .run(&mut c1),
        Err(SimError::OrderMismatch {
            plant: 2,
            controller: 1
        })
    );
    let mut c2 = LinearStateFeedback::new(vec![1.0, 1.0], 0.0).expect("controller");
    assert!(matches!(
        Simulation::new(&p, &ZERO, &config)
            .initial_state(&[0.0])
            .run(&mut c2),
        Err(SimError::DimensionMismatch {
            expected: 2,
            found: 1,
            ..
        })
    ));
    assert!(
        Simulation::new(&p, &ZERO, &config)
            .initial_state(&[0.0, f64::NAN])
            .run(&mut c2)
            .is_err()
    );
    let short = FnReference::new(vec![Box::new(|_| 0.0), Box::new(|_| 0.0)]);
    assert_eq!(
        Simulation::new(&p, &short, &config)
            .initial_state(&[0.0, 0.0])
            .run(&mut c2),
        Err(SimError::ReferenceTooShort {
            needed: 3,
            available: 2
        })
    );
}

#[derive(Debug)]
struct WrongEstimates;

impl Controller for WrongEstimates {
    fn order(&self) -> usize {
        1
    }
    fn estimate_names(&self) -> Vec<String> {
        vec!["a".into(), "b".into()]
    }
    fn reset(&mut self) {}
    fn step(&mut self, _w: &[f64], _x: &[f64]) -> f64 {
        0.0
    }
    fn surface(&self) -> f64 {
        0.0
    }
    fn estimates(&self) -> &[f64] {
        &[1.0]
    }
}

#[test]
fn estimate_count_mismatch_is_an_error() {
    let p = plant(&[0.0], 1.0);
    let result = Simulation::new(&p, &ZERO, &cfg(1.0, 0.1, 0.1))
        .initial_state(&[0.0])
        .run(&mut WrongEstimates);
    assert_eq!(
        result,
        Err(SimError::EstimateCount {
            expected: 2,
            found: 1
        })
    );
}

#[test]
fn empty_trace_csv_has_only_the_header() {
    let trace = Trace::default();
    let mut out = Vec::new();
    trace.write_csv(&mut out).expect("csv");
    assert_eq!(out, b"t,w,y,e,s,u\n");
}
