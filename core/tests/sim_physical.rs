//! The physical gear train: energy, normal-form state, backlash, Coulomb friction, validation.

use gearforge_core::sim::{
    Coef, LinearStateFeedback, Link, NormalFormPlant, PhysicalTrain, Plant, Rk4, SimConfig,
    SimError, Simulation, Sine, TrainParams,
};

/// The paper's two-wheel train: motor on q[0] (radius r1), load q[1] (radius r2) is the output.
fn two_wheels(b1: f64, b2: f64, backlash: f64, coulomb: [f64; 2]) -> TrainParams {
    TrainParams {
        inertia: vec![0.1, 0.4],
        damping: vec![b1, b2],
        links: vec![Link {
            a: 0,
            b: 1,
            ga: 0.05,
            gb: 0.1,
            stiffness: 2e4,
            damping: 0.0,
            backlash,
        }],
        coulomb: coulomb.to_vec(),
        input: 0,
        input_gain: 1.0,
        output: 1,
        disturbance_gain: vec![0.0, 1.0],
    }
}

fn train(p: TrainParams) -> PhysicalTrain {
    PhysicalTrain::new(p).expect("valid train")
}

fn energy(p: &TrainParams, z: &[f64]) -> f64 {
    let m = p.inertia.len();
    let kinetic: f64 = (0..m)
        .map(|j| 0.5 * p.inertia[j] * z[m + j] * z[m + j])
        .sum();
    let potential: f64 = p
        .links
        .iter()
        .map(|l| {
            let delta = l.ga * z[l.a] - l.gb * z[l.b];
            let dz = if delta.abs() <= l.backlash {
                0.0
            } else {
                delta - l.backlash * delta.signum()
            };
            0.5 * l.stiffness * dz * dz
        })
        .sum();
    kinetic + potential
}

fn integrate(plant: &dyn Plant, z: &mut [f64], u: f64, h: f64, steps: usize) {
    let mut rk = Rk4::new(plant.dim());
    rk.integrate(plant, 0.0, z, u, 0.0, h, steps)
        .expect("integrate");
}

#[test]
fn undamped_energy_and_momentum_are_conserved() {
    // omega^2 = k (ga^2/J1 + gb^2/J2) = 1000: period ~0.2 s; 10 s = 50 periods.
    let params = two_wheels(0.0, 0.0, 0.0, [0.0, 0.0]);
    let plant = train(params.clone());
    let z0 = [0.01, 0.0, 0.5, -0.2];
    let e0 = energy(&params, &z0);
    let momentum = |z: &[f64]| 0.1 * z[2] / 0.05 + 0.4 * z[3] / 0.1;
    let mut drifts = Vec::new();
    for h in [4e-3, 2e-3] {
        let mut z = z0;
        integrate(&plant, &mut z, 0.0, h, (10.0 / h) as usize);
        let drift = (energy(&params, &z) - e0).abs() / e0;
        // RK4 loses (omega h)^6 / 72 of the energy per step on the oscillating mode.
        let theta = 1000f64.sqrt() * h;
        assert!(
            drift < 2.0 * (10.0 / h) * theta.powi(6) / 72.0,
            "h = {h}: drift {drift:e}"
        );
        // The linear invariant J1 v1 / ga + J2 v2 / gb is kept to rounding.
        assert!((momentum(&z) - momentum(&z0)).abs() < 1e-12);
        drifts.push(drift);
    }
    assert!(drifts[1] < 1e-5, "{drifts:?}");
    let ratio = drifts[0] / drifts[1];
    assert!(
        (25.0..40.0).contains(&ratio),
        "halving h reduced the drift {ratio}x, not ~32x"
    );
}

#[test]
fn normal_state_matches_finite_differences_of_the_output() {
    let plant = train(two_wheels(0.01, 0.02, 0.0, [0.0, 0.0]));
    assert_eq!(plant.relative_degree(), Some(4));
    let h = 1e-5;
    let u = 0.3;
    let mut z = [0.01, -0.02, 0.5, 0.1];
    integrate(&plant, &mut z, u, 1e-4, 1000); // somewhere along a trajectory
    // Three points z(t), z(t+h), z(t+2h) along the trajectory; central differences at t+h.
    let before = z;
    let mut after = z;
    integrate(&plant, &mut after, u, h, 1);
    let mid = after;
    integrate(&plant, &mut after, u, h, 1);
    let ns = |z: &[f64]| {
        let mut out = [0.0; 4];
        plant.normal_state(0.0, z, &mut out);
        out
    };
    let (n0, n1, n2) = (ns(&before), ns(&mid), ns(&after));
    assert_eq!(n1[0], plant.output(&mid));
    let y = [
        plant.output(&before),
        plant.output(&mid),
        plant.output(&after),
    ];
    let dy = (y[2] - y[0]) / (2.0 * h);
    let ddy = (y[2] - 2.0 * y[1] + y[0]) / (h * h);
    assert!(
        (dy - n1[1]).abs() <= 1e-7 * (1.0 + n1[1].abs()),
        "y': {dy} vs {}",
        n1[1]
    );
    assert!(
        (ddy - n1[2]).abs() <= 1e-4 * (1.0 + n1[2].abs()),
        "y'': {ddy} vs {}",
        n1[2]
    );
    // y''' from the normal-state entry 2 (u does not reach y''' at relative degree 4).
    let dddy = (n2[2] - n0[2]) / (2.0 * h);
    assert!(
        (dddy - n1[3]).abs() <= 1e-6 * (1.0 + n1[3].abs()),
        "y''': {dddy} vs {}",
        n1[3]
    );
}

