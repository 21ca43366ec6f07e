//! Train -> Lagrangian -> Euler-Lagrange equations.
//!
//! T = 1/2 sum J_b phi_b'^2, V = 1/2 sum k (r_from phi_from - r_to phi_to)^2 over meshes and
//! 1/2 sum k (phi_from - phi_to)^2 over shafts, D = 1/2 sum b_b phi_b'^2 + 1/2 sum c
//! (phi_from' - phi_to')^2 over damped shafts. A rigid mesh is the holonomic constraint
//! phi_to = phi_from / ratio: each group of rigidly meshed bodies keeps one coordinate and the
//! others' inertia and damping are reflected onto it. The equations are
//! d/dt dL/dq' - dL/dq + dD/dq' = Q with Q = u on the input body.

use super::linear::{Origin, System, roles};
use super::poly::{Atoms, Poly, from_expr};
use super::{ReduceError, ReducedLink, ReducedTrain, located};
use crate::expr::{Expr, Number};
use crate::model::{CouplingKind, Model, ModelErrors, Train};
use std::collections::BTreeMap;

/// The Euler-Lagrange system of a train, and the train with rigid meshes eliminated.
/// The most independent coordinates a train may have: derivation is refused up front beyond
/// it, rather than running for minutes and gigabytes (measured on chains of elastic shafts,
/// `check` as a whole: 9 coordinates 5.8 s and 0.3 GB, 10 41 s and 1.2 GB; derivation alone
/// of 11 took 28 s).
pub const MAX_COORDINATES: usize = 9;

