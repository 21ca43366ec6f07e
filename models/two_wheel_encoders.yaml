# two_wheel_encoders.yaml: the paper's two-wheel train (two_wheel.yaml, where the model is
# explained) with its mesh backlash, read by a 17-bit encoder on the load wheel and another on
# the motor, and driven by the gap plan (`controller.backlash: plan`, docs/method.md 3.7): the
# motor is placed on the flank the load's torque presses, so that the load never rattles
# across the gap.
name: two_wheel_encoders
description: "two_wheel.yaml with its mesh backlash, encoders on motor and load, the gap planned"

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
    # Half the lost motion along the line of action: 2e-3 rad either side at the load (42
    # counts of the load's encoder).
    - { kind: mesh, from: wheel1, to: wheel2, radii: [r1, r2], stiffness: "c*cos(delta)^2", backlash: 1.0e-4 }
  input: wheel1
  output: wheel2

# The load's encoder first (the output), then the motor's: 2^17 counts per revolution each.
sensors:
  - { body: wheel2, kind: encoder, counts_per_rev: 131072 }
  - { body: wheel1, kind: encoder, counts_per_rev: 131072 }

disturbance: { torque: 5.0e-3, at: wheel1 }   # N m: Coulomb friction on the motor side

controller:
  bandwidth: 40                             # rad/s (the adaptive law's, designed and checked)
  sample_time: 1.0e-4                       # s
  actuator_limit: 5.0                       # N m, motor peak torque
  backlash: plan                            # the gap planned, not tracked through

scenarios:
  # The smooth 1 rad step through the gap, against the motor's Coulomb friction.
  rough_step:
    duration: 3
    step: 1.0e-5
    reference: { kind: smooth_step, amplitude: 1, start: 0.1, rise_time: 0.5 }
    plant: physical
    backlash: [{ coupling: 0, width: 1.0e-4 }]
    coulomb: [{ body: wheel1, torque: 0.005 }]
    expect: { max_error: 9.6e-4 }
  # A 1 rad sine at 2 rad/s through the gap: the load's torque changes sign twice a period.
  rough_sine:
    duration: 5
    step: 1.0e-5
    reference: { kind: sine, amplitude: 1, frequency: 2 }
    plant: physical
    backlash: [{ coupling: 0, width: 1.0e-4 }]
    coulomb: [{ body: wheel1, torque: 0.005 }]
    expect: { max_error: 9.6e-4 }
