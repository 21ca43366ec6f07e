//! The printed coefficients: the greedy factored forms ([`simplify`]) against egg's
//! ([`egg_form`]) on every coefficient and elimination term of the shipped models and of
//! chains of 2 to 5 bodies, and both against the exact value at the nominal parameters.

use gearforge_core::model::{Model, load_str};
use gearforge_core::reduce::simplify::{egg_form, simplify};
use gearforge_core::reduce::{Frac, derive};

fn shipped() -> Vec<Model> {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../models");
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .expect("models folder")
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "yaml"))
        .collect();
    files.sort();
    files
        .iter()
        .map(|p| {
            let text = std::fs::read_to_string(p).expect("model");
            load_str(&text, &p.display().to_string()).expect("shipped model loads")
        })
        .collect()
}

#[path = "common/chain.rs"]
mod chain;

/// The chain of the derivation benchmark with `n` bodies.
fn chain(n: usize) -> Model {
    load_str(&chain::chain_yaml(n), "chain.yaml").expect("chain loads")
}

/// Every exact fraction the derivation prints.
fn printed(d: &gearforge_core::reduce::Derivation) -> Vec<Frac> {
    let nf = &d.normal_form;
    let mut out: Vec<Frac> = nf.theta_f.iter().map(|c| c.exact.clone()).collect();
    out.push(nf.theta_g.exact.clone());
    out.extend(nf.lumped.iter().map(|l| l.exact.clone()));
    out.extend(nf.zeros.iter().map(|z| z.exact.clone()));
    for s in &d.steps {
        out.extend(s.terms.iter().map(|(_, f)| f.clone()));
    }
    out
}

#[test]
fn greedy_forms_are_exact_and_as_small_as_eggs() {
    let mut models = shipped();
    models.extend((2..=5).map(chain));
    let (mut greedy_nodes, mut egg_nodes, mut compared) = (0usize, 0usize, 0usize);
    for m in &models {
        let d = derive(m).expect("derives");
        let atoms = &d.normal_form.atoms;
        let nominal = |s: &str| m.parameters.get(s).map(|p| p.nominal());
        for f in printed(&d) {
            let g = simplify(&f, atoms).expect("factored form verifies");
            // Independently of the verification inside: the value at the nominal point.
            let exact = f.eval(&|a| {
                gearforge_core::reduce::poly::atom_expr(atoms, a)
                    .eval(&nominal)
                    .unwrap_or(f64::NAN)
            });
            if exact.is_finite() {
                let v = g.eval(&nominal).expect("evaluates");
                assert!(
                    (v - exact).abs() <= 1e-9 * exact.abs().max(1e-300),
                    "{}: `{g}` = {v}, exact {exact}",
                    m.name.value
                );
            }
            let e = egg_form(&f, atoms).expect("egg's form verifies");
            let (gn, en) = (g.rec().as_ref().len(), e.rec().as_ref().len());
            assert!(
                gn <= en + 6,
                "{}: greedy `{g}` ({gn} nodes) against egg's `{e}` ({en})",
                m.name.value
            );
            greedy_nodes += gn;
            egg_nodes += en;
            compared += 1;
        }
    }
    eprintln!("{compared} forms compared: greedy {greedy_nodes} nodes, egg {egg_nodes}");
    assert!(compared > 200, "{compared} coefficients compared");
    let ratio = greedy_nodes as f64 / egg_nodes as f64;
    assert!(ratio < 1.02, "greedy forms {ratio:.4} times egg's in total");
}

#[test]
fn the_paper_closed_forms_are_printed_factored() {
    let m = load_str(
        include_str!("../../models/two_wheel.yaml"),
        "two_wheel.yaml",
    )
    .expect("loads");
    let d = derive(&m).expect("derives");
    let nf = &d.normal_form;
    assert_eq!(
        nf.theta_f[2].expr.to_string(),
        "-((c*cos(delta)^2*(J1*r2^2 + J2*r1^2) + b1*b2)/(J1*J2))"
    );
    assert_eq!(
        nf.theta_f[1].expr.to_string(),
        "-(c*cos(delta)^2*(b1*r2^2 + b2*r1^2))/(J1*J2)"
    );
    assert_eq!(nf.theta_g.expr.to_string(), "c*r1*r2*cos(delta)^2/(J1*J2)");
}

