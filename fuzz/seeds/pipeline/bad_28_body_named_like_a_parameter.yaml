name: m
description: d
parameters:
  J1: { value: 1 }
  J2: { value: 2 }
  k: { nominal: 3, range: [2, 4] }
train:
  bodies:
    - { name: w1, inertia: J1 }
    - { name: k, inertia: J2 }
  couplings:
    - { kind: shaft, from: w1, to: k, stiffness: k }
  input: w1
  output: k
disturbance: { bound: 0.1 }
controller: { surface: { poles: [-1, -1, -1] }, switching: { gain: 1 }, adaptation: { gain: 1 }, sample_time: 0.001 }
