# vcm2012.yaml: the numerical example of section 4 of Ha, Chinh & Phuoc, "Robust and adaptive
# tracking control of two-wheel-gearing transmission systems", VCM 2012 (see docs/method.md).
#
# The plant is given directly in the uncertain input-output normal form (5):
#   x_k' = x_{k+1} (k = 1..3),   x4' = theta_f^T x + theta_g u + d(t),   |d| <= 0.5,
# with the true values theta_f = (0, 1, 2, 3) (gearforge indexes x1..x4; the x1 coefficient is
# 0) and theta_g = 1, all four treated as unknown constants with the ranges below. The design is
# the paper's: surface coefficients (125, 75, 15) (triple pole at -5), beta = 1, F = 50 I,
# gamma = 0.1, per-coefficient adaptation (15).
name: vcm2012
description: "VCM 2012 section 4: 4th-order normal form, theta_f = (0, 1, 2, 3), theta_g = 1"

parameters:
  tf2: { nominal: 1.0, range: [0.0, 4.0] }   # coefficient of x2 (the paper's theta_f[1])
  tf3: { nominal: 2.0, range: [0.0, 5.0] }   # coefficient of x3
  tf4: { nominal: 3.0, range: [0.0, 6.0] }   # coefficient of x4
  tg:  { nominal: 1.0, range: [0.2, 3.0] }   # input gain theta_g, bounded away from 0

normal_form:
  order: 4
  theta_f: ["0", tf2, tf3, tf4]
  theta_g: tg

disturbance: { bound: 0.5 }    # delta_d of (6); the simulated noise is bounded by 0.1

controller:
  surface: { coefficients: [125, 75, 15] }   # p(l) = 125 + 75 l + 15 l^2 + l^3 = (l + 5)^3
  switching: { gain: 1.0, function: sign }   # beta = 1 > delta_d
  adaptation:
    structure: per_coefficient
    gain: 50                                 # F = 50 I3
    gamma: 0.1
    initial: { theta_f2: 0, theta_f3: 0, theta_f4: 0, theta_g: 1 }
    projection: auto
  sample_time: 1.0e-4

scenarios:
  # Figs. 3-6: constant parameters, white noise bounded by 0.1, the printed law (no projection).
  paper:
    duration: 70
    reference: { kind: sine, amplitude: 1, frequency: 0.1 }
    initial_state: [0.2, 0, 0, 0]
    noise: { kind: uniform, bound: 0.1, seed: 1 }
    projection: none
  # Figs. 7-10: time-varying coefficients (the first reading of the extraction).
  paper_time_varying:
    duration: 100
    reference: { kind: sine, amplitude: 1, frequency: 0.1 }
    initial_state: [0.2, 0, 0, 0]
    noise: { kind: uniform, bound: 0.1, seed: 1 }
    truth:
      tf2: "1 + 0.4*sin(0.5*t)"
      tf3: "1 + 0.2*sin(0.5*t)"
      tf4: "1 + 0.2*sin(0.5*t)"
    projection: none
  # x(0) = 0 with the printed law: thetahat_g crosses zero and u diverges (docs/method.md, section 4).
  zero_start:
    duration: 70
    reference: { kind: sine, amplitude: 1, frequency: 0.1 }
    initial_state: [0, 0, 0, 0]
    noise: { kind: uniform, bound: 0.1, seed: 1 }
    projection: none
    # The printed law is shown to fail here: the run must diverge.
    expect: { diverges: true }
  # The same start with parameter projection: the estimates stay in their boxes.
  zero_start_projected:
    duration: 70
    reference: { kind: sine, amplitude: 1, frequency: 0.1 }
    initial_state: [0, 0, 0, 0]
    noise: { kind: uniform, bound: 0.1, seed: 1 }
    projection: auto
