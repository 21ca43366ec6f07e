//! Elimination along the chain, the way (3)-(4) do it for two bodies.
//!
//! With the coordinates ordered along the chain from the input (position 0) to the output
//! (position m-1), each coordinate is written `q_j = A_j(s) y / d_j`. The equation of the body
//! furthest from the input is solved for its neighbour, and so on towards the input:
//!
//! ```text
//! A_{m-1} = 1, d_{m-1} = 1, c_k = P_{k,k-1} (must be free of s, provably non-zero)
//! A_{k-1} = -(P_kk A_k + P_{k,k+1} c_{k+1} A_{k+1}),   d_{k-1} = c_k d_k
//! input row:  (P_00 A_0 + P_01 c_1 A_1) y = b_0 d_0 u,   i.e. D(s) y = N u
//! ```
//!
//! Everything is fraction-free polynomial algebra; the only division is the final one by the
//! leading coefficient of D.
//!
//! A damped coupling makes its c_k = c0 + c1 s (stiffness and damping terms) a polynomial in s:
//! the same recursion then gives N(s) = b_0 prod_k c_k(s), one zero -c0 / c1 per damped coupling
//! (negative over the whole box when c0 and c1 provably share their sign, which is checked), and
//! the relative degree drops by one per damped coupling. The elimination steps from a damped
//! coupling towards the input are not reported (q_{k-1} = A_{k-1}(s) y / d_{k-1}(s) is no longer
//! a combination of y's derivatives).

use super::frac::Frac;
use super::linear::{Origin, SPoly, System, trim};
use super::poly::Poly;
use super::structure::atom_interval;
use super::{EliminationStep, ReduceError, located};
use crate::model::{Model, ModelErrors};

/// The result: D(s) y = N(s) u along `path`.
#[derive(Clone, Debug)]
pub(crate) struct Elimination {
    pub d: SPoly,
    /// N(s) = b_0 prod_k c_k(s): free of s unless a coupling on the path is damped.
    pub n: SPoly,
    pub steps: Vec<EliminationStep>,
    /// One linear factor c_k(s) = c0 + c1 s of N per damped coupling between the input and the
    /// output: a zero at -c0 / c1, proven negative over the box.
    pub zeros: Vec<ZeroFactor>,
    /// With the output inside the chain (or on the input body): the factor A_out(s) of N, the
    /// characteristic polynomial of the part of the chain beyond the output with the output
    /// held fixed, its stability proven by Kharitonov's theorem over the box.
    pub beyond: Option<Beyond>,
}

/// The sub-chain beyond the output: its polynomial (coefficients lowest degree first) and where
/// it starts, for messages.
#[derive(Clone, Debug)]
pub(crate) struct Beyond {
    pub poly: SPoly,
    /// The bodies beyond the output, in chain order.
    pub bodies: Vec<String>,
}

/// `x > 0`, false for NaN.
fn positive(x: f64) -> bool {
    x.partial_cmp(&0.0) == Some(std::cmp::Ordering::Greater)
}

/// Whether the real polynomial `c` (lowest degree first, positive leading coefficient) is
/// Hurwitz, by the Routh array: every entry of its first column positive.
fn routh_hurwitz(c: &[f64]) -> bool {
    let d = c.len() - 1;
    if d == 0 {
        return positive(c[0]);
    }
    // Rows of the Routh array from the highest degree down.
    let desc: Vec<f64> = c.iter().rev().copied().collect();
    let mut r0: Vec<f64> = desc.iter().step_by(2).copied().collect();
    let mut r1: Vec<f64> = desc.iter().skip(1).step_by(2).copied().collect();
    if !positive(r0[0]) {
        return false;
    }
    for _ in 0..d {
        if !positive(r1.first().copied().unwrap_or(0.0)) {
            return false;
        }
        let next: Vec<f64> = (0..r0.len().saturating_sub(1))
            .map(|j| {
                let b = r1.get(j + 1).copied().unwrap_or(0.0);
                (r1[0] * r0[j + 1] - r0[0] * b) / r1[0]
            })
            .collect();
        r0 = std::mem::replace(&mut r1, next);
        if r1.is_empty() {
            return true;
        }
    }
    true
}

