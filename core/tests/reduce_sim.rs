#![allow(clippy::unwrap_used)]
//! The derivation checked by simulation: for random chains (two to six bodies, meshes and
//! shafts, random parameters and initial states), integrating the physical train in its own
//! coordinates and integrating the derived normal form give the same output trajectory.
//!
//! The physical plant is built from the couplings directly (not from the symbolic
//! Euler-Lagrange equations), so this is an independent check of the whole reduction.

use gearforge_core::model::load_str;
use gearforge_core::reduce::derive;
use gearforge_core::scenario::train_params;
use gearforge_core::sim::{
    Coef, Controller, NormalFormPlant, PhysicalTrain, Plant, SimConfig, Simulation, Sine,
};
use proptest::prelude::*;

/// Open loop: u = w(t), whatever the state.
struct OpenLoop(usize);
impl Controller for OpenLoop {
    fn order(&self) -> usize {
        self.0
    }
    fn estimate_names(&self) -> Vec<String> {
        Vec::new()
    }
    fn reset(&mut self) {}
    fn step(&mut self, w: &[f64], _x: &[f64]) -> f64 {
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
    /// (kind: 0 mesh, 1 shaft, 2 shaft behind a gear stage of ratio r_from, r_from, r_to,
    /// stiffness)
    links: Vec<(u8, f64, f64, f64)>,
    unknown_stiffness: Vec<bool>,
}

fn chain(max_bodies: usize) -> impl Strategy<Value = Chain> {
    (2..=max_bodies).prop_flat_map(|n| {
        (
            prop::collection::vec(0.5f64..2.0, n),
            prop::collection::vec(0.0f64..0.3, n),
            prop::collection::vec((0u8..3, 0.3f64..1.5, 0.3f64..1.5, 5.0f64..40.0), n - 1),
            prop::collection::vec(any::<bool>(), n - 1),
        )
            .prop_map(|(inertia, damping, links, unknown_stiffness)| Chain {
                inertia,
                damping,
                links,
                unknown_stiffness,
            })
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
            "  rf{i}: {{ value: {rf:?} }}\n  rt{i}: {{ value: {rt:?} }}\n"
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
            _ => format!("kind: shaft, ratio: rf{i}, stiffness: k{i}"),
        };
        s.push_str(&format!(
            "    - {{ {rest}, from: body{i}, to: body{} }}\n",
            i + 1
        ));
    }
    let order = 2 * n;
    s.push_str(&format!(
        "  input: body0\n  output: body{}\ndisturbance: {{ bound: 0.1 }}\ncontroller:\n  surface: {{ poles: [{}] }}\n  switching: {{ gain: 1 }}\n  adaptation: {{ gain: 1 }}\n  sample_time: 0.01\n",
        n - 1,
        vec!["-1"; order - 1].join(", ")
    ));
    s
}

fn compare(c: &Chain, z0: &[f64]) -> Result<(), TestCaseError> {
    let text = yaml(c);
    let m =
        load_str(&text, "chain.yaml").map_err(|e| TestCaseError::fail(format!("{e}\n{text}")))?;
    let d = derive(&m).map_err(|e| TestCaseError::fail(format!("{e}\n{text}")))?;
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
    let a = Simulation::new(&physical, &input, &cfg)
        .initial_state(&z0)
        .run(&mut OpenLoop(n))
        .unwrap();
    let b = Simulation::new(&nf, &input, &cfg)
        .initial_state(&x0)
        .run(&mut OpenLoop(n))
        .unwrap();
    let scale = a.y.iter().fold(1e-3f64, |s, y| s.max(y.abs()));
    let worst =
        a.y.iter()
            .zip(&b.y)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
    prop_assert!(
        worst <= 1e-6 * scale,
        "order {n}: max |y_physical - y_normal_form| = {worst:e} (scale {scale:e})\n{text}"
    );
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
            (2, 2.5, 1.0, 10.0),
            (0, 1.2, 0.6, 25.0),
        ],
        unknown_stiffness: vec![true, false, true, false, false],
    };
    let z0 = [
        0.1, -0.2, 0.3, 0.0, 0.05, -0.1, 0.0, 0.2, -0.1, 0.1, 0.0, 0.3,
    ];
    compare(&c, &z0).unwrap();
}
