# two_wheel_motor_encoder.yaml: the paper's two-wheel train tracked on the motor side
# (two_wheel_motor.yaml, where the collocated output is explained), measured by one encoder on
# the motor: the drive's own encoder, the usual servo.
#
# y / u has two zeros, the load wheel's anti-resonance on its mesh (about 430 rad/s, damped by
# b2 to 5e-4). The law's state is the reduced output's, y / q(s), which no sensor reads: the
# K-filters are fed the reading through the nominal 1 / q(s), its lightly damped pair
# replaced by a damped one with the same low-frequency series (docs/method.md, 3.6). The mesh
# stiffness is known to within 20 % here: over two_wheel's 40 % the check finds the loop with
# the filters unstable at the soft corner, where the train's anti-resonance is 24 % below the
# filter's, and refuses the design.
name: two_wheel_motor_encoder
description: "two_wheel_motor.yaml measured by one 17-bit encoder on the motor (collocated)"

parameters:
  J1:    { value: 2.5e-3, unit: "kg m^2" }         # motor rotor + pinion
  J2:    { value: 1.2e-2, unit: "kg m^2" }         # wheel 2 + load
  r1:    { value: 0.02, unit: "m" }                # pinion pitch radius
  r2:    { value: 0.05, unit: "m" }                # wheel pitch radius
  b1:    { value: 1.0e-3, unit: "N m s/rad" }      # viscous friction, motor side
  b2:    { value: 5.0e-3, unit: "N m s/rad" }      # viscous friction, load side
  c:     { nominal: 1.0e6, range: [8.0e5, 1.2e6], unit: "N/m" }   # mesh stiffness, +-20 %
  delta: { nominal: 0.35, range: [0.3, 0.4], unit: "rad" }        # pressure angle, ~20 deg

train:
  bodies:
    - { name: wheel1, inertia: J1, damping: b1 }
    - { name: wheel2, inertia: J2, damping: b2 }
  couplings:
    - { kind: mesh, from: wheel1, to: wheel2, radii: [r1, r2], stiffness: "c*cos(delta)^2" }
  input: wheel1
  output: wheel1

# 2^17 counts per revolution of the motor (1 count = 4.79e-5 rad).
sensors:
  - { body: wheel1, kind: encoder, counts_per_rev: 131072 }

disturbance: { torque: 5.0e-3, at: wheel1 }   # N m: Coulomb friction on the motor side

controller:
  bandwidth: 60                             # rad/s
  sample_time: 1.0e-4                       # s
  actuator_limit: 5.0                       # N m, motor peak torque
  zeros: compensate                         # the reference through N(0) / N(s), the reading through 1 / q(s)

scenarios:
  # A 1 rad sine of the motor angle: about 0.4 counts after settling.
  sine:
    duration: 5
    reference: { kind: sine, amplitude: 1, frequency: 2 }
    plant: physical
  # The true mesh 18 % softer and the pressure angle off nominal.
  soft_mesh:
    duration: 5
    reference: { kind: sine, amplitude: 1, frequency: 2 }
    plant: physical
    truth: { c: 8.2e5, delta: 0.38 }
  # A smooth 1 rad step against Coulomb friction on both wheels: the filters' disturbance
  # estimate holds it to about 1.5 counts (the full-state law of two_wheel_motor: 3.2e-4 rad).
  coulomb_step:
    duration: 3
    step: 1.0e-5
    reference: { kind: smooth_step, amplitude: 1, start: 0.1, rise_time: 0.5 }
    plant: physical
    coulomb: [{ body: wheel1, torque: 0.005 }, { body: wheel2, torque: 0.005 }]
    expect: { max_error: 1.0e-3 }
  # Fine tooth backlash (1e-5 m) and the Coulomb friction: about 1.1e-3 rad after settling at
  # nominal, and lost at the soft corner of the box with the steep pressure angle (1.0e-2
  # rad): in the gap the motor is decoupled from the load that the reduced output follows. At
  # rest it rattles there, a limit cycle (u +-0.26 N m at 72 Hz) allowed and reported.
  fine_backlash:
    duration: 3
    step: 1.0e-5
    reference: { kind: smooth_step, amplitude: 1, start: 0.1, rise_time: 0.5 }
    plant: physical
    backlash: [{ coupling: 0, width: 1.0e-5 }]
    coulomb: [{ body: wheel1, torque: 0.005 }]
    expect: { max_error: 5.0e-3, allow_limit_cycle: true }
