#![allow(clippy::unwrap_used)]
//! The lumped unknowns on random trains (two to four bodies, meshes and shafts, any mix of
//! unknown inertias, dampings and stiffnesses): they are the fewest estimates that
//! parametrise the unknown coefficients affinely, never more than the unknown coefficients,
//! they reproduce every coefficient exactly, and their boxes enclose the sampled values
//! within twice the sampled span.
//!
//! The independent expectation of "fewest" is the affine dimension of the coefficient vector
//! over the box: the rank of the centred matrix of theta(p) at random parameter points p,
//! computed from the exact coefficients alone (not from the affine forms the derivation
//! builds).

use gearforge_core::model::load_str;
use gearforge_core::reduce::{NormalForm, derive};
use nalgebra::DMatrix;
use proptest::prelude::*;

#[derive(Clone, Debug)]
struct Train {
    /// Per body: (inertia, damping, inertia unknown, damping unknown).
    bodies: Vec<(f64, f64, bool, bool)>,
    /// Per coupling: (mesh, stiffness, stiffness unknown).
    links: Vec<(bool, f64, bool)>,
}

fn train() -> impl Strategy<Value = Train> {
    (2usize..=4).prop_flat_map(|n| {
        (
            prop::collection::vec((0.5f64..2.0, 0.02f64..0.3, any::<bool>(), any::<bool>()), n),
            prop::collection::vec((any::<bool>(), 5.0f64..40.0, any::<bool>()), n - 1),
        )
            .prop_map(|(bodies, links)| Train { bodies, links })
    })
}

/// A parameter line: known, or unknown over +-30 %.
fn param(name: &str, v: f64, unknown: bool) -> String {
    if unknown {
        format!(
            "  {name}: {{ nominal: {v:?}, range: [{:?}, {:?}] }}\n",
            0.7 * v,
            1.3 * v
        )
    } else {
        format!("  {name}: {{ value: {v:?} }}\n")
    }
}

fn yaml(t: &Train) -> String {
    let n = t.bodies.len();
    let mut s = String::from("name: lumped\ndescription: \"random train\"\nparameters:\n");
    for (i, (j, b, ju, bu)) in t.bodies.iter().enumerate() {
        s += &param(&format!("J{i}"), *j, *ju);
        s += &param(&format!("b{i}"), *b, *bu);
    }
    for (i, (_, k, ku)) in t.links.iter().enumerate() {
        s += &param(&format!("k{i}"), *k, *ku);
        s += &format!("  r{i}: {{ value: {:?} }}\n", 0.5 + 0.1 * i as f64);
    }
    s += "train:\n  bodies:\n";
    for i in 0..n {
        s += &format!("    - {{ name: body{i}, inertia: J{i}, damping: b{i} }}\n");
    }
    s += "  couplings:\n";
    for (i, (mesh, _, _)) in t.links.iter().enumerate() {
        let kind = if *mesh {
            format!("kind: mesh, radii: [r{i}, 1], stiffness: k{i}")
        } else {
            format!("kind: shaft, stiffness: k{i}")
        };
        s += &format!("    - {{ {kind}, from: body{i}, to: body{} }}\n", i + 1);
    }
    s += &format!(
        "  input: body0\n  output: body{}\ndisturbance: {{ bound: 0.1 }}\ncontroller:\n  surface: {{ poles: [{}] }}\n  switching: {{ gain: 1 }}\n  adaptation: {{ gain: 1 }}\n  sample_time: 0.01\n",
        n - 1,
        vec!["-1"; 2 * n - 1].join(", ")
    );
    s
}

/// The numerical rank of `m` (singular values above `tol` times the largest).
fn rank(m: &DMatrix<f64>, tol: f64) -> usize {
    let sv = m.clone().svd(false, false).singular_values;
    let top = sv.iter().copied().fold(0.0f64, f64::max);
    sv.iter().filter(|s| **s > tol * top).count()
}

/// The coefficients (theta_f then theta_g) at a parameter point.
fn coefficients(nf: &NormalForm, value: &dyn Fn(&str) -> Option<f64>) -> Vec<f64> {
    let (mut f, g) = nf.eval_at(value);
    f.push(g);
    f
}

