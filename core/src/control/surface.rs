//! The sliding surface: p(lambda) = a1 + a2 lambda + ... + a(n-1) lambda^(n-2) + lambda^(n-1).

use nalgebra::DMatrix;

/// The coefficients a1..a(n-1) of prod (lambda - p_i).
///
/// ```
/// use gearforge_core::control::coefficients_from_poles;
/// assert_eq!(coefficients_from_poles(&[-5.0, -5.0, -5.0]), vec![125.0, 75.0, 15.0]);
/// ```
pub fn coefficients_from_poles(poles: &[f64]) -> Vec<f64> {
    // c holds the monic polynomial, lowest degree first.
    let mut c = vec![1.0];
    for p in poles {
        let mut next = vec![0.0; c.len() + 1];
        for (k, ck) in c.iter().enumerate() {
            next[k + 1] += ck;
            next[k] -= p * ck;
        }
        c = next;
    }
    c.pop();
    c
}

/// The roots (re, im) of the monic polynomial with lower coefficients `a` (a1 first).
pub fn roots(a: &[f64]) -> Vec<(f64, f64)> {
    let m = a.len();
    if m == 0 {
        return Vec::new();
    }
    // Companion matrix.
    let mut c = DMatrix::<f64>::zeros(m, m);
    for i in 1..m {
        c[(i, i - 1)] = 1.0;
    }
    for (i, ai) in a.iter().enumerate() {
        c[(i, m - 1)] = -ai;
    }
    let mut r: Vec<(f64, f64)> = c
        .complex_eigenvalues()
        .iter()
        .map(|z| (z.re, z.im))
        .collect();
    r.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.total_cmp(&y.1)));
    r
}

/// Whether the monic polynomial with lower coefficients `a` is Hurwitz (Routh-Hurwitz test).
///
/// ```
/// use gearforge_core::control::is_hurwitz;
/// assert!(is_hurwitz(&[125.0, 75.0, 15.0]));
/// assert!(!is_hurwitz(&[1.0, 1.0, 0.5])); // lambda^3 + 0.5 lambda^2 + lambda + 1
/// assert!(is_hurwitz(&[]));
/// ```
pub fn is_hurwitz(a: &[f64]) -> bool {
    if a.is_empty() {
        return true;
    }
    if a.iter().any(|x| !x.is_finite() || *x <= 0.0) {
        return false;
    }
    // Coefficients from the highest degree down: 1, a(m), ..., a1.
    let mut coeffs = vec![1.0];
    coeffs.extend(a.iter().rev());
    let n = coeffs.len();
    let mut row0: Vec<f64> = coeffs.iter().step_by(2).copied().collect();
    let mut row1: Vec<f64> = coeffs.iter().skip(1).step_by(2).copied().collect();
    for _ in 0..n - 1 {
        if row1.is_empty() || row1[0] <= 0.0 {
            return false;
        }
        let mut next = Vec::with_capacity(row0.len());
        for k in 0..row0.len().saturating_sub(1) {
            let b = row1.get(k + 1).copied().unwrap_or(0.0);
            next.push(row0[k + 1] - row0[0] * b / row1[0]);
        }
        row0 = row1;
        row1 = next;
        if row1.is_empty() {
            break;
        }
    }
    row0.first().is_some_and(|x| *x > 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hurwitz_agrees_with_roots() {
        let table: [&[f64]; 8] = [
            &[2.0],
            &[-1.0],
            &[2.0, 3.0],
            &[6.0, 11.0, 6.0],
            &[125.0, 75.0, 15.0],
            &[1.0, 1.0, 0.5],
            &[24.0, 50.0, 35.0, 10.0],
            &[1.0, 0.0, 1.0],
        ];
        for a in table {
            let stable = roots(a).iter().all(|r| r.0 < 0.0);
            assert_eq!(is_hurwitz(a), stable, "{a:?}: roots {:?}", roots(a));
        }
    }

    #[test]
    fn poles_round_trip() {
        let a = coefficients_from_poles(&[-1.0, -2.0, -3.0, -4.0]);
        assert_eq!(a, vec![24.0, 50.0, 35.0, 10.0]);
        let r = roots(&a);
        for (got, want) in r.iter().zip([-4.0, -3.0, -2.0, -1.0]) {
            assert!((got.0 - want).abs() < 1e-9 && got.1.abs() < 1e-9, "{r:?}");
        }
    }
}
