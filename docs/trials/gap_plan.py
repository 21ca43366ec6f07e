#!/usr/bin/env python3
"""A trial of a law that plans the backlash gap, on two_wheel_encoder's physical train.

This is a test harness outside gearforge (docs/method.md 3.6, "The rattle's forecast"): the
train with its 1e-4 m mesh gap and Coulomb friction on the motor, the scenarios' own references
(the sine and the smooth step of degree 9), a 2^17 load encoder, and at every point of the
stiffness box:

- the flank plan: the motor is placed at w + sigma g + F k_c in the load's coordinates, F =
  J2 w'' + b2 w' the load's torque, sigma the sign of F 5 ms ahead (0 while the reference rests),
  a change of flank a quintic move of sigma over 10 ms, and a collocated motor loop (150 rad/s,
  with the feedforward of J1, b1, F and the Coulomb torque) follows it;
- the motor's state from: the simulator (`exact`), a 2^17 motor encoder (`encoder`, a Kalman
  filter of the motor alone with the planned mesh torque as its input), or the load's reading
  alone (`load`: the momentum coordinate X = J1 th1 + (J2/n) th2, which no mesh torque drives,
  integrated from u and corrected where the plan presses a flank, with the Coulomb torque's
  magnitude as a state; th1 = (X - J2 y / n) / J1);
- optionally (`--catch`) a rest catch by measured knocks: with the reference at rest, the free
  load's Kalman filter predicts where it stops (y + v J2 / b2); where that is more than 3
  counts from w, the motor's flank approaches the load at a constant relative velocity that
  changes the load's velocity by the amount that stops it at w (the knock gives 1.36 times the
  approach velocity on this train), then retreats to the gap's middle, and the filter watches
  again.

    python3 docs/trials/gap_plan.py --motor load
    python3 docs/trials/gap_plan.py --motor encoder --catch

prints max |e| after the settling time (1.5 s of the 3 s step, 2.5 s of the 5 s sine) in
encoder counts at nominal and at the four corners. Needs numpy and scipy.
"""
import argparse
import math
from multiprocessing import Pool

import numpy as np
import scipy.linalg as sl

# two_wheel_encoder.yaml
J1, J2, R1, R2, B1, B2 = 2.5e-3, 1.2e-2, 0.02, 0.05, 1e-3, 5e-3
N = R2 / R1                      # ratio
GAP = 1e-4                       # half the lost motion along the line of action, m
G = GAP / R2                     # half gap at the load, rad
Q = 2 * math.pi / 131072         # encoder count, rad
TAU_FREE = J2 / B2               # the free load's time constant, s
POINTS = [(1e6, 0.35), (6e5, 0.3), (6e5, 0.4), (1.4e6, 0.3), (1.4e6, 0.4)]   # c, delta
TS, H = 1e-4, 1e-5               # sample time, integration step


def mesh_stiffness(c, delta):
    """The mesh's stiffness at the load, N m/rad."""
    return c * math.cos(delta) ** 2 * R2 * R2


K_SOFT, K_STIFF = mesh_stiffness(6e5, 0.4), mesh_stiffness(1.4e6, 0.3)
COMPLIANCE_MID = (1 / K_SOFT + 1 / K_STIFF) / 2      # the box's middle compliance
COMPLIANCE_SPAN = (1 / K_SOFT - 1 / K_STIFF) / 2


def quintic(s):
    """10 s^3 - 15 s^4 + 6 s^5 and its first two derivatives, clamped to [0, 1]."""
    if s <= 0:
        return 0.0, 0.0, 0.0
    if s >= 1:
        return 1.0, 0.0, 0.0
    return (10 * s**3 - 15 * s**4 + 6 * s**5, 30 * s**2 - 60 * s**3 + 30 * s**4,
            60 * s - 180 * s**2 + 120 * s**3)


def smooth_step(s, order=4):
    """The scenarios' smooth step of degree 2 order + 1 and its first two derivatives."""
    if s <= 0:
        return 0.0, 0.0, 0.0
    if s >= 1:
        return 1.0, 0.0, 0.0
    co = {order + 1 + k: (-1) ** k * math.comb(order + k, k) * math.comb(2 * order + 1, order - k)
          for k in range(order + 1)}
    return (sum(c * s**j for j, c in co.items()), sum(c * j * s ** (j - 1) for j, c in co.items()),
            sum(c * j * (j - 1) * s ** (j - 2) for j, c in co.items()))


def reference(t, kind):
    if kind == 'step':   # smooth_step: amplitude 1, start 0.1, rise 0.5
        p, dp, ddp = smooth_step((t - 0.1) / 0.5)
        return p, dp / 0.5, ddp / 0.25
    return math.sin(2 * t), 2 * math.cos(2 * t), -4 * math.sin(2 * t)


def at_rest(t, kind):
    return all(abs(v) < 1e-12 for v in reference(t, kind)[1:] + reference(t + 0.05, kind)[1:])


