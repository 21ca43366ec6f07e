name: m
description: d
parameters:
  J: { value: 1 }
equations:
  coordinates: [x]
  input: u
  output: x
  equations: ["J*x'' = u"]
disturbance: { bound: 0.1 }
controller: { surface: { poles: [-1] }, switching: { gain: 1 }, adaptation: { gain: 1 }, sample_time: 0.001 }
