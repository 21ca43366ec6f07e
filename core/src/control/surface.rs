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

/// The roots (re, im) of the monic polynomial with lower coefficients `a` (a1 first), sorted.
///
/// Roots at zero are split off exactly first; the rest are the eigenvalues of the companion
/// matrix ([`eigenvalues`]), or, where that iteration does not converge, Aberth's iteration on
/// the polynomial. Never loops without bound.
///
/// ```
/// use gearforge_core::control::roots;
/// assert_eq!(roots(&[0.0, 0.0, 0.0]), vec![(0.0, 0.0); 3]); // lambda^3
/// ```
pub fn roots(a: &[f64]) -> Vec<(f64, f64)> {
    let zeros = a.iter().take_while(|c| **c == 0.0).count();
    let rest = &a[zeros..];
    let m = rest.len();
    let mut r = vec![(0.0, 0.0); zeros];
    if m > 0 {
        // Companion matrix.
        let mut c = DMatrix::<f64>::zeros(m, m);
        for i in 1..m {
            c[(i, i - 1)] = 1.0;
        }
        for (i, ai) in rest.iter().enumerate() {
            c[(i, m - 1)] = -ai;
        }
        r.extend(eigenvalues(c).unwrap_or_else(|| aberth(rest)));
    }
    r.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.total_cmp(&y.1)));
    r
}

/// The eigenvalues (re, im) of a square matrix by the real Schur form, with a bounded number of
/// QR sweeps: `None` when the matrix is not finite or the iteration does not converge.
pub fn eigenvalues(m: DMatrix<f64>) -> Option<Vec<(f64, f64)>> {
    if m.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let sweeps = 200 * m.nrows().max(1);
    let schur = nalgebra::linalg::Schur::try_new(m, f64::EPSILON, sweeps)?;
    let ev = schur.complex_eigenvalues();
    let ev: Vec<(f64, f64)> = ev.iter().map(|z| (z.re, z.im)).collect();
    ev.iter()
        .all(|(re, im)| re.is_finite() && im.is_finite())
        .then_some(ev)
}

/// Aberth-Ehrlich simultaneous iteration for the roots of the monic polynomial with lower
/// coefficients `a`: the fallback of [`roots`] (cubic convergence from the usual circle start).
fn aberth(a: &[f64]) -> Vec<(f64, f64)> {
    use nalgebra::Complex;
    let m = a.len();
    // p(z) = z^m + a[m-1] z^(m-1) + ... + a[0], and p'.
    let eval = |z: Complex<f64>| {
        let (mut p, mut dp) = (Complex::new(1.0, 0.0), Complex::new(0.0, 0.0));
        for c in a.iter().rev() {
            dp = dp * z + p;
            p = p * z + c;
        }
        (p, dp)
    };
    // Start on a circle of the Cauchy bound's radius, off the real axis.
    let radius = 1.0 + a.iter().fold(0.0f64, |r, c| r.max(c.abs()));
    let mut z: Vec<Complex<f64>> = (0..m)
        .map(|k| Complex::from_polar(radius, (k as f64 + 0.25) * std::f64::consts::TAU / m as f64))
        .collect();
    for _ in 0..500 {
        let mut moved = 0.0f64;
        for k in 0..m {
            let (p, dp) = eval(z[k]);
            if p.norm() == 0.0 {
                continue;
            }
            let ratio = p / dp;
            let repulsion: Complex<f64> = (0..m)
                .filter(|&j| j != k && z[j] != z[k])
                .map(|j| Complex::new(1.0, 0.0) / (z[k] - z[j]))
                .sum();
            let step = ratio / (Complex::new(1.0, 0.0) - ratio * repulsion);
            if step.is_finite() {
                z[k] -= step;
                moved = moved.max(step.norm() / z[k].norm().max(1.0));
            }
        }
        if moved < 1e-15 {
            break;
        }
    }
    z.iter().map(|z| (z.re, z.im)).collect()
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

    #[test]
    fn nilpotent_and_repeated_roots_terminate() {
        // lambda^3 (a nilpotent companion matrix, on which an unbounded QR iteration never
        // converged), lambda (lambda + 1)^2 and (lambda^2 + 4)^2.
        assert_eq!(roots(&[0.0, 0.0, 0.0]), vec![(0.0, 0.0); 3]);
        let r = roots(&[0.0, 1.0, 2.0]);
        assert_eq!(r[2], (0.0, 0.0), "{r:?}");
        assert!(
            r[..2]
                .iter()
                .all(|z| (z.0 + 1.0).abs() < 1e-6 && z.1.abs() < 1e-6),
            "{r:?}"
        );
        let r = roots(&[16.0, 0.0, 8.0, 0.0]);
        assert!(
            r.iter()
                .all(|z| z.0.abs() < 1e-6 && (z.1.abs() - 2.0).abs() < 1e-6),
            "{r:?}"
        );
    }

    #[test]
    fn aberth_agrees_with_the_companion_matrix() {
        for a in [
            &[24.0, 50.0, 35.0, 10.0][..],
            &[1.0, 0.0, 1.0],
            &[6.0, 11.0, 6.0],
        ] {
            let mut z = aberth(a);
            z.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.total_cmp(&y.1)));
            for (p, q) in z.iter().zip(roots(a)) {
                assert!(
                    (p.0 - q.0).abs() < 1e-9 && (p.1 - q.1).abs() < 1e-9,
                    "{a:?}: {z:?}"
                );
            }
        }
    }

    #[test]
    fn non_finite_matrices_have_no_eigenvalues() {
        let m = DMatrix::from_row_slice(2, 2, &[1.0, f64::NAN, 0.0, 1.0]);
        assert!(eigenvalues(m).is_none());
    }
}
