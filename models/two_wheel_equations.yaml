# two_wheel_equations.yaml: the train of two_wheel.yaml written as its equations of motion
# (the paper's (1) with viscous friction), to check that the `equations` front end derives the
# same normal form as the `train` one.
#
#   J1 phi1'' + c r1^2 cos^2(delta) (phi1 - r2/r1 phi2) + b1 phi1' = u
#   J2 phi2'' + c r2^2 cos^2(delta) (phi2 - r1/r2 phi1) + b2 phi2' = 0
#
# SI units; the same parameter values, design and scenarios as two_wheel.yaml (no backlash or
# Coulomb friction: those need a `train`).
name: two_wheel_equations
description: "two wheels in mesh (paper eq. 1) given as equations of motion"

parameters:
  J1:    { value: 2.5e-3, unit: "kg m^2" }
  J2:    { value: 1.2e-2, unit: "kg m^2" }
  r1:    { value: 0.02, unit: "m" }
  r2:    { value: 0.05, unit: "m" }
  b1:    { value: 1.0e-3, unit: "N m s/rad" }
  b2:    { value: 5.0e-3, unit: "N m s/rad" }
  c:     { nominal: 1.0e6, range: [6.0e5, 1.4e6], unit: "N/m" }
  delta: { nominal: 0.35, range: [0.3, 0.4], unit: "rad" }

equations:
  coordinates: [phi1, phi2]
  input: u
  output: phi2
  equations:
    - "J1*phi1'' + c*r1^2*cos(delta)^2*(phi1 - r2/r1*phi2) + b1*phi1' = u"
    - "J2*phi2'' + c*r2^2*cos(delta)^2*(phi2 - r1/r2*phi1) + b2*phi2' = 0"

disturbance: { torque: 5.0e-3 }              # N m at the input (the motor)

controller:
  bandwidth: 40                             # rad/s
  sample_time: 1.0e-4                       # s
  actuator_limit: 5.0                       # N m

scenarios:
  sine:
    duration: 5
    reference: { kind: sine, amplitude: 1, frequency: 2 }
    plant: physical
  nominal:
    duration: 5
    reference: { kind: sine, amplitude: 1, frequency: 2 }
    plant: normal_form
