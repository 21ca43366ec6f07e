# robot_joint.yaml: one joint of a light robot arm. A servo motor drives a harmonic drive
# (ratio 100, rigid kinematics) whose flexspline is the joint's elastic element
# (K = 1e4 N m/rad at the output), then the link. The payload makes the link inertia unknown.
# The flexspline's internal damping (D = 6 N m s/rad) acts across the spring: y / u then has a
# zero at -K/D (-1333 .. -2000 rad/s over the box), proven stable, and the relative degree is
# 3. The design compensates it (`zeros: compensate`): the law runs on the reduced form and
# tracks w / q(s), q(s) = 1 + s D/K at the nominal K, so that the link itself tracks w.
# Neglecting the zero instead (`zeros: neglect`, allowed: it lies about 90 bandwidths away)
# leaves about |w'| D/K while the joint moves (1.5e-3 rad on `move`, 1.6e-5 compensated).
name: robot_joint
description: "servo motor, harmonic drive 100:1 with flexible flexspline, link with payload"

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
