#![allow(clippy::unwrap_used)]
//! The derivation checked by simulation: for random chains (two to six bodies, meshes and
//! shafts, geared and damped shafts, random parameters and initial states), integrating the
//! physical train in its own coordinates and integrating the derived normal form give the same
//! trajectory of the measured state's first entry: y itself, or with damped couplings (zeros
//! in y / u) the reduced form's (N(0) / N(s)) y. And the derived transfer function, zeros
//! included, equals (M s^2 + C s + K)^-1 b of the Euler-Lagrange matrices at random
//! frequencies.
//!
//! The physical plant is built from the couplings directly (not from the symbolic
//! Euler-Lagrange equations), so this is an independent check of the whole reduction.

use gearforge_core::model::load_str;
use gearforge_core::reduce::derive;
use gearforge_core::scenario::train_params;
use gearforge_core::sim::{
    Coef, Controller, NormalFormPlant, PhysicalTrain, Plant, SimConfig, Simulation, Sine,
};
use nalgebra::{Complex, DMatrix, DVector};
use proptest::prelude::*;

/// Open loop: u = w(t), whatever the state; records the measured state's first entry.
struct OpenLoop(usize, Vec<f64>);
impl Controller for OpenLoop {
    fn order(&self) -> usize {
        self.0
    }
    fn estimate_names(&self) -> Vec<String> {
        Vec::new()
    }
    fn reset(&mut self) {
        self.1.clear();
    }
    fn step(&mut self, w: &[f64], x: &[f64]) -> f64 {
        self.1.push(x[0]);
        w[0]
    }
    fn surface(&self) -> f64 {
        0.0
    }
    fn estimates(&self) -> &[f64] {
        &[]
    }
}

#[derive(Debug, Clone)]
struct Chain {
    inertia: Vec<f64>,
    damping: Vec<f64>,
    /// (kind: 0 mesh, 1 shaft, 2 shaft behind a gear stage of ratio r_from, 3 that shaft damped
    /// with d = 0.05 + 0.1 r_to; r_from, r_to, stiffness)
    links: Vec<(u8, f64, f64, f64)>,
    unknown_stiffness: Vec<bool>,
    /// The output body (the far end, or anywhere on the chain).
    output: usize,
}

fn chain(max_bodies: usize) -> impl Strategy<Value = Chain> {
    (2..=max_bodies).prop_flat_map(|n| {
        (
            prop::collection::vec(0.5f64..2.0, n),
            prop::collection::vec(0.02f64..0.3, n),
            prop::collection::vec((0u8..4, 0.3f64..1.5, 0.3f64..1.5, 5.0f64..40.0), n - 1),
            prop::collection::vec(any::<bool>(), n - 1),
            // Half the chains track the far end, the others any body.
            (any::<bool>(), 0..n).prop_map(move |(end, k)| if end { n - 1 } else { k }),
        )
            .prop_map(
                |(inertia, damping, links, unknown_stiffness, output)| Chain {
                    inertia,
                    damping,
                    links,
                    unknown_stiffness,
                    output,
                },
            )
    })
}

fn yaml(c: &Chain) -> String {
    let n = c.inertia.len();
    let mut s = String::from("name: chain\ndescription: \"random chain\"\nparameters:\n");
    for i in 0..n {
        s.push_str(&format!(
            "  J{i}: {{ value: {:?} }}\n  b{i}: {{ value: {:?} }}\n",
            c.inertia[i], c.damping[i]
        ));
    }
    for (i, (_, rf, rt, k)) in c.links.iter().enumerate() {
        s.push_str(&format!(
            "  rf{i}: {{ value: {rf:?} }}\n  rt{i}: {{ value: {rt:?} }}\n  d{i}: {{ value: {:?} }}\n",
            0.05 + 0.1 * rt
        ));
        if c.unknown_stiffness[i] {
            s.push_str(&format!(
                "  k{i}: {{ nominal: {k:?}, range: [{:?}, {:?}] }}\n",
                k * 0.5,
                k * 1.5
            ));
        } else {
            s.push_str(&format!("  k{i}: {{ value: {k:?} }}\n"));
        }
    }
    s.push_str("train:\n  bodies:\n");
    for i in 0..n {
        s.push_str(&format!(
            "    - {{ name: body{i}, inertia: J{i}, damping: b{i} }}\n"
        ));
    }
    s.push_str("  couplings:\n");
    for (i, (kind, _, _, _)) in c.links.iter().enumerate() {
        let rest = match kind {
            0 => format!("kind: mesh, radii: [rf{i}, rt{i}], stiffness: k{i}"),
            1 => format!("kind: shaft, stiffness: k{i}"),
            2 => format!("kind: shaft, ratio: rf{i}, stiffness: k{i}"),
            _ => format!("kind: shaft, ratio: rf{i}, stiffness: k{i}, damping: d{i}"),
        };
        s.push_str(&format!(
            "    - {{ {rest}, from: body{i}, to: body{} }}\n",
            i + 1
        ));
    }
    let order = 2 * n;
    s.push_str(&format!(
        "  input: body0\n  output: body{}\ndisturbance: {{ bound: 0.1 }}\ncontroller:\n  surface: {{ poles: [{}] }}\n  switching: {{ gain: 1 }}\n  adaptation: {{ gain: 1 }}\n  sample_time: 0.01\n",
        c.output,
        vec!["-1"; order - 1].join(", ")
    ));
    s
}