#[test]
fn linear_train_equals_the_papers_normal_form() {
    // PAPER.md section 2 with kappa = c (cos^2 delta = 1), r1 = ga, r2 = gb.
    let (j1, j2, b1, b2, r1, r2, c) = (0.1, 0.4, 0.01, 0.02, 0.05, 0.1, 2e4);
    let train = train(two_wheels(b1, b2, 0.0, [0.0, 0.0]));
    let theta_g = c * r1 * r2 / (j1 * j2);
    let theta_f = [
        0.0,
        -c * (b1 * r2 * r2 + b2 * r1 * r1) / (j1 * j2),
        -(c * (j1 * r2 * r2 + j2 * r1 * r1) + b1 * b2) / (j1 * j2),
        -(b1 / j1 + b2 / j2),
    ];
    let nf = NormalFormPlant::new(
        theta_f.iter().map(|&v| Coef::Const(v)).collect(),
        Coef::Const(theta_g),
    )
    .expect("plant");
    let mut z = [0.01, -0.02, 0.5, 0.1];
    let mut x = [0.0; 4];
    train.normal_state(0.0, &z, &mut x);
    let (u, h) = (0.3, 1e-5);
    for _ in 0..50 {
        integrate(&train, &mut z, u, h, 100);
        integrate(&nf, &mut x, u, h, 100);
        let mut xz = [0.0; 4];
        train.normal_state(0.0, &z, &mut xz);
        for k in 0..4 {
            assert!(
                (xz[k] - x[k]).abs() <= 1e-8 * (1.0 + x[k].abs()),
                "x{k}: {} vs {}",
                xz[k],
                x[k]
            );
        }
    }
}

#[test]
fn inside_the_dead_zone_bodies_move_freely() {
    // Backlash half-width 0.5 on delta = q0 - q1; relative speed 0.2: no contact for 2.5 s.
    let mut params = two_wheels(0.0, 0.0, 0.5, [0.0, 0.0]);
    params.links[0].ga = 1.0;
    params.links[0].gb = 1.0;
    let plant = train(params.clone());
    let z0 = [0.0, 0.0, 0.1, -0.1];
    let mut z = z0;
    integrate(&plant, &mut z, 0.0, 1e-3, 2000);
    assert_eq!(&z[2..], &z0[2..], "velocities changed inside the dead zone");
    assert!(
        (z[0] - 0.2).abs() < 1e-14 && (z[1] + 0.2).abs() < 1e-14,
        "{z:?}"
    );
    // Later the teeth meet and exchange momentum; energy with the dead-zone potential is kept
    // approximately (the right-hand side is only Lipschitz at the contact).
    let e0 = energy(&params, &z0);
    integrate(&plant, &mut z, 0.0, 1e-4, 30_000);
    assert!(z[2] != z0[2] && z[3] != z0[3], "no contact happened: {z:?}");
    assert!((energy(&params, &z) - e0).abs() < 1e-6 * e0.max(1.0));
    // No backlash: the same start couples at once.
    let mut linear = params;
    linear.links[0].backlash = 0.0;
    let mut z = z0;
    integrate(&train(linear), &mut z, 0.0, 1e-3, 100);
    assert!(z[2] != z0[2]);
}

#[test]
fn coulomb_friction_decelerates_and_sticks() {
    // One body, J = 1, F = 1, v(0) = 1: v = 1 - t until it sticks near t = 1. The smoothed
    // friction is stiff near v = 0 (slope F / (J v_eps) = 1e4): RK4 needs h < 2.78e-4.
    let plant = train(TrainParams {
        inertia: vec![1.0],
        damping: vec![0.0],
        links: vec![],
        coulomb: vec![1.0],
        input: 0,
        input_gain: 1.0,
        output: 0,
        disturbance_gain: vec![1.0],
    });
    let mut z = [0.0, 1.0];
    integrate(&plant, &mut z, 0.0, 1e-4, 5000);
    assert!((z[1] - 0.5).abs() < 1e-9, "v(0.5) = {}", z[1]);
    assert!((z[0] - (0.5 - 0.125)).abs() < 1e-9, "q(0.5) = {}", z[0]);
    integrate(&plant, &mut z, 0.0, 1e-4, 15_000);
    assert!(z[1].abs() < 1e-6, "v(2) = {}", z[1]);
    // A force below F keeps it (nearly) stuck; u and d add up on the input coordinate.
    let mut z = [0.0, 0.0];
    integrate(&plant, &mut z, 0.5, 1e-4, 10_000);
    assert!(z[1].abs() < 1e-4 && z[1] > 0.0, "creep {}", z[1]);
    let mut dz = [0.0; 2];
    plant.derivative(0.0, &[0.0, 0.0], 2.0, 3.0, &mut dz);
    assert_eq!(dz, [0.0, 5.0]);
}

