//! A throughput run: 700,000 samples of a 4th-order normal form with a trivial controller.
//! Not a timed test (figures belong in benchmarks): it prints the elapsed time; run with
//! `cargo test --release -p gearforge-core --test sim_speed -- --nocapture`.

use gearforge_core::sim::{
    Coef, LinearStateFeedback, NormalFormPlant, SimConfig, Simulation, Sine,
};
use std::time::Instant;

#[test]
fn seven_hundred_thousand_samples() {
    // x'''' = u, u = -(x1 + 4 x2 + 6 x3 + 4 x4) + w: closed-loop poles all at -1.
    let plant = NormalFormPlant::new((0..4).map(|_| Coef::Const(0.0)).collect(), Coef::Const(1.0))
        .expect("plant");
    let mut ctrl = LinearStateFeedback::new(vec![1.0, 4.0, 6.0, 4.0], 1.0).expect("controller");
    let reference = Sine {
        amplitude: 1.0,
        frequency: 0.1,
    };
    let cfg = SimConfig {
        duration: 700.0,
        sample_time: 1e-3,
        step: 1e-3,
        record_every: 1,
        settle_time: 100.0,
    };
    let start = Instant::now();
    let trace = Simulation::new(&plant, &reference, &cfg)
        .initial_state(&[0.2, 0.0, 0.0, 0.0])
        .run(&mut ctrl)
        .expect("run");
    let elapsed = start.elapsed();
    eprintln!("700000 samples (1 RK4 step each, every sample recorded): {elapsed:?}");
    assert_eq!(trace.metrics.samples, 700_000);
    assert_eq!(trace.len(), 700_000);
    assert!(trace.diverged_at.is_none());
    // Tracking sin(0.1 t) with unit DC gain and slow reference: the error is small.
    assert!(trace.metrics.max_abs_e_after_settle < 0.5);
}