/// Kharitonov's theorem: the interval polynomial with coefficients `iv` (lowest degree first,
/// leading interval positive) is Hurwitz for every coefficient choice iff its four Kharitonov
/// polynomials are. `false` when a lower bound is not positive or a test fails.
pub(crate) fn kharitonov(iv: &[(f64, f64)]) -> bool {
    if iv.iter().any(|(lo, _)| !positive(*lo)) {
        return false;
    }
    if iv.len() <= 3 {
        // Degree 2 or less: positive coefficients suffice.
        return true;
    }
    // Patterns over i mod 4: (lo, lo, hi, hi), (hi, hi, lo, lo), (lo, hi, hi, lo), (hi, lo, lo, hi).
    let patterns: [[bool; 4]; 4] = [
        [false, false, true, true],
        [true, true, false, false],
        [false, true, true, false],
        [true, false, false, true],
    ];
    patterns.iter().all(|pat| {
        let c: Vec<f64> = iv
            .iter()
            .enumerate()
            .map(|(i, (lo, hi))| if pat[i % 4] { *hi } else { *lo })
            .collect();
        routh_hurwitz(&c)
    })
}

/// A damped coupling's factor c0 + c1 s of the transfer function's numerator.
#[derive(Clone, Debug)]
pub(crate) struct ZeroFactor {
    pub origin: Origin,
    pub c0: Poly,
    pub c1: Poly,
}

fn sp_mul(a: &SPoly, b: &SPoly) -> Result<SPoly, ReduceError> {
    if a.is_empty() || b.is_empty() {
        return Ok(Vec::new());
    }
    let mut out = Vec::with_capacity(a.len() + b.len() - 1);
    for k in 0..a.len() + b.len() - 1 {
        // The coefficient of s^k: every a_i b_(k-i).
        let pairs: Vec<(&Poly, &Poly)> = (k.saturating_sub(b.len() - 1)..=k.min(a.len() - 1))
            .map(|i| (&a[i], &b[k - i]))
            .filter(|(x, y)| !x.is_zero() && !y.is_zero())
            .collect();
        out.push(Poly::sum_of_products(&pairs)?);
    }
    trim(&mut out);
    Ok(out)
}

fn sp_add(a: &SPoly, b: &SPoly) -> Result<SPoly, ReduceError> {
    let mut out = vec![Poly::zero(); a.len().max(b.len())];
    for (i, x) in a.iter().enumerate() {
        out[i].add_assign(x)?;
    }
    for (i, y) in b.iter().enumerate() {
        out[i].add_assign(y)?;
    }
    trim(&mut out);
    Ok(out)
}

fn sp_scale(a: &SPoly, p: &Poly) -> Result<SPoly, ReduceError> {
    let mut out = a.iter().map(|x| x.mul(p)).collect::<Result<SPoly, _>>()?;
    trim(&mut out);
    Ok(out)
}

fn sp_neg(a: &SPoly) -> Result<SPoly, ReduceError> {
    a.iter().map(Poly::neg).collect()
}