#[test]
fn relative_degree_and_rows() {
    let plant = train(two_wheels(0.01, 0.02, 0.0, [0.0, 0.0]));
    assert_eq!(plant.order(), 4);
    assert_eq!(plant.dim(), 4);
    assert_eq!(plant.normal_row(0), Some(&[0.0, 1.0, 0.0, 0.0][..]));
    assert_eq!(plant.normal_row(1), Some(&[0.0, 0.0, 0.0, 1.0][..]));
    assert_eq!(plant.normal_row(4), None);
    let mut collocated = two_wheels(0.01, 0.02, 0.0, [0.0, 0.0]);
    collocated.output = 0;
    assert_eq!(train(collocated).relative_degree(), Some(2));
    let mut no_input = two_wheels(0.01, 0.02, 0.0, [0.0, 0.0]);
    no_input.input_gain = 0.0;
    assert_eq!(train(no_input).relative_degree(), None);
}

#[test]
fn closed_loop_with_the_simulator() {
    // Zero feedback on the train: y follows the open-loop response, no divergence.
    let plant = train(two_wheels(0.01, 0.02, 0.001, [0.01, 0.01]));
    let mut ctrl = LinearStateFeedback::new(vec![0.0; 4], 0.0).expect("controller");
    let cfg = SimConfig {
        duration: 1.0,
        sample_time: 1e-3,
        step: 2.5e-5,
        record_every: 10,
        settle_time: 0.0,
    };
    let zero = Sine {
        amplitude: 0.0,
        frequency: 0.0,
    };
    let trace = Simulation::new(&plant, &zero, &cfg)
        .initial_state(&[0.0, 0.0, 1.0, 0.5])
        .run(&mut ctrl)
        .expect("run");
    assert!(trace.diverged_at.is_none());
    assert_eq!(trace.metrics.samples, 1000);
    assert!(trace.y.iter().all(|y| y.is_finite()));
}

#[test]
fn invalid_trains_are_errors() {
    let good = two_wheels(0.01, 0.02, 0.0, [0.0, 0.0]);
    let mut cases: Vec<(TrainParams, &str)> = Vec::new();
    let mut p = good.clone();
    p.inertia = vec![];
    p.damping = vec![];
    p.coulomb = vec![];
    p.disturbance_gain = vec![];
    p.links = vec![];
    cases.push((p, "invalid inertia: at least one coordinate is needed"));
    let mut p = good.clone();
    p.inertia[1] = 0.0;
    cases.push((p, "invalid inertia[1]: 0.0 is not positive"));
    let mut p = good.clone();
    p.inertia[0] = f64::NAN;
    cases.push((p, "invalid inertia[0]: NaN is not finite"));
    let mut p = good.clone();
    p.damping = vec![0.0];
    cases.push((p, "damping has length 1, expected 2"));
    let mut p = good.clone();
    p.coulomb[0] = -1.0;
    cases.push((p, "invalid coulomb[0]: -1.0 is negative"));
    let mut p = good.clone();
    p.output = 2;
    cases.push((p, "output index 2 is out of range for 2 coordinates"));
    let mut p = good.clone();
    p.links[0].b = 5;
    cases.push((p, "links[0].b index 5 is out of range for 2 coordinates"));
    let mut p = good.clone();
    p.links[0].b = 0;
    cases.push((
        p,
        "invalid links[0]: a link must connect two different coordinates",
    ));
    let mut p = good.clone();
    p.links[0].stiffness = -1.0;
    cases.push((p, "invalid links[0].stiffness: -1.0 is negative"));
    let mut p = good.clone();
    p.links[0].backlash = f64::INFINITY;
    cases.push((p, "invalid links[0].backlash: inf is not finite"));
    let mut p = good.clone();
    p.input_gain = f64::NAN;
    cases.push((p, "invalid input_gain: NaN is not finite"));
    for (params, message) in cases {
        let err = PhysicalTrain::new(params).expect_err(message);
        assert_eq!(err.to_string(), message);
    }
    assert!(matches!(
        PhysicalTrain::new(TrainParams { input: 3, ..good }),
        Err(SimError::IndexOutOfRange { index: 3, .. })
    ));
    // Wrong slice lengths give NaN, not a panic.
    let plant = train(two_wheels(0.0, 0.0, 0.0, [0.0, 0.0]));
    let mut dz = [0.0; 3];
    plant.derivative(0.0, &[0.0; 4], 0.0, 0.0, &mut dz);
    assert!(dz.iter().all(|v| v.is_nan()));
    assert!(plant.output(&[0.0]).is_nan());
}
