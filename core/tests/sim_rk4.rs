//! RK4 against closed-form solutions, with the tolerances its O(h^4) global error predicts.

use gearforge_core::sim::{Coef, NormalFormPlant, Plant, Rk4, SimError};
use std::f64::consts::PI;

fn plant(theta_f: &[f64], theta_g: f64) -> NormalFormPlant {
    NormalFormPlant::new(
        theta_f.iter().map(|&c| Coef::Const(c)).collect(),
        Coef::Const(theta_g),
    )
    .expect("valid plant")
}

/// Integrates `plant` from x0 over `steps` steps of `h` with u held.
fn run(p: &dyn Plant, x0: &[f64], u: f64, h: f64, steps: usize) -> Vec<f64> {
    let mut x = x0.to_vec();
    let mut rk = Rk4::new(p.dim());
    rk.integrate(p, 0.0, &mut x, u, 0.0, h, steps)
        .expect("integrate");
    x
}

#[test]
fn exponential_decay_error_is_fourth_order() {
    // x' = -a x, x(T) = exp(-a T); global error ~ exp(-aT) a T (a h)^4 / 120.
    let (a, t_end) = (2.0, 1.0);
    let p = plant(&[-a], 0.0);
    let exact = (-a * t_end).exp();
    let mut errors = Vec::new();
    for steps in [10usize, 20, 40, 80] {
        let h = t_end / steps as f64;
        let x = run(&p, &[1.0], 0.0, h, steps);
        let err = (x[0] - exact).abs();
        let predicted = exact * a * t_end * (a * h).powi(4) / 120.0;
        assert!(
            err > 0.8 * predicted && err < 1.25 * predicted,
            "h = {h}: error {err:e}, predicted {predicted:e}"
        );
        errors.push(err);
    }
    for pair in errors.windows(2) {
        let ratio = pair[0] / pair[1];
        assert!(
            (14.5..17.5).contains(&ratio),
            "halving h reduced the error {ratio}x, not ~16x"
        );
    }
}

#[test]
fn harmonic_oscillator_energy_and_phase_after_many_periods() {
    // x'' = -w^2 x, x(0) = 1, x'(0) = 0, integrated over 100 periods.
    // Per step RK4 loses energy (wh)^6 / 72 (relative) and phase (wh)^5 / 120.
    let omega = 2.0 * PI;
    let periods = 100.0;
    let p = plant(&[-omega * omega, 0.0], 0.0);
    let mut phase_errors = Vec::new();
    let mut energy_errors = Vec::new();
    for steps_per_period in [100usize, 200] {
        let h = 1.0 / steps_per_period as f64;
        let steps = (periods as usize) * steps_per_period;
        let x = run(&p, &[1.0, 0.0], 0.0, h, steps);
        let energy = 0.5 * (x[1] * x[1] + omega * omega * x[0] * x[0]);
        let energy0 = 0.5 * omega * omega;
        let rel_energy = (energy - energy0) / energy0;
        let theta = omega * h;
        let predicted_energy = -(steps as f64) * theta.powi(6) / 72.0;
        assert!(
            (rel_energy / predicted_energy - 1.0).abs() < 0.05,
            "energy drift {rel_energy:e}, predicted {predicted_energy:e}"
        );
        // x = A cos(phi), x' = -A w sin(phi); exact phi = 2 pi * periods = 0 (mod 2 pi).
        let phase = (-x[1] / omega).atan2(x[0]);
        let predicted_phase = -(steps as f64) * theta.powi(5) / 120.0;
        assert!(
            (phase / predicted_phase - 1.0).abs() < 0.05,
            "phase error {phase:e}, predicted {predicted_phase:e}"
        );
        phase_errors.push(phase.abs());
        energy_errors.push(rel_energy.abs());
    }
    let phase_ratio = phase_errors[0] / phase_errors[1];
    assert!(
        (15.0..17.0).contains(&phase_ratio),
        "phase ratio {phase_ratio}"
    );
    let energy_ratio = energy_errors[0] / energy_errors[1];
    assert!(
        (30.0..34.0).contains(&energy_ratio),
        "energy ratio {energy_ratio}"
    );
}

#[test]
fn constant_input_parabola_is_exact() {
    // x'' = u: RK4 integrates polynomials of degree <= 4 exactly, only rounding remains.
    let p = plant(&[0.0, 0.0], 1.0);
    let (u, h, steps) = (3.0, 0.1, 100);
    let x = run(&p, &[1.0, -2.0], u, h, steps);
    let t = h * steps as f64;
    let pos = 1.0 - 2.0 * t + 0.5 * u * t * t;
    let vel = -2.0 + u * t;
    assert!((x[0] - pos).abs() <= 1e-12 * pos.abs(), "{} vs {pos}", x[0]);
    assert!((x[1] - vel).abs() <= 1e-12 * vel.abs(), "{} vs {vel}", x[1]);
}

#[test]
fn time_varying_coefficient() {
    // x' = cos(t) x, x(0) = 1: x = exp(sin t).
    let p = NormalFormPlant::new(vec![Coef::func(f64::cos)], Coef::Const(0.0)).expect("plant");
    let t_end: f64 = 3.0;
    let exact = t_end.sin().exp();
    let errors: Vec<f64> = [30usize, 60, 120]
        .iter()
        .map(|&steps| (run(&p, &[1.0], 0.0, t_end / steps as f64, steps)[0] - exact).abs())
        .collect();
    assert!(errors[2] < 1e-7, "{errors:?}");
    for pair in errors.windows(2) {
        let ratio = pair[0] / pair[1];
        assert!((13.0..19.0).contains(&ratio), "ratio {ratio}");
    }
}

#[test]
fn disturbance_enters_the_last_state() {
    // x'' = d: the same parabola with d instead of u.
    let p = plant(&[0.0, 0.0], 1.0);
    let mut x = [0.0, 0.0];
    let mut rk = Rk4::new(2);
    rk.integrate(&p, 0.0, &mut x, 0.0, 2.0, 0.25, 4)
        .expect("integrate");
    assert_eq!(x, [1.0, 2.0]);
}

#[test]
fn step_checks_dimensions() {
    let p = plant(&[0.0, 0.0], 1.0);
    let mut rk = Rk4::new(2);
    let mut x3 = [0.0; 3];
    assert!(matches!(
        rk.step(&p, 0.0, &mut x3, 0.0, 0.0, 0.1),
        Err(SimError::DimensionMismatch {
            expected: 2,
            found: 3,
            ..
        })
    ));
    let mut rk3 = Rk4::new(3);
    assert!(rk3.step(&p, 0.0, &mut x3, 0.0, 0.0, 0.1).is_err());
    let mut x = [0.0; 2];
    assert!(rk.step(&p, 0.0, &mut x, 0.0, 0.0, f64::NAN).is_err());
    assert!(rk.step(&p, 0.0, &mut x, 1.0, 0.0, 0.1).is_ok());
}

#[test]
fn plant_validation_and_bad_slices() {
    assert!(NormalFormPlant::new(vec![], Coef::Const(1.0)).is_err());
    assert!(NormalFormPlant::new(vec![Coef::Const(f64::NAN)], Coef::Const(1.0)).is_err());
    assert!(NormalFormPlant::new(vec![Coef::Const(1.0)], Coef::Const(f64::INFINITY)).is_err());
    let p = plant(&[1.0, 2.0], 1.0);
    let mut dx = [0.0; 3];
    p.derivative(0.0, &[1.0, 2.0], 0.0, 0.0, &mut dx);
    assert!(dx.iter().all(|v| v.is_nan()));
    assert!(p.output(&[]).is_nan());
}