fn compare(c: &Chain, z0: &[f64]) -> Result<(), TestCaseError> {
    let text = yaml(c);
    let m =
        load_str(&text, "chain.yaml").map_err(|e| TestCaseError::fail(format!("{e}\n{text}")))?;
    let d = match derive(&m) {
        Ok(d) => d,
        // An inner output whose zeros Kharitonov's test cannot prove stable is refused: not a
        // case to compare.
        Err(e) if e.to_string().contains("cannot be proven") => {
            prop_assume!(false);
            unreachable!()
        }
        Err(e) => return Err(TestCaseError::fail(format!("{e}\n{text}"))),
    };
    let n = d.normal_form.order;
    prop_assert_eq!(n, 2 * c.inertia.len());
    let nominal = |s: &str| m.parameters.get(s).map(|p| p.nominal());
    let params = train_params(d.train.as_ref().unwrap(), &nominal).unwrap();
    let physical = PhysicalTrain::new(params).unwrap();
    let (f, g) = d.normal_form.eval_at(&nominal);
    let nf =
        NormalFormPlant::new(f.into_iter().map(Coef::Const).collect(), Coef::Const(g)).unwrap();
    let z0: Vec<f64> = z0.iter().copied().take(physical.dim()).collect();
    let mut x0 = vec![0.0; n];
    physical.normal_state(0.0, &z0, &mut x0);
    let cfg = SimConfig {
        duration: 4.0,
        sample_time: 0.01,
        step: 0.0005,
        record_every: 1,
        settle_time: 0.0,
    };
    let input = Sine {
        amplitude: 1.0,
        frequency: 2.3,
    };
    let mut a = OpenLoop(n, Vec::new());
    Simulation::new(&physical, &input, &cfg)
        .initial_state(&z0)
        .run(&mut a)
        .unwrap();
    let mut b = OpenLoop(n, Vec::new());
    Simulation::new(&nf, &input, &cfg)
        .initial_state(&x0)
        .run(&mut b)
        .unwrap();
    let zeros = d.normal_form.zeros.len();
    prop_assert_eq!(
        zeros,
        c.links[..c.output].iter().filter(|l| l.0 == 3).count(),
        "one zero per damped coupling between the input and the output"
    );
    let scale = a.1.iter().fold(1e-3f64, |s, y| s.max(y.abs()));
    let worst =
        a.1.iter()
            .zip(&b.1)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
    prop_assert!(
        worst <= 1e-6 * scale,
        "order {n}, {zeros} zeros: max |x0_physical - x0_normal_form| = {worst:e} (scale {scale:e})\n{text}"
    );
    // The transfer function with its zeros against the Euler-Lagrange matrices.
    let lin = d.linear.as_ref().unwrap();
    let ev = |e: &gearforge_core::expr::Expr| e.eval(&nominal).unwrap();
    let zs: Vec<f64> = d.normal_form.zeros.iter().map(|z| z.nominal).collect();
    let (f_nominal, g_nominal) = d.normal_form.eval_at(&nominal);
    let m = lin.coordinates.len();
    for omega in [0.37, 1.9, 7.3, 41.0] {
        let s = Complex::new(0.0, omega);
        let mat = DMatrix::from_fn(m, m, |i, j| {
            s * s * ev(&lin.mass[i][j]) + s * ev(&lin.damping[i][j]) + ev(&lin.stiffness[i][j])
        });
        let rhs = DVector::from_fn(m, |i, _| Complex::new(ev(&lin.input[i]), 0.0));
        let want = mat.lu().solve(&rhs).unwrap()[lin.output];
        let mut den = s.powi(n as i32);
        for (k, fk) in f_nominal.iter().enumerate() {
            den -= s.powi(k as i32) * fk;
        }
        // The part beyond an inner output: A(s) / A(0).
        let beyond = d
            .normal_form
            .internal
            .as_ref()
            .map_or(Complex::new(1.0, 0.0), |z| {
                let a: Vec<f64> = z.coefficients.iter().map(|c| c.1).collect();
                a.iter()
                    .rev()
                    .fold(Complex::new(0.0, 0.0), |acc, ak| acc * s + ak)
                    / a[0]
            });
        let num = zs
            .iter()
            .fold(Complex::new(g_nominal, 0.0) * beyond, |acc, z| {
                acc * (Complex::new(1.0, 0.0) - s / z)
            });
        let got = num / den;
        prop_assert!(
            (got - want).norm() <= 1e-8 * want.norm(),
            "order {n}, {zeros} zeros, w {omega}: {got} vs {want}\n{text}"
        );
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    fn derived_normal_form_reproduces_the_physical_train(
        c in chain(6),
        z0 in prop::collection::vec(-1.0f64..1.0, 12),
    ) {
        compare(&c, &z0)?;
    }
}

#[test]
fn six_body_chain_matches_by_simulation() {
    let c = Chain {
        inertia: vec![1.0, 0.7, 1.3, 0.9, 1.1, 1.6],
        damping: vec![0.1, 0.0, 0.05, 0.2, 0.0, 0.1],
        links: vec![
            (0, 0.5, 1.0, 20.0),
            (1, 1.0, 1.0, 15.0),
            (0, 0.8, 0.4, 30.0),
            (3, 2.5, 1.0, 10.0),
            (0, 1.2, 0.6, 25.0),
        ],
        unknown_stiffness: vec![true, false, true, false, false],
        output: 5,
    };
    let z0 = [
        0.1, -0.2, 0.3, 0.0, 0.05, -0.1, 0.0, 0.2, -0.1, 0.1, 0.0, 0.3,
    ];
    compare(&c, &z0).unwrap();
}
