# vcm2012_output.yaml: the paper's numerical example (vcm2012.yaml, where the model is
# explained) run from y alone: the controller is given a quantised y, never x2 .. x4, and the
# K-filters reconstruct them with the adapted estimates (docs/method.md, section 3.6).
name: vcm2012_output
description: "vcm2012.yaml from a quantised y only (output feedback, K-filters)"

parameters:
  tf2: { nominal: 1.0, range: [0.0, 4.0] }   # coefficient of x2 (the paper's theta_f[1])
  tf3: { nominal: 2.0, range: [0.0, 5.0] }   # coefficient of x3
  tf4: { nominal: 3.0, range: [0.0, 6.0] }   # coefficient of x4
  tg:  { nominal: 1.0, range: [0.2, 3.0] }   # input gain theta_g, bounded away from 0

normal_form:
  order: 4
  theta_f: ["0", tf2, tf3, tf4]
  theta_g: tg

# y quantised to 2^-24 of a revolution (3.7e-7). The filters' Kalman poles (about 46 rad/s)
# follow from this resolution against the disturbance. Measured with coarser sensors on this
# open-loop unstable plant: at 2^22 counts (poles near 30 rad/s) the `paper` scenario is lost
# and the other two converge; at 2^17 (near 13 rad/s) all three are lost.
sensors:
  - { body: y, kind: encoder, counts_per_rev: 16777216 }

disturbance: { bound: 0.5 }    # delta_d of (6); the simulated noise is bounded by 0.1

controller:
  surface: { coefficients: [125, 75, 15] }   # p(l) = (l + 5)^3
  switching: { gain: 1.0, function: sign }   # beta = 1 > delta_d
  adaptation:
    structure: per_coefficient
    gain: 50                                 # F = 50 I3
    gamma: 0.1
    initial: { theta_f2: 0, theta_f3: 0, theta_f4: 0, theta_g: 1 }
    projection: auto
  sample_time: 1.0e-4

# The paper's runs with projection: the printed law without it diverges from y alone within
# a second (the estimate of x at thetahat = 0 is far from x, and the gradient runs away).
scenarios:
  paper:
    duration: 70
    reference: { kind: sine, amplitude: 1, frequency: 0.1 }
    initial_state: [0.2, 0, 0, 0]
    noise: { kind: uniform, bound: 0.1, seed: 1 }
    expect: { max_error: 1.0e-4 }
  paper_time_varying:
    duration: 100
    reference: { kind: sine, amplitude: 1, frequency: 0.1 }
    initial_state: [0.2, 0, 0, 0]
    noise: { kind: uniform, bound: 0.1, seed: 1 }
    truth:
      tf2: "1 + 0.4*sin(0.5*t)"
      tf3: "1 + 0.2*sin(0.5*t)"
      tf4: "1 + 0.2*sin(0.5*t)"
    expect: { max_error: 1.0e-4 }
  zero_start:
    duration: 70
    reference: { kind: sine, amplitude: 1, frequency: 0.1 }
    initial_state: [0, 0, 0, 0]
    noise: { kind: uniform, bound: 0.1, seed: 1 }
    expect: { max_error: 1.0e-4 }
