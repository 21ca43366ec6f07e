# A valid model whose design fails: the switching gain beta is below the disturbance bound.
name: bad_design
description: a second-order plant with too small a switching gain
parameters:
  a: { nominal: 1.0, range: [0.5, 2.0] }
  g: { nominal: 1.0, range: [0.5, 2.0] }
normal_form: { order: 2, theta_f: ["0", a], theta_g: g }
disturbance: { bound: 0.5 }
controller:
  surface: { poles: [-3] }
  switching: { gain: 0.25 }
  adaptation: { gain: 1 }
  sample_time: 0.001