def plant_step(x, u, k, coulomb, h):
    th1, v1, th2, v2 = x
    d = R1 * th1 - R2 * th2
    dz = d - GAP if d > GAP else (d + GAP if d < -GAP else 0.0)
    force = k / (R2 * R2) * dz
    a1 = (u - R1 * force - B1 * v1 - coulomb * math.tanh(v1 / 1e-4)) / J1
    a2 = (R2 * force - B2 * v2) / J2
    return [th1 + h * v1 + 0.5 * h * h * a1, v1 + h * a1, th2 + h * v2 + 0.5 * h * h * a2, v2 + h * a2]


def motor_filter(process=1e2):
    """The motor encoder's Kalman filter: th1, w1 and a disturbance torque, zero-order hold."""
    a = np.array([[0, 1, 0], [0, -B1 / J1, 1 / J1], [0, 0, 0]])
    b = np.array([0, 1 / J1, 0])
    m = sl.expm(np.block([[a, b[:, None]], [np.zeros((1, 4))]]) * TS)
    ad, bd = m[:3, :3], m[:3, 3]
    c = np.array([[1, 0, 0]])
    r = Q * Q / 12
    p = sl.solve_discrete_are(ad.T, c.T, np.diag([0, 0, process]) * TS, np.array([[r]]))
    return ad, bd, (p @ c.T / (c @ p @ c.T + r)).flatten()


