#!/usr/bin/env python3
"""Whole-process `gearforge derive --format json` against SymPy doing the same derivation.

SymPy side (in-process, import excluded): the Lagrangian of the chain, the Euler-Lagrange
equations, their Laplace transform at rest, the elimination of every coordinate but the output
(Cramer's rule on the s-domain system), the normal form's coefficients theta_f = -d_k / d_n and
theta_g = n_0 / d_n, each `factor`ed. gearforge side: the release binary as a new process per
run, on the same trains (models/two_wheel.yaml, models/three_body.yaml).

    cargo build --release && python3 benches/derive_vs_sympy.py [runs]

Prints the median and the spread of each side and their ratio.
"""

import statistics
import subprocess
import sys
import time
from pathlib import Path

import sympy as sp

ROOT = Path(__file__).resolve().parent.parent
BINARY = ROOT / "target" / "release" / "gearforge"


def derive_two_wheel():
    """The paper's train: two wheels in mesh, the mesh stiffness c cos(delta)^2."""
    t = sp.symbols("t")
    J1, J2, r1, r2, b1, b2, c, delta = sp.symbols("J1 J2 r1 r2 b1 b2 c delta", positive=True)
    u = sp.Function("u")(t)
    q = [sp.Function("phi1")(t), sp.Function("phi2")(t)]
    k = c * sp.cos(delta) ** 2
    T = (J1 * q[0].diff(t) ** 2 + J2 * q[1].diff(t) ** 2) / 2
    V = k * (r1 * q[0] - r2 * q[1]) ** 2 / 2
    R = (b1 * q[0].diff(t) ** 2 + b2 * q[1].diff(t) ** 2) / 2
    forces = [u, 0]
    return normal_form(t, q, T - V, R, forces, output=1)


def derive_three_body():
    """Motor, mesh, wheel, elastic shaft, load."""
    t = sp.symbols("t")
    Jm, Jw, Jl, rm, rw, km, bm, bw, bl, ks = sp.symbols(
        "J_m J_w J_l r_m r_w k_m b_m b_w b_l k_s", positive=True
    )
    u = sp.Function("u")(t)
    q = [sp.Function(n)(t) for n in ("motor", "wheel", "load")]
    d = [x.diff(t) for x in q]
    T = (Jm * d[0] ** 2 + Jw * d[1] ** 2 + Jl * d[2] ** 2) / 2
    V = (km * (rm * q[0] - rw * q[1]) ** 2 + ks * (q[1] - q[2]) ** 2) / 2
    R = (bm * d[0] ** 2 + bw * d[1] ** 2 + bl * d[2] ** 2) / 2
    return normal_form(t, q, T - V, R, [u, 0, 0], output=2)


def normal_form(t, q, L, R, forces, output):
    """Euler-Lagrange with Rayleigh dissipation, then y = N(s)/D(s) u and the normal form."""
    s = sp.symbols("s")
    n = len(q)
    eqs = []
    for i, qi in enumerate(q):
        qd = qi.diff(t)
        e = sp.diff(L, qd).diff(t) - sp.diff(L, qi) + sp.diff(R, qd) - forces[i]
        eqs.append(sp.expand(e))
    # Laplace transform at rest: d^k/dt^k q_j -> s^k Q_j.
    Q = sp.symbols(f"Q0:{n}")
    U = sp.symbols("U")
    subs = {}
    for j, qj in enumerate(q):
        subs[qj.diff(t, 2)] = s**2 * Q[j]
        subs[qj.diff(t)] = s * Q[j]
    for j, qj in enumerate(q):
        subs[qj] = Q[j]
    laplace = []
    for e in eqs:
        e = e.subs(subs)
        e = e.subs(forces[0], U)
        laplace.append(sp.expand(e))
    A = sp.Matrix([[sp.expand(e).coeff(Q[j]) for j in range(n)] for e in laplace])
    b = sp.Matrix([-sp.expand(e).subs({x: 0 for x in Q}).coeff(U) for e in laplace])
    # Cramer's rule for the output: y/u = det(A_out) / det(A).
    den = sp.Poly(sp.expand(A.det()), s)
    A_out = A.copy()
    A_out[:, output] = b
    num = sp.Poly(sp.expand(A_out.det()), s)
    dc = den.all_coeffs()[::-1]
    nc = num.all_coeffs()[::-1]
    lead = dc[-1]
    theta_f = [sp.factor(-c / lead) for c in dc[:-1]]
    theta_g = sp.factor(nc[0] / lead)
    return theta_f, theta_g


def timed(f, runs):
    out = []
    for _ in range(runs):
        start = time.perf_counter()
        f()
        out.append(time.perf_counter() - start)
    return out


def process(model, runs):
    cmd = [str(BINARY), "derive", str(ROOT / "models" / model), "--format", "json"]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return timed(lambda: subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL), runs)


def main():
    runs = int(sys.argv[1]) if len(sys.argv) > 1 else 21
    print(f"{'train':<26} {'gearforge (process)':>22} {'SymPy (in-process)':>22} {'ratio':>7}")
    for name, model, f in [
        ("two bodies (two_wheel)", "two_wheel.yaml", derive_two_wheel),
        ("three bodies (three_body)", "three_body.yaml", derive_three_body),
    ]:
        tf, tg = f()
        assert len(tf) == (4 if model == "two_wheel.yaml" else 6), tf
        g = process(model, runs)
        sym = timed(f, max(5, runs // 3))
        gm, sm = statistics.median(g), statistics.median(sym)
        print(
            f"{name:<26} {gm * 1e3:9.2f} ms ({min(g) * 1e3:.2f}-{max(g) * 1e3:.2f})"
            f" {sm * 1e3:9.1f} ms ({min(sym) * 1e3:.0f}-{max(sym) * 1e3:.0f}) {sm / gm:6.1f}x"
        )


if __name__ == "__main__":
    main()
