name: m
description: "d
parameters:
  a: { nominal: 1, range: [0, 2] }
normal_form: { order: 1, theta_f: [a], theta_g: 1 }
disturbance: { bound: 0.1 }
controller: { surface: { coefficients: [] }, switching: { gain: 1 }, adaptation: { gain: 1 }, sample_time: 0.001 }
