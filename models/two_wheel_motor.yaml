# two_wheel_motor.yaml: the paper's two-wheel train (two_wheel.yaml, where the model is
# explained) tracked on the motor side: the output is wheel 1, the input body (collocated).
#
# y / u then has two zeros: the load wheel on its mesh held at the motor, the roots of
# J2 s^2 + b2 s + c cos^2(delta) r2^2 (an anti-resonance at about 430 rad/s, lightly damped
# by b2). `gearforge check` proves them stable over the box (Kharitonov's theorem) and the
# relative degree is 2. The design compensates them (`zeros: compensate`): the law makes the
# reduced output (N(0) / N(s)) y, essentially the load angle referred to the motor, track
# w / q(s), q(s) = N(s) / N(0) at the nominal mesh, so that the motor angle itself tracks w.
# Neglecting them (`zeros: neglect`) is allowed only up to about 34 rad/s (the zeros must lie
# 10 bandwidths away) and leaves the mesh deflection, about w'' / 430^2 (2.2e-5 rad on `sine`
# at 30 rad/s); compensated, the loop runs at 60 rad/s and `sine` tracks to 1.1e-7.
name: two_wheel_motor
description: "two wheels in mesh (paper eq. 1), the motor angle tracked (collocated output)"

parameters:
  J1:    { value: 2.5e-3, unit: "kg m^2" }         # motor rotor + pinion
  J2:    { value: 1.2e-2, unit: "kg m^2" }         # wheel 2 + load
  r1:    { value: 0.02, unit: "m" }                # pinion pitch radius
  r2:    { value: 0.05, unit: "m" }                # wheel pitch radius
  b1:    { value: 1.0e-3, unit: "N m s/rad" }      # viscous friction, motor side
  b2:    { value: 5.0e-3, unit: "N m s/rad" }      # viscous friction, load side
  c:     { nominal: 1.0e6, range: [6.0e5, 1.4e6], unit: "N/m" }   # mesh (tooth) stiffness
  delta: { nominal: 0.35, range: [0.3, 0.4], unit: "rad" }        # pressure angle, ~20 deg

train:
  bodies:
    - { name: wheel1, inertia: J1, damping: b1 }
    - { name: wheel2, inertia: J2, damping: b2 }
  couplings:
    - { kind: mesh, from: wheel1, to: wheel2, radii: [r1, r2], stiffness: "c*cos(delta)^2" }
  input: wheel1
  output: wheel1

disturbance: { torque: 5.0e-3, at: wheel1 }   # N m: Coulomb friction on the motor side

controller:
  bandwidth: 60                             # rad/s (the zeros at 5.4 bandwidths, compensated)
  sample_time: 1.0e-4                       # s
  actuator_limit: 5.0                       # N m, motor peak torque
  zeros: compensate                         # reduced form, the reference through N(0) / N(s) at nominal

scenarios:
  # A 1 rad sine of the motor angle (neglecting the zeros leaves the mesh deflection,
  # w'' / 430^2, about 2e-5 rad).
  sine:
    duration: 5
    reference: { kind: sine, amplitude: 1, frequency: 2 }
    plant: physical
  # The true mesh 30 % softer and the pressure angle off nominal.
  soft_mesh:
    duration: 5
    reference: { kind: sine, amplitude: 1, frequency: 2 }
    plant: physical
    truth: { c: 7.0e5, delta: 0.38 }
  # A smooth 1 rad step against Coulomb friction on both wheels: a steady 3.2e-4 rad.
  coulomb_step:
    duration: 3
    step: 1.0e-5
    reference: { kind: smooth_step, amplitude: 1, start: 0.1, rise_time: 0.5 }
    plant: physical
    coulomb: [{ body: wheel1, torque: 0.005 }, { body: wheel2, torque: 0.005 }]
  # Fine tooth backlash (1e-5 m, 5e-4 rad at the motor) and the Coulomb friction: about 7e-4
  # rad after settling, the friction's steady error (the full-state law has no integral action).
  # two_wheel.yaml's 1e-4 m loses this loop (a limit cycle of 0.05 rad): in the gap the motor
  # is decoupled from the load whose angle the reduced output follows.
  fine_backlash:
    duration: 3
    step: 1.0e-5
    reference: { kind: smooth_step, amplitude: 1, start: 0.1, rise_time: 0.5 }
    plant: physical
    backlash: [{ coupling: 0, width: 1.0e-5 }]
    coulomb: [{ body: wheel1, torque: 0.005 }]
    expect: { max_error: 5.0e-3 }
  # Bounded noise of 1e-4 on each measured state.
  noisy_sensors:
    duration: 5
    reference: { kind: sine, amplitude: 1, frequency: 2 }
    plant: physical
    measurement_noise: { kind: uniform, bound: 1.0e-4, seed: 7 }