mod random {
    use gearforge_core::expr::Number;
    use gearforge_core::reduce::Frac;
    use gearforge_core::reduce::poly::{AtomKind, Atoms, Mono, Poly};
    use gearforge_core::reduce::simplify::simplify;
    use proptest::prelude::*;

    const NAMES: [&str; 5] = ["a", "b", "c", "d", "e"];
    const VALUES: [f64; 5] = [1.3, 0.7, 2.1, 0.45, 1.9];

    /// A term: a coefficient p/q and exponents of the five atoms in -2..=3.
    fn term() -> impl Strategy<Value = (i128, i128, Vec<i32>)> {
        (
            -6i128..=6,
            1i128..=4,
            proptest::collection::vec(-2i32..=3, NAMES.len()),
        )
    }

    fn poly(atoms: &Atoms, terms: &[(i128, i128, Vec<i32>)]) -> Poly {
        let mut p = Poly::zero();
        for (num, den, exps) in terms {
            let c = Number::int(*num)
                .checked_div(&Number::int(*den))
                .expect("den > 0");
            let mut m: Vec<(u32, i32)> = exps
                .iter()
                .enumerate()
                .filter(|(_, e)| **e != 0)
                .map(|(i, e)| (atoms.get(NAMES[i]).expect("atom"), *e))
                .collect();
            m.sort();
            p = p.add(&Poly::monomial(Mono(m), c)).expect("small");
        }
        p
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        /// Any Laurent polynomial over a sum (or over 1) is factored, verified, and evaluates
        /// to the exact value.
        #[test]
        fn every_fraction_factors_to_its_value(
            num in proptest::collection::vec(term(), 0..14),
            den in proptest::collection::vec(term(), 0..3),
        ) {
            let mut atoms = Atoms::default();
            for n in NAMES {
                atoms.intern(n, AtomKind::Param { known: true });
            }
            let n = poly(&atoms, &num);
            let d = poly(&atoms, &den);
            let f = if d.is_zero() { Frac::poly(n) } else { Frac::new(n, d).expect("non-zero") };
            let e = simplify(&f, &atoms).map_err(|e| TestCaseError::fail(e.to_string()))?;
            let value = |s: &str| NAMES.iter().position(|n| *n == s).map(|i| VALUES[i]);
            let exact = f.eval(&|a| value(atoms.name(a)).unwrap_or(f64::NAN));
            let got = e.eval(&value).map_err(|e| TestCaseError::fail(format!("{e:?}")))?;
            prop_assert!(
                (got - exact).abs() <= 1e-9 * exact.abs().max(1.0),
                "`{e}` = {got}, exact {exact}"
            );
        }
    }
}

#[test]
fn a_sum_factor_shared_with_the_denominator_cancels() {
    // conveyor4: theta_f[6] is (J_g i^2 + J_d)(J_m b_t + J_t b_m) / (J_m J_t (J_g i^2 + J_d))
    // exactly (the fraction has no polynomial gcd); the printed form cancels the factor.
    let m = load_str(
        include_str!("../../models/conveyor4.yaml"),
        "conveyor4.yaml",
    )
    .expect("loads");
    let d = derive(&m).expect("derives");
    let c = &d.normal_form.theta_f[5];
    assert_eq!(c.expr.to_string(), "-((J_m*b_t + J_t*b_m)/(J_m*J_t))");
    assert!(
        !c.exact.den.0.is_empty() && c.exact.den.0.len() > 1,
        "the exact form keeps it"
    );
    // robot_joint's affine form no longer reads (..)(J_f + J_m n^2)/(J_f + J_m n^2).
    let m = load_str(
        include_str!("../../models/robot_joint.yaml"),
        "robot_joint.yaml",
    )
    .expect("loads");
    let d = derive(&m).expect("derives");
    for c in d.normal_form.theta_f.iter() {
        for (_, e, _) in &c.lumped {
            let t = e.to_string();
            assert!(!t.contains("n_hd^2 + J_f)/(J_m*n_hd^2 + J_f)"), "{t}");
        }
    }
}