pub(crate) fn from_train(
    model: &Model,
    train: &Train,
) -> Result<(System, ReducedTrain), ModelErrors> {
    let bodies: Vec<&str> = train.bodies.iter().map(|b| b.name.value.as_str()).collect();
    let body_index = |name: &str| bodies.iter().position(|b| *b == name);
    let err = |loc, key: &str, msg: String| located(model, loc, key, msg);

    // Rigid groups: each body maps to (representative body, gain) with phi_b = gain * phi_rep.
    let n = bodies.len();
    let output = body_index(&train.output.value).ok_or_else(|| {
        err(
            train.output.loc,
            "train.output",
            format!("no body `{}`", train.output.value),
        )
    })?;
    let input = body_index(&train.input.value).ok_or_else(|| {
        err(
            train.input.loc,
            "train.input",
            format!("no body `{}`", train.input.value),
        )
    })?;
    let mut rep: Vec<Option<(usize, Expr)>> = vec![None; n];
    let rigid: Vec<(usize, usize, usize, &Expr)> = train
        .couplings
        .iter()
        .enumerate()
        .filter_map(|(ci, c)| match &c.kind {
            CouplingKind::RigidMesh { ratio } => Some((
                ci,
                body_index(&c.from.value)?,
                body_index(&c.to.value)?,
                &ratio.value,
            )),
            _ => None,
        })
        .collect();
    // Representatives are chosen output first, then input, then file order.
    let mut order: Vec<usize> = vec![output, input];
    order.extend((0..n).filter(|b| *b != output && *b != input));
    let mut used_rigid = vec![false; rigid.len()];
    for &start in &order {
        if rep[start].is_some() {
            continue;
        }
        rep[start] = Some((start, Expr::num(Number::one())));
        let mut stack = vec![start];
        while let Some(b) = stack.pop() {
            let Some((_, gain_b)) = rep[b].clone() else {
                continue;
            };
            for (ri, &(ci, from, to, ratio)) in rigid.iter().enumerate() {
                if used_rigid[ri] || (from != b && to != b) {
                    continue;
                }
                used_rigid[ri] = true;
                // phi_to = phi_from / ratio
                let (other, gain) = if from == b {
                    (to, gain_b.div(ratio))
                } else {
                    (from, gain_b.mul(ratio))
                };
                if rep[other].is_some() {
                    let c = &train.couplings[ci];
                    return Err(err(
                        c.loc,
                        &format!("train.couplings[{ci}]"),
                        "this rigid mesh closes a loop of rigid meshes: the bodies are over-constrained".into(),
                    ));
                }
                rep[other] = Some((start, gain));
                stack.push(other);
            }
        }
    }
    let rep: Vec<(usize, Expr)> = rep
        .into_iter()
        .map(|r| r.unwrap_or((0, Expr::num(Number::one()))))
        .collect();
    // Coordinates: representatives in file order.
    let mut coord_of_body: Vec<usize> = vec![0; n];
    let mut coords: Vec<String> = Vec::new();
    let mut coord_body: Vec<usize> = Vec::new();
    for b in 0..n {
        if rep[b].0 == b {
            coord_of_body[b] = coords.len();
            coords.push(bodies[b].to_owned());
            coord_body.push(b);
        }
    }
    for b in 0..n {
        coord_of_body[b] = coord_of_body[rep[b].0];
    }
    if coords.len() > MAX_COORDINATES {
        return Err(err(
            train.bodies[0].name.loc,
            "train.bodies",
            format!(
                "the train has {} independent coordinates (bodies not joined by a rigid mesh); \
                 at most {MAX_COORDINATES} are designed: the normal form's coefficients grow \
                 about 4x a body (9 take about 6 s to check, 10 about 40 s and 1.2 GB); join \
                 bodies that move together with `rigid_mesh` or lump them",
                coords.len()
            ),
        ));
    }

    let mut atoms = Atoms::default();
    for (k, c) in coords.iter().enumerate() {
        atoms.coord(c, k, 0);
    }
    let input_symbol = "u".to_owned();
    let role = roles(model, &coords, &input_symbol);
    let conv_err = |loc, key: &str, e: ReduceError| located(model, loc, key, e.to_string());
    let half = Poly::constant(Number(num_rational::Ratio::new(1, 2)));

    let mut t_energy = Poly::zero();
    let mut v_energy = Poly::zero();
    let mut d_energy = Poly::zero();
    let mut inertia: Vec<Expr> = vec![Expr::num(Number::zero()); coords.len()];
    let mut damping: Vec<Expr> = vec![Expr::num(Number::zero()); coords.len()];
    let angle = |b: usize, atoms: &mut Atoms, order: u32| -> Result<Poly, ReduceError> {
        let k = coord_of_body[b];
        let g = from_expr(&rep[b].1, atoms, &coords, &role)?;
        g.mul(&Poly::atom(atoms.coord(&coords[k], k, order)))
    };
    for (bi, body) in train.bodies.iter().enumerate() {
        let key = format!("train.bodies[{bi}]");
        let k = coord_of_body[bi];
        let g2 = rep[bi].1.pow(&Expr::num(Number::int(2)));
        inertia[k] = add_expr(&inertia[k], &body.inertia.value.mul(&g2));
        let go = |atoms: &mut Atoms| -> Result<(Poly, Poly), ReduceError> {
            let j = from_expr(&body.inertia.value, atoms, &coords, &role)?;
            let w = angle(bi, atoms, 1)?;
            let t = half.mul(&j)?.mul(&w.mul(&w)?)?;
            let d = match &body.damping {
                Some(b) => half
                    .mul(&from_expr(&b.value, atoms, &coords, &role)?)?
                    .mul(&w.mul(&w)?)?,
                None => Poly::zero(),
            };
            Ok((t, d))
        };
        let (t, d) = go(&mut atoms).map_err(|e| conv_err(body.loc, &key, e))?;
        if let Some(b) = &body.damping {
            damping[k] = add_expr(&damping[k], &b.value.mul(&g2));
        }
        t_energy
            .add_assign(&t)
            .map_err(|e| conv_err(body.loc, &key, e))?;
        d_energy
            .add_assign(&d)
            .map_err(|e| conv_err(body.loc, &key, e))?;
    }
    let mut links = Vec::new();
    let mut link_origin = BTreeMap::new();
    for (ci, c) in train.couplings.iter().enumerate() {
        let key = format!("train.couplings[{ci}]");
        let (Some(f), Some(t)) = (body_index(&c.from.value), body_index(&c.to.value)) else {
            return Err(err(
                c.loc,
                &key,
                "the coupling names a body that does not exist".into(),
            ));
        };
        let (kf, kt) = (coord_of_body[f], coord_of_body[t]);
        let (stiff, damp, rf, rt) = match &c.kind {
            CouplingKind::RigidMesh { .. } => continue,
            CouplingKind::Mesh { radii, stiffness } => (
                &stiffness.value,
                None,
                radii[0].value.clone(),
                radii[1].value.clone(),
            ),
            // V = 1/2 k (phi_from / i - phi_to)^2: a mesh of radii [1 / i, 1].
            CouplingKind::Shaft {
                ratio,
                stiffness,
                damping,
            } => (
                &stiffness.value,
                damping.as_ref().map(|d| &d.value),
                ratio.as_ref().map_or_else(
                    || Expr::num(Number::one()),
                    |i| Expr::num(Number::one()).div(&i.value),
                ),
                Expr::num(Number::one()),
            ),
        };
        if kf == kt {
            return Err(err(
                c.loc,
                &key,
                format!(
                    "this {} joins bodies that are already rigidly geared together: an elastic coupling inside a rigid group is not a chain",
                    c.kind.keyword()
                ),
            ));
        }
        let go = |atoms: &mut Atoms| -> Result<(Poly, Poly), ReduceError> {
            let k = from_expr(stiff, atoms, &coords, &role)?;
            let rfp = from_expr(&rf, atoms, &coords, &role)?;
            let rtp = from_expr(&rt, atoms, &coords, &role)?;
            let rel = rfp
                .mul(&angle(f, atoms, 0)?)?
                .sub(&rtp.mul(&angle(t, atoms, 0)?)?)?;
            let v = half.mul(&k)?.mul(&rel.mul(&rel)?)?;
            let d = match damp {
                Some(b) => {
                    let relv = rfp
                        .mul(&angle(f, atoms, 1)?)?
                        .sub(&rtp.mul(&angle(t, atoms, 1)?)?)?;
                    half.mul(&from_expr(b, atoms, &coords, &role)?)?
                        .mul(&relv.mul(&relv)?)?
                }
                None => Poly::zero(),
            };
            Ok((v, d))
        };
        let (v, d) = go(&mut atoms).map_err(|e| conv_err(c.loc, &key, e))?;
        v_energy
            .add_assign(&v)
            .map_err(|e| conv_err(c.loc, &key, e))?;
        d_energy
            .add_assign(&d)
            .map_err(|e| conv_err(c.loc, &key, e))?;
        link_origin.insert(
            (kf.min(kt), kf.max(kt)),
            Origin {
                loc: c.loc,
                key: key.clone(),
                label: format!(
                    "coupling {ci} ({} {} -> {})",
                    c.kind.keyword(),
                    c.from.value,
                    c.to.value
                ),
            },
        );
        links.push(ReducedLink {
            coupling: ci,
            a: kf,
            b: kt,
            ga: rf.mul(&rep[f].1),
            gb: rt.mul(&rep[t].1),
            stiffness: stiff.clone(),
            damping: damp.cloned().unwrap_or_else(|| Expr::num(Number::zero())),
        });
    }

    // Generalised force: u on the input body, u * gain on its coordinate.
    let kin = coord_of_body[input];
    let u = atoms.intern(&input_symbol, super::poly::AtomKind::Input);
    let input_gain = rep[input].1.clone();
    let q_force = from_expr(&input_gain, &mut atoms, &coords, &role)
        .and_then(|g| g.mul(&Poly::atom(u)))
        .map_err(|e| conv_err(train.input.loc, "train.input", e))?;

    let mut sys = System {
        atoms,
        coords: coords.clone(),
        rows: Vec::new(),
        output: coord_of_body[output],
        input_symbol: input_symbol.clone(),
        row_origin: Vec::new(),
        link_origin,
    };
    for k in 0..coords.len() {
        let b = coord_body[k];
        let body = &train.bodies[b];
        let key = format!("train.bodies[{b}]");
        let go = |sys: &mut System| -> Result<super::linear::Row, ReduceError> {
            let q = sys.atoms.coord(&coords[k], k, 0);
            let qd = sys.atoms.coord(&coords[k], k, 1);
            let dt_dqd = t_energy
                .diff(qd)?
                .time_derivative(&mut sys.atoms, &coords)?;
            let mut e = dt_dqd
                .sub(&t_energy.diff(q)?)?
                .add(&v_energy.diff(q)?)?
                .add(&d_energy.diff(qd)?)?;
            if k == kin {
                e.sub_assign(&q_force)?;
            }
            sys.row_from(&e)
        };
        let row = go(&mut sys).map_err(|e| conv_err(body.loc, &key, e))?;
        sys.rows.push(row);
        sys.row_origin.push(Origin {
            loc: body.loc,
            key,
            label: format!("body `{}`", coords[k]),
        });
    }
    let reduced = ReducedTrain {
        coordinates: coords.clone(),
        inertia,
        damping,
        links,
        input: kin,
        input_gain,
        output: coord_of_body[output],
        body_map: (0..n)
            .map(|b| (bodies[b].to_owned(), coord_of_body[b], rep[b].1.clone()))
            .collect(),
    };
    Ok((sys, reduced))
}

fn add_expr(acc: &Expr, e: &Expr) -> Expr {
    match acc.node(acc.root()) {
        crate::expr::Math::Num(n) if n.is_zero() => e.clone(),
        _ => acc.add(e),
    }
}