def run(kind, c, delta, motor='load', catch=False, coulomb=5e-3, coulomb_model=5e-3,
        crossing=0.01, loop=150.0, correction=10.0, f_min=0.005, watch=0.2, band=3.0,
        kappa=1.36, standoff=2.0, overrun=1.5, reposition=0.03, v_min=1e-4, v_max=2e-3):
    duration, settle = (3.0, 1.5) if kind == 'step' else (5.0, 2.5)
    k = mesh_stiffness(c, delta)
    jt = J1 * N + J2 / N
    r0 = (jt * Q) ** 2 / 12
    x = [0.0] * 4
    big_x, dbig_x, c_hat = 0.0, 0.0, 0.0         # momentum coordinate, its rate, Coulomb error
    load_f, load_p = np.zeros(2), np.diag([Q * Q, (5e-4) ** 2])
    a_free = math.exp(-B2 / J2 * TS)
    free = np.array([[1, J2 / B2 * (1 - a_free)], [0, a_free]])
    if motor == 'encoder':
        ad, bd, lm = motor_filter()
        mz = np.zeros(3)
    sig, s_from, s_to, t0 = 0.0, 0.0, 0.0, -1.0
    firm, offset, f_abs, dth1r, f_plan = False, 0.0, 0.0, 0.0, 0.0
    phase, since, knock, knocks = 'move', 0.0, None, 0
    errors = []
    for step in range(int(round(duration / TS))):
        t = step * TS
        y = round(x[2] / Q) * Q
        if firm:   # the load moves with the motor: its velocity from X
            v2 = dbig_x / jt
            load_f, load_p = np.array([y, v2]), np.diag([Q * Q, (5e-4) ** 2])
        else:      # the free load's Kalman filter
            gain = load_p[:, 0] / (load_p[0, 0] + Q * Q / 12)
            load_f = load_f + gain * (y - load_f[0])
            load_p = load_p - np.outer(gain, load_p[0, :])
            v2 = load_f[1]
        if firm:   # X where the plan presses a flank, weighted by the deflection's uncertainty
            ex = jt * y + J1 * N * offset - big_x
            w = r0 / (r0 + (J1 * N * f_abs * COMPLIANCE_SPAN) ** 2)
            sgn = math.copysign(1.0, dth1r) if abs(dth1r) > 1e-6 else 0.0
            big_x += w * 3 * correction * TS * ex
            dbig_x += w * 3 * correction ** 2 * TS * ex
            c_hat -= w * correction ** 3 * TS * ex * sgn
        if motor == 'exact':
            m0, m1 = x[0], x[1]
        elif motor == 'encoder':
            mz = mz + lm * (round(x[0] / Q) * Q - mz[0])
            m0, m1 = mz[0], mz[1]
        else:
            m0, m1 = (big_x - J2 * y / N) / J1, (dbig_x - J2 * v2 / N) / J1
        w_now = reference(t, kind)[0]
        in_crossing = t0 >= 0 and t < t0 + crossing
        if not (catch and at_rest(t, kind)):
            phase, knock = 'move', None
        elif phase == 'move' and not in_crossing and sig == 0.0:
            phase, since = 'watch', t
        elif phase == 'knock' and t >= knock['end']:
            phase, since, knock = 'watch', t, None
            load_p = np.diag([load_p[0, 0], (5e-4) ** 2])
        if phase == 'watch' and t >= since + watch:
            stop = load_f[0] + load_f[1] * TAU_FREE
            if abs(stop - w_now) > band * Q:
                dv = (w_now - stop) / TAU_FREE
                v_rel = min(max(abs(dv) / kappa, v_min), v_max)
                t1 = t + reposition
                t2 = t1 + (standoff + overrun) * Q / v_rel
                knock = dict(t=t, y0=load_f[0], v0=load_f[1], side=math.copysign(1.0, dv),
                             v_rel=v_rel, t1=t1, t2=t2, end=t2 + reposition + 0.01, d0=sig * G)
                phase, knocks = 'knock', knocks + 1
            else:
                since = t
        if phase == 'knock':
            tt = t - knock['t']
            decay = math.exp(-tt / TAU_FREE)
            yp, vp = knock['y0'] + knock['v0'] * TAU_FREE * (1 - decay), knock['v0'] * decay
            d_stand = knock['side'] * (G - standoff * Q)
            if t < knock['t1']:
                p, dp, ddp = quintic(tt / reposition)
                span = d_stand - knock['d0']
                d, dd, ddd = knock['d0'] + span * p, span * dp / reposition, span * ddp / reposition**2
            elif t < knock['t2']:
                d, dd, ddd = d_stand + knock['side'] * knock['v_rel'] * (t - knock['t1']), knock['side'] * knock['v_rel'], 0.0
            else:
                d_end = d_stand + knock['side'] * knock['v_rel'] * (knock['t2'] - knock['t1'])
                p, dp, ddp = quintic((t - knock['t2']) / reposition)
                d, dd, ddd = d_end * (1 - p), -d_end * dp / reposition, -d_end * ddp / reposition**2
            thm, dthm, ddthm = yp + d, vp + dd, -vp / TAU_FREE + ddd
            f_plan, sig, s_from, s_to, t0, firm = 0.0, 0.0, 0.0, 0.0, -1.0, False
        else:
            w, dw, ddw = reference(t, kind)
            f_plan = J2 * ddw + B2 * dw
            wa, dwa, ddwa = reference(t + crossing / 2, kind)
            f_ahead = J2 * ddwa + B2 * dwa
            want = 1.0 if f_ahead > 1e-12 else (-1.0 if f_ahead < -1e-12 else 0.0)
            if want != s_to and (t0 < 0 or t >= t0 + crossing):
                s_from, s_to, t0 = sig, want, t
            if t0 >= 0:
                p, dp, ddp = quintic((t - t0) / crossing)
                span = s_to - s_from
                sig, dsig, ddsig = s_from + span * p, span * dp / crossing, span * ddp / crossing**2
                if t >= t0 + crossing:
                    sig = s_to
            else:
                sig, dsig, ddsig = s_to, 0.0, 0.0
            in_crossing = t0 >= 0 and t < t0 + crossing
            firm = (not in_crossing) and f_plan * sig > 0 and abs(f_plan) > f_min
            offset, f_abs = sig * G + f_plan * COMPLIANCE_MID, abs(f_plan)
            thm = w + offset
            dthm, ddthm = dw + dsig * G, ddw + ddsig * G
        th1r, dth1r, ddth1r = N * thm, N * dthm, N * ddthm
        fc = coulomb_model * math.copysign(1.0, dth1r) if abs(dth1r) > 1e-6 else 0.0
        u = (J1 * ddth1r + B1 * dth1r + f_plan / N + fc
             + J1 * (2 * loop * (dth1r - m1) + loop * loop * (th1r - m0)))
        u = max(-5.0, min(5.0, u))
        for _ in range(int(round(TS / H))):
            x = plant_step(x, u, k, coulomb, H)
            if motor == 'load':
                w1 = (dbig_x - J2 * v2 / N) / J1
                if abs(dth1r) > 1e-6:
                    friction = (coulomb_model + c_hat) * math.copysign(1.0, dth1r)
                else:
                    need = u - B1 * w1 + J1 * w1 / H
                    friction = max(-coulomb_model, min(coulomb_model, need))
                ddbig_x = u - B1 * w1 - friction - B2 * v2 / N
                big_x += H * dbig_x + 0.5 * H * H * ddbig_x
                dbig_x += H * ddbig_x
        if not firm:
            load_f, load_p = free @ load_f, free @ load_p @ free.T
        if motor == 'encoder':
            mz = ad @ mz + bd * (u - f_plan / N - fc)
        errors.append((t, w_now - x[2]))
    late = max(abs(e) for t, e in errors if t >= settle) / Q
    return late, knocks


def job(args):
    kind, c, delta, kw = args
    return kind, c, delta, run(kind, c, delta, **kw)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--motor', choices=['exact', 'encoder', 'load'], default='load')
    ap.add_argument('--catch', action='store_true', help='rest catch by measured knocks')
    ap.add_argument('--coulomb', type=float, default=5e-3, help="the plant's Coulomb torque, N m")
    ap.add_argument('--scenario', choices=['sine', 'step', 'both'], default='both')
    a = ap.parse_args()
    kinds = ['sine', 'step'] if a.scenario == 'both' else [a.scenario]
    kw = dict(motor=a.motor, catch=a.catch, coulomb=a.coulomb)
    with Pool() as pool:
        for kind, c, delta, (late, knocks) in pool.imap(job, [(kind, c, d, kw) for kind in kinds for c, d in POINTS]):
            print(f'{kind:4s} c={c:.1e} delta={delta:.2f}: max|e| after settling {late:6.1f} counts'
                  + (f', {knocks} knocks' if a.catch else ''))


if __name__ == '__main__':
    main()
