# robot_joint_encoder.yaml: the robot joint of robot_joint.yaml (where the model is explained),
# tracked from one absolute 20-bit encoder on the link instead of the exact reduced state.
# The flexspline's damper puts a zero in y / u (-K/D, -1333 .. -2000 rad/s); with
# `zeros: compensate` the law tracks w / q(s) and the K-filters are fed the reading through the
# same nominal 1 / q(s), so that they see the reduced output they model (docs/method.md, 2.4).
name: robot_joint_encoder
description: "robot_joint.yaml measured by one 20-bit encoder on the link (output feedback)"

parameters:
  J_m: { value: 1.2e-4, unit: "kg m^2" }      # motor rotor + wave generator
  J_f: { value: 2.0e-3, unit: "kg m^2" }      # flexspline output flange
  J_l: { nominal: 1.0, range: [0.6, 1.6], unit: "kg m^2" }   # link + payload about the axis
  n_hd: { value: 100 }                        # harmonic drive ratio
  K:   { nominal: 1.0e4, range: [8.0e3, 1.2e4], unit: "N m/rad" }   # flexspline stiffness
  b_m: { value: 1.0e-4, unit: "N m s/rad" }   # motor viscous friction
  b_l: { value: 0.05, unit: "N m s/rad" }     # joint bearing
  D:   { value: 6.0, unit: "N m s/rad" }      # flexspline damping, across the spring

train:
  bodies:
    - { name: motor, inertia: J_m, damping: b_m }
    - { name: flange, inertia: J_f }
    - { name: link, inertia: J_l, damping: b_l }
  couplings:
    - { kind: rigid_mesh, from: motor, to: flange, ratio: n_hd }
    - { kind: shaft, from: flange, to: link, stiffness: K, damping: D }
  input: motor
  output: link

# The controller sees only this encoder (2^20 counts per revolution, 1 count = 6.0e-6 rad).
sensors:
  - { body: link, kind: encoder, counts_per_rev: 1048576 }

disturbance:                  # N m: motor cogging and the joint's Coulomb friction
  torques: [{ torque: 0.005, at: motor }, { torque: 1.0, at: link }]

controller:
  bandwidth: 15               # rad/s, below the joint's elastic mode (~100 rad/s)
  sample_time: 2.5e-4         # s (4 kHz servo loop)
  actuator_limit: 1.5         # N m at the motor
  zeros: compensate           # reduced form, reference through 1 / (1 + s D/K) at nominal K

scenarios:
  # A 1 rad point-to-point move in 1 s.
  move:
    duration: 3
    reference: { kind: smooth_step, amplitude: 1, start: 0.1, rise_time: 1 }
    plant: physical
  # Full payload, soft flexspline, 1e-4 rad (20 arc-seconds) of lost motion in the flexspline and
  # Coulomb friction in the joint.
  rough_move:
    duration: 3
    step: 2.5e-5
    reference: { kind: smooth_step, amplitude: 1, start: 0.1, rise_time: 1 }
    plant: physical
    truth: { J_l: 1.6, K: 8.0e3 }
    backlash: [{ coupling: 1, width: 1.0e-4 }]
    coulomb: [{ body: link, torque: 1.0 }, { body: motor, torque: 0.005 }]
    expect: { max_error: 0.02 }
  # A point-to-point move of 1.5 rad within the joint's limits: 2 rad/s and 10 rad/s^2.
  point_to_point:
    duration: 3
    reference: { kind: move, distance: 1.5, max_velocity: 2, max_acceleration: 10, start: 0.1 }
    plant: physical
  # Weaving motion with an empty gripper.
  weave:
    duration: 4
    reference: { kind: sine, amplitude: 0.3, frequency: 2 }
    plant: physical
    truth: { J_l: 0.6 }
