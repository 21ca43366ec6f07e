# Well-formed YAML, invalid model: an upper-case name and an unknown parameter in theta_g.
name: Invalid
description: a model that fails validation
parameters:
  a: { nominal: 1.0, range: [0.5, 2.0] }
normal_form: { order: 1, theta_f: [a], theta_g: b }
disturbance: { bound: 0.1 }
controller:
  surface: { coefficients: [] }
  switching: { gain: 1.0 }
  adaptation: { gain: 1 }
  sample_time: 0.001