fn check(t: &Train) -> Result<(), TestCaseError> {
    let src = yaml(t);
    let m = load_str(&src, "lumped.yaml").unwrap();
    let d = derive(&m).unwrap();
    let nf = &d.normal_form;
    let all: Vec<_> = nf
        .theta_f
        .iter()
        .chain(std::iter::once(&nf.theta_g))
        .collect();
    let unknown_coefficients = all.iter().filter(|c| !c.known).count();
    prop_assert!(
        nf.lumped.len() <= unknown_coefficients,
        "{} lumped unknowns for {unknown_coefficients} unknown coefficients\n{src}",
        nf.lumped.len()
    );
    // Deterministic points spread over the box (a Weyl sequence per parameter).
    let unknown: Vec<(&String, f64, f64)> = m
        .parameters
        .iter()
        .filter_map(|(k, p)| {
            let (lo, hi) = p.range();
            (hi > lo).then_some((k, lo, hi))
        })
        .collect();
    // Every corner of the box (where a coefficient monotone in each parameter has its
    // extremes), then points inside it.
    let corners = 1usize << unknown.len();
    let points = corners + 40 + 4 * nf.lumped.len();
    let value_at = |k: usize| {
        let unknown = unknown.clone();
        let m = &m;
        move |s: &str| -> Option<f64> {
            match unknown.iter().position(|u| u.0 == s) {
                Some(i) if k < corners => {
                    let (_, lo, hi) = unknown[i];
                    Some(if (k >> i) & 1 == 1 { hi } else { lo })
                }
                Some(i) => {
                    let (_, lo, hi) = unknown[i];
                    const PRIMES: [f64; 12] = [
                        2.0, 3.0, 5.0, 7.0, 11.0, 13.0, 17.0, 19.0, 23.0, 29.0, 31.0, 37.0,
                    ];
                    let alpha = PRIMES[i % 12].sqrt().fract() + (i / 12) as f64 * 1e-3;
                    let x = (0.5 + alpha * k as f64).fract();
                    Some(lo + (hi - lo) * x)
                }
                None => m.parameters.get(s).map(|p| p.nominal()),
            }
        }
    };
    let rows: Vec<Vec<f64>> = (0..points)
        .map(|k| coefficients(nf, &value_at(k)))
        .collect();
    let cols = rows[0].len();
    let mean: Vec<f64> = (0..cols)
        .map(|j| rows.iter().map(|r| r[j]).sum::<f64>() / points as f64)
        .collect();
    // A coefficient that does not vary (beyond rounding) contributes nothing.
    let scale: Vec<f64> = (0..cols)
        .map(|j| {
            let spread = rows
                .iter()
                .map(|r| (r[j] - mean[j]).abs())
                .fold(0.0f64, f64::max);
            let size = rows.iter().map(|r| r[j].abs()).fold(0.0f64, f64::max);
            if spread > 1e-12 * size { spread } else { 0.0 }
        })
        .collect();
    let centred = DMatrix::from_fn(points, cols, |k, j| {
        if scale[j] > 0.0 {
            (rows[k][j] - mean[j]) / scale[j]
        } else {
            0.0
        }
    });
    let dimension = rank(&centred, 1e-8);
    prop_assert_eq!(
        nf.lumped.len(),
        dimension,
        "the lumped unknowns are not the fewest\n{}",
        src
    );
    // Every coefficient is its affine form at the lumped unknowns' own values, and every
    // box encloses the sampled values within twice their span.
    let mut lumped_samples = vec![Vec::new(); nf.lumped.len()];
    for (k, row) in rows.iter().enumerate() {
        let value = value_at(k);
        let lambda: Vec<f64> = nf
            .lumped
            .iter()
            .map(|l| nf.eval_exact(&l.exact, &value))
            .collect();
        for (j, l) in lambda.iter().enumerate() {
            lumped_samples[j].push(*l);
        }
        for (i, c) in all.iter().enumerate() {
            if c.known {
                continue;
            }
            let terms: Vec<f64> = c.lumped.iter().map(|(j, _, kv)| kv * lambda[*j]).collect();
            let affine = c.constant.1 + terms.iter().sum::<f64>();
            let size = c.constant.1.abs() + terms.iter().map(|v| v.abs()).sum::<f64>();
            prop_assert!(
                (affine - row[i]).abs() <= 1e-9 * size.max(row[i].abs()),
                "coefficient {i}: affine form {affine:e}, exact {:e}\n{src}",
                row[i]
            );
        }
    }
    for (l, samples) in nf.lumped.iter().zip(&lumped_samples) {
        let lo = samples.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = samples.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let slack = 1e-9 * lo.abs().max(hi.abs());
        prop_assert!(
            l.interval.lo() <= lo + slack && l.interval.hi() >= hi - slack,
            "{}: box [{}, {}] misses the sampled [{lo}, {hi}]",
            l.name,
            l.interval.lo(),
            l.interval.hi()
        );
        prop_assert!(
            l.interval.hi() - l.interval.lo() <= 2.0 * (hi - lo) + slack,
            "{}: box [{}, {}] is more than twice the sampled [{lo}, {hi}]\n{src}",
            l.name,
            l.interval.lo(),
            l.interval.hi()
        );
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn lumped_unknowns_are_the_fewest_and_exact_on_random_trains(t in train()) {
        check(&t)?;
    }
}

#[test]
fn a_train_with_more_monomials_than_coefficients_gets_one_estimate_per_direction() {
    // Four bodies with the load's inertia, the middle damping and the last stiffness unknown:
    // the monomials in J3, b2, k2 outnumber the unknown coefficients, so the estimates are
    // coefficients, as many as the coefficient vector's dimensions over the box.
    let t = Train {
        bodies: vec![
            (1.0, 0.1, false, false),
            (0.8, 0.05, false, false),
            (1.2, 0.2, false, true),
            (1.5, 0.1, true, false),
        ],
        links: vec![
            (true, 20.0, false),
            (false, 10.0, false),
            (false, 15.0, true),
        ],
    };
    check(&t).unwrap();
    let d = derive(&load_str(&yaml(&t), "four.yaml").unwrap()).unwrap();
    let names: Vec<&str> = d
        .normal_form
        .lumped
        .iter()
        .map(|l| l.name.as_str())
        .collect();
    assert!(names.contains(&"theta_g"), "{names:?}");
}

#[test]
fn a_badly_scaled_train_with_a_dependent_row_gets_the_fewest() {
    // Found by the property test: a shaft then a mesh, b0, b1 and k0 unknown. b0 k0 and b1 k0
    // always enter with the same weight, so six monomials span five directions; the rows are
    // scaled so unevenly (k0 ~ 50, b0 b1 ~ 2e-3) that Gram-Schmidt took the dependent row for
    // an independent one.
    let t = Train {
        bodies: vec![
            (0.9007520237567495, 0.02161431609181487, false, true),
            (0.932011910248713, 0.07182941243236216, false, true),
            (1.1970240317266518, 0.21368595085917363, false, false),
        ],
        links: vec![(false, 39.47464534576551, true), (true, 5.0, false)],
    };
    check(&t).unwrap();
    let d = derive(&load_str(&yaml(&t), "three.yaml").unwrap()).unwrap();
    assert_eq!(d.normal_form.lumped.len(), 5);
}