/// Eliminates every coordinate but the output.
pub(crate) fn eliminate(model: &Model, sys: &System) -> Result<Elimination, ModelErrors> {
    let n = sys.coords.len();
    let at = |o: &Origin, msg: String| located(model, o.loc, &o.key, msg);
    let nz = |i: usize, k: usize| !sys.rows[i].p[k].is_empty();
    for i in 0..n {
        if !nz(i, i) {
            return Err(at(
                &sys.row_origin[i],
                format!(
                    "{} has no term in its own coordinate `{}`; each equation must be the equation of motion of its coordinate",
                    sys.row_origin[i].label, sys.coords[i]
                ),
            ));
        }
    }
    let inputs: Vec<usize> = (0..n).filter(|i| !sys.rows[*i].b.is_zero()).collect();
    let input = match inputs.as_slice() {
        [i] => *i,
        [] => {
            return Err(at(
                &sys.row_origin[sys.output],
                format!("the input `{}` appears in no equation", sys.input_symbol),
            ));
        }
        [_, second, ..] => {
            return Err(at(
                &sys.row_origin[*second],
                format!(
                    "the input `{}` acts on more than one coordinate ({}); the normal form needs it to act on one end of the chain",
                    sys.input_symbol,
                    inputs
                        .iter()
                        .map(|i| sys.coords[*i].as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            ));
        }
    };
    let neighbours = |i: usize| -> Vec<usize> {
        (0..n)
            .filter(|k| *k != i && (nz(i, *k) || nz(*k, i)))
            .collect()
    };
    // Reachability.
    let mut seen = vec![false; n];
    let mut stack = vec![input];
    seen[input] = true;
    while let Some(i) = stack.pop() {
        for k in neighbours(i) {
            if !seen[k] {
                seen[k] = true;
                stack.push(k);
            }
        }
    }
    let off_path_error = |names: Vec<&str>, o: &Origin, why: &str| {
        at(
            o,
            format!(
                "{why}: {} {} not on the chain that runs from the input `{}` (output `{}`); gearforge reduces chains, with the input at one end and every body on one line, and branching trains are not supported",
                names.join(", "),
                if names.len() == 1 { "is" } else { "are" },
                sys.coords[input],
                sys.coords[sys.output]
            ),
        )
    };
    if !seen[sys.output] {
        return Err(at(
            &sys.row_origin[sys.output],
            format!(
                "the output `{}` is not reachable from the input `{}`: no coupling connects them",
                sys.coords[sys.output], sys.coords[input]
            ),
        ));
    }
    // Walk the chain from the input to its far end (the output may be anywhere on it).
    let mut path = vec![input];
    let mut prev: Option<usize> = None;
    let mut cur = input;
    loop {
        let next: Vec<usize> = neighbours(cur)
            .into_iter()
            .filter(|k| Some(*k) != prev)
            .collect();
        match next.as_slice() {
            [] => break,
            [k] if !path.contains(k) => {
                prev = Some(cur);
                cur = *k;
                path.push(cur);
            }
            [k] => {
                return Err(at(
                    &sys.row_origin[*k],
                    format!(
                        "the couplings around `{}` form a loop; gearforge reduces chains",
                        sys.coords[*k]
                    ),
                ));
            }
            _ => {
                let off: Vec<&str> = next.iter().map(|k| sys.coords[*k].as_str()).collect();
                return Err(off_path_error(
                    off,
                    &sys.row_origin[cur],
                    &format!("`{}` branches", sys.coords[cur]),
                ));
            }
        }
    }
    let off: Vec<&str> = (0..n)
        .filter(|i| !path.contains(i))
        .map(|i| sys.coords[i].as_str())
        .collect();
    if !off.is_empty() {
        return Err(off_path_error(
            off,
            &sys.row_origin[input],
            "the train branches",
        ));
    }
    for (a, &i) in path.iter().enumerate() {
        for (b, &k) in path.iter().enumerate() {
            if a.abs_diff(b) > 1 && nz(i, k) {
                return Err(at(
                    &sys.row_origin[i],
                    format!(
                        "`{}` is coupled to `{}`, which closes a loop; gearforge reduces chains",
                        sys.coords[i], sys.coords[k]
                    ),
                ));
            }
        }
    }

    let m = path.len();
    // The output's position on the chain (every coordinate is on it).
    let out = path.iter().position(|c| *c == sys.output).unwrap_or(m - 1);
    let p = |a: usize, b: usize| &sys.rows[path[a]].p[path[b]];
    let iv = |poly: &Poly| poly.eval_interval(&|a| atom_interval(model, &sys.atoms, a));
    let err = |o: &Origin, e: ReduceError| at(o, e.to_string());
    // c_k = P_{k,k-1}: solving row k for q_{k-1} needs its stiffness term non-zero; a damping
    // term adds a zero, which must be in the left half-plane for every parameter in the box.
    let mut c: Vec<SPoly> = vec![vec![Poly::one()]; m];
    let mut zeros = Vec::new();
    for k in 1..m {
        let origin = sys
            .link_origin
            .get(&(path[k].min(path[k - 1]), path[k].max(path[k - 1])))
            .unwrap_or(&sys.row_origin[path[k]]);
        let ck = p(k, k - 1);
        if ck.len() > 2 {
            return Err(at(
                origin,
                format!(
                    "{} couples `{}` to `{}` through a second derivative; a coupling is a spring and a damper",
                    origin.label,
                    sys.coords[path[k]],
                    sys.coords[path[k - 1]],
                ),
            ));
        }
        if iv(&ck[0]).sign().is_none() {
            return Err(at(
                origin,
                format!(
                    "the coupling term `{}` between `{}` and `{}` is not provably non-zero over the parameter ranges",
                    ck[0].to_expr(&sys.atoms),
                    sys.coords[path[k]],
                    sys.coords[path[k - 1]]
                ),
            ));
        }
        // A damper between the input and the output is a zero of its own; one beyond the output
        // is part of the sub-chain's polynomial A_out.
        if let ([c0, c1], true) = (ck.as_slice(), k <= out) {
            let (s0, s1) = (iv(c0).sign(), iv(c1).sign());
            if s1.is_none() {
                return Err(at(
                    origin,
                    format!(
                        "the damping term `{}` of {} is not provably non-zero over the parameter ranges: the transfer function's zero -k/d, and with it the relative degree, would change inside the box; give the damping a range that excludes 0, or no damping",
                        c1.to_expr(&sys.atoms),
                        origin.label
                    ),
                ));
            }
            if s0 != s1 {
                return Err(at(
                    origin,
                    format!(
                        "{} puts a zero of the transfer function at -({}) / ({}), which is positive: the internal dynamics are unstable (non-minimum phase) and the tracking law would excite them",
                        origin.label,
                        c0.to_expr(&sys.atoms),
                        c1.to_expr(&sys.atoms)
                    ),
                ));
            }
            zeros.push(ZeroFactor {
                origin: origin.clone(),
                c0: c0.clone(),
                c1: c1.clone(),
            });
        }
        c[k] = ck.clone();
    }
    let b0 = &sys.rows[input].b;
    if iv(b0).sign().is_none() {
        return Err(at(
            &sys.row_origin[input],
            format!(
                "the input gain `{}` is not provably non-zero over the parameter ranges",
                b0.to_expr(&sys.atoms)
            ),
        ));
    }
    // A_j and d_j.
    let mut a_of: Vec<SPoly> = vec![Vec::new(); m];
    let mut d_of: Vec<SPoly> = vec![vec![Poly::one()]; m];
    a_of[m - 1] = vec![Poly::one()];
    let mut steps = Vec::new();
    for k in (1..m).rev() {
        let origin = &sys.row_origin[path[k]];
        let go = || -> Result<(SPoly, SPoly), ReduceError> {
            let mut next = sp_mul(p(k, k), &a_of[k])?;
            if k + 1 < m {
                next = sp_add(
                    &next,
                    &sp_mul(&sp_mul(p(k, k + 1), &a_of[k + 1])?, &c[k + 1])?,
                )?;
            }
            Ok((sp_neg(&next)?, sp_mul(&c[k], &d_of[k])?))
        };
        let (a, d) = go().map_err(|e| err(origin, e))?;
        a_of[k - 1] = a;
        d_of[k - 1] = d;
        // With a damped coupling beyond, d_{k-1} depends on s: no step to report.
        let [den] = d_of[k - 1].as_slice() else {
            continue;
        };
        let terms = a_of[k - 1]
            .iter()
            .enumerate()
            .filter(|(_, x)| !x.is_zero())
            .map(|(i, x)| Ok((i, Frac::new(x.clone(), den.clone())?)))
            .collect::<Result<Vec<_>, ReduceError>>()
            .map_err(|e| err(origin, e))?;
        steps.push(EliminationStep {
            coordinate: sys.coords[path[k - 1]].clone(),
            from_equation_of: sys.coords[path[k]].clone(),
            terms,
        });
    }
    let origin = &sys.row_origin[input];
    let go = || -> Result<(SPoly, SPoly), ReduceError> {
        let mut d = sp_mul(p(0, 0), &a_of[0])?;
        if m > 1 {
            d = sp_add(&d, &sp_mul(&sp_mul(p(0, 1), &a_of[1])?, &c[1])?)?;
        }
        Ok((d, sp_scale(&d_of[0], b0)?))
    };
    let (d, mut nn) = go().map_err(|e| err(origin, e))?;
    // The output inside the chain: y = q_out = A_out q_(m-1) / d_out, so
    // N_y = b_0 A_out prod_(k <= out) c_k (d_0 / d_out = prod_(k <= out) c_k).
    let mut beyond = None;
    if out + 1 < m {
        let go = || -> Result<SPoly, ReduceError> {
            let mut num = sp_scale(&a_of[out], b0)?;
            for ck in &c[1..=out] {
                num = sp_mul(&num, ck)?;
            }
            Ok(num)
        };
        nn = go().map_err(|e| err(origin, e))?;
        let mut poly = a_of[out].clone();
        trim(&mut poly);
        let bodies: Vec<String> = path[out + 1..]
            .iter()
            .map(|i| sys.coords[*i].clone())
            .collect();
        // Stability of the zeros of A_out: Kharitonov over the coefficients' intervals.
        let out_origin = &sys.row_origin[sys.output];
        let ivs: Vec<crate::expr::Interval> = poly
            .iter()
            .map(|p| {
                super::structure::subdivided(model, &sys.atoms, &p.atoms(), &|v| p.eval_interval(v))
            })
            .collect();
        let lead_sign = ivs.last().and_then(|l| l.sign());
        let normalised: Option<Vec<(f64, f64)>> = lead_sign.map(|sg| {
            ivs.iter()
                .map(|i| {
                    if sg > 0 {
                        (i.lo(), i.hi())
                    } else {
                        (-i.hi(), -i.lo())
                    }
                })
                .collect()
        });
        if !normalised.as_deref().is_some_and(kharitonov) {
            return Err(at(
                out_origin,
                format!(
                    "with the output `{}` inside the chain, y / u has the zeros of the part beyond it ({}) held at the output, the roots of {}; their stability over the parameter box cannot be proven (Kharitonov's four polynomials on the coefficients' intervals {}), so the internal dynamics may be unstable: track the far end, or narrow the ranges",
                    sys.coords[sys.output],
                    bodies.join(", "),
                    poly.iter()
                        .enumerate()
                        .map(|(k, p)| format!("({})*s^{k}", p.to_expr(&sys.atoms)))
                        .collect::<Vec<_>>()
                        .join(" + "),
                    ivs.iter()
                        .map(|i| format!("[{:.4e}, {:.4e}]", i.lo(), i.hi()))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            ));
        }
        beyond = Some(Beyond { poly, bodies });
        // Steps express coordinates through the far end, not through y: not reported.
        steps.clear();
    }
    if d.len() < 2 {
        return Err(at(
            origin,
            "the reduced equation has no derivative of the output: there is no dynamics to control"
                .into(),
        ));
    }
    let lead = &d[d.len() - 1];
    if iv(lead).sign().is_none() {
        // Name the body whose own highest coefficient is the culprit, if one is.
        let culprit = path
            .iter()
            .find(|i| {
                sys.rows[**i].p[**i]
                    .last()
                    .is_none_or(|l| iv(l).sign().is_none())
            })
            .copied()
            .unwrap_or(input);
        return Err(at(
            &sys.row_origin[culprit],
            format!(
                "the coefficient of the highest derivative, `{}`, is not provably non-zero over the parameter ranges (check the inertia of {})",
                lead.to_expr(&sys.atoms),
                sys.row_origin[culprit].label
            ),
        ));
    }
    Ok(Elimination {
        d,
        n: nn,
        steps,
        zeros,
        beyond,
    })
}

#[cfg(test)]
mod tests {
    use super::{kharitonov, routh_hurwitz};

    #[test]
    fn routh_hurwitz_separates_stable_from_unstable_cubics() {
        // (s + 1)^3 = s^3 + 3 s^2 + 3 s + 1: Hurwitz. s^3 + s^2 + s + 2: a2 a1 = 1 < a0 = 2, not.
        assert!(routh_hurwitz(&[1.0, 3.0, 3.0, 1.0]));
        assert!(!routh_hurwitz(&[2.0, 1.0, 1.0, 1.0]));
        // s^2 + 1 (roots on the imaginary axis) is not Hurwitz; s^4 + 2 s^3 + 3 s^2 + 2 s + 1 =
        // (s^2 + s + 1)^2 is.
        assert!(!routh_hurwitz(&[1.0, 0.0, 1.0]));
        assert!(routh_hurwitz(&[1.0, 2.0, 3.0, 2.0, 1.0]));
    }

    #[test]
    fn kharitonov_proves_a_family_only_when_every_member_is_stable() {
        // (s^2 + s + 1)^2 with +-5 % on every coefficient: its four Kharitonov polynomials are
        // Hurwitz.
        let tight: Vec<(f64, f64)> = [1.0, 2.0, 3.0, 2.0, 1.0]
            .iter()
            .map(|c| (0.95 * c, 1.05 * c))
            .collect();
        assert!(kharitonov(&tight));
        // s^4 + a3 s^3 + a2 s^2 + a1 s + a0 is Hurwitz iff (with positive coefficients)
        // a3 a2 a1 > a1^2 + a3^2 a0: with a3 = 2, a2 = 3, a0 = 1 that is 6 a1 > a1^2 + 4, true
        // at a1 = 2 and false at a1 = 6 (36 < 40). A family reaching a1 = 6 is not proven.
        assert!(!kharitonov(&[
            (1.0, 1.0),
            (2.0, 6.0),
            (3.0, 3.0),
            (2.0, 2.0),
            (1.0, 1.0)
        ]));
        // A lower bound of 0 is never proven.
        assert!(!kharitonov(&[(0.0, 1.0), (1.0, 2.0), (1.0, 1.0)]));
        assert!(kharitonov(&[(0.5, 1.0), (1.0, 2.0), (1.0, 1.0)]));
    }
}
