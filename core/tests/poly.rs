//! The exact polynomial algebra against a term-by-term reference written here: products,
//! sums of products and in-place sums, on random Laurent polynomials with rational
//! coefficients chosen so that terms cancel. The library forms products by sorting and
//! merging all term products, sums by merging sorted term lists (or inserting, for a few
//! terms into many), and falls back to insertion for products too large to hold at once; each
//! path must give the reference's polynomial exactly.

use gearforge_core::expr::Number;
use gearforge_core::reduce::poly::{Mono, Poly};
use proptest::prelude::*;
use std::collections::BTreeMap;

/// `a * b`, one term product at a time into a map (the textbook algorithm).
fn reference_mul(a: &Poly, b: &Poly) -> Poly {
    let mut out: BTreeMap<Mono, Number> = BTreeMap::new();
    for (ma, ca) in &a.0 {
        for (mb, cb) in &b.0 {
            let m = ma.mul(mb);
            let c = ca.checked_mul(cb).expect("small coefficients");
            let s = out.get(&m).map_or(c, |x| x.checked_add(&c).expect("small"));
            if s.is_zero() {
                out.remove(&m);
            } else {
                out.insert(m, s);
            }
        }
    }
    Poly(out)
}

/// `a + b`, term by term.
fn reference_add(a: &Poly, b: &Poly) -> Poly {
    let mut out = a.0.clone();
    for (m, c) in &b.0 {
        let s = out.get(m).map_or(*c, |x| x.checked_add(c).expect("small"));
        if s.is_zero() {
            out.remove(m);
        } else {
            out.insert(m.clone(), s);
        }
    }
    Poly(out)
}

/// A polynomial of up to `max_terms` terms over 4 atoms, exponents -2..=2, coefficients
/// +-1, +-2 or +-1/2 (few distinct monomials and coefficients, so products cancel often).
fn poly(max_terms: usize) -> impl Strategy<Value = Poly> {
    let term = (
        prop::collection::vec((0u32..4, -2i32..=2), 0..4),
        prop::sample::select(vec![-2i128, -1, 1, 2]),
        any::<bool>(),
    );
    prop::collection::vec(term, 0..=max_terms).prop_map(|terms| {
        let mut p = Poly::zero();
        for (factors, c, half) in terms {
            let mut m = Mono::one();
            for (a, e) in factors {
                if e != 0 {
                    m = m.mul(&Mono(vec![(a, e)]));
                }
            }
            let mut n = Number::int(c);
            if half {
                n = n.checked_div(&Number::int(2)).expect("nonzero");
            }
            p = reference_add(&p, &Poly::monomial(m, n));
        }
        p
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn products_equal_the_term_by_term_product(a in poly(12), b in poly(12)) {
        prop_assert_eq!(a.mul(&b).unwrap(), reference_mul(&a, &b));
    }

    #[test]
    fn sums_equal_the_term_by_term_sum(a in poly(30), b in poly(30), few in poly(2)) {
        // Comparable sizes take the merge, a few terms into many the insertion.
        for (x, y) in [(&a, &b), (&a, &few), (&few, &a)] {
            let mut s = x.clone();
            s.add_assign(y).unwrap();
            prop_assert_eq!(&s, &reference_add(x, y));
            prop_assert_eq!(x.add(y).unwrap(), reference_add(x, y));
        }
        // x - x cancels every term.
        let mut z = a.clone();
        z.sub_assign(&a).unwrap();
        prop_assert!(z.is_zero());
    }

    #[test]
    fn sums_of_products_equal_their_terms_summed(
        a in poly(8), b in poly(8), c in poly(8), d in poly(8),
    ) {
        let expected = reference_add(&reference_mul(&a, &b), &reference_mul(&c, &d));
        prop_assert_eq!(Poly::sum_of_products(&[(&a, &b), (&c, &d)]).unwrap(), expected);
    }

    #[test]
    fn products_by_a_monomial_equal_the_product_by_its_polynomial(
        a in poly(12), m in poly(1),
    ) {
        if let Some((mono, c)) = m.as_monomial() {
            prop_assert_eq!(a.mul_monomial(mono, c).unwrap(), reference_mul(&a, &m));
        }
    }
}

/// A product of more term products than are held at once (about 2^20) is summed term by
/// term instead; it equals the same product formed in two halves that are each sorted and
/// merged.
#[test]
fn a_product_too_large_to_sort_at_once_equals_its_halves_summed() {
    // (1 + x0 + .. ) with 1100 and 1000 distinct monomials: 1.1e6 term products, many equal.
    let sum = |terms: i32, atom: u32| {
        let mut p = Poly::zero();
        for k in 0..terms {
            let m = Mono(vec![(atom, k % 40 - 20), (atom + 1, k / 40 + 1)]);
            p.add_assign(&Poly::monomial(
                m,
                Number::int(i128::from(k % 7) + 1 - 8 * i128::from(k % 2)),
            ))
            .unwrap();
        }
        p
    };
    let a = sum(1100, 0);
    let b = sum(1000, 1);
    assert!(
        a.0.len() * b.0.len() > 1 << 20,
        "{} x {}",
        a.0.len(),
        b.0.len()
    );
    let whole = a.mul(&b).unwrap();
    let (lo, hi): (BTreeMap<_, _>, BTreeMap<_, _>) =
        a.0.iter().map(|(m, c)| (m.clone(), *c)).enumerate().fold(
            (BTreeMap::new(), BTreeMap::new()),
            |(mut lo, mut hi), (i, (m, c))| {
                if i % 2 == 0 {
                    lo.insert(m, c);
                } else {
                    hi.insert(m, c);
                }
                (lo, hi)
            },
        );
    let (lo, hi) = (Poly(lo), Poly(hi));
    assert!(lo.0.len() * b.0.len() <= 1 << 20);
    let halves = lo.mul(&b).unwrap().add(&hi.mul(&b).unwrap()).unwrap();
    assert_eq!(whole, halves);
    assert!(!whole.is_zero());
}
