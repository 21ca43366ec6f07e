# two_wheel_encoder.yaml: the paper's two-wheel train (two_wheel.yaml, where the model is
# explained), tracked from one load encoder instead of the exact normal-form state.
name: two_wheel_encoder
description: "two_wheel.yaml measured by one 17-bit encoder on the load wheel (output feedback)"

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
    # The mesh's backlash from the gearbox's data sheet: half the lost motion along the line of
    # action (2e-3 rad either side at the load, 42 counts). Declared, the design checks the
    # loop where the gap leaves a half, a fifth and a tenth of the tooth stiffness.
    - { kind: mesh, from: wheel1, to: wheel2, radii: [r1, r2], stiffness: "c*cos(delta)^2", backlash: 1.0e-4 }
  input: wheel1
  output: wheel2

# The controller sees only this encoder (quantised to 2^17 counts per revolution in
# simulation, 1 count = 4.79e-5 rad) and estimates the derivatives y' .. y^(3) with K-filters
# fed with y and the applied u (docs/method.md, section 3.6). The generated step is
# `step(st, w, meas)`, in f64 and in f32.
sensors:
  - { body: wheel2, kind: encoder, counts_per_rev: 131072 }

disturbance: { torque: 5.0e-3, at: wheel1 }   # N m: Coulomb friction on the motor side

# Physical specifications only: `gearforge design models/two_wheel.yaml` prints the surface,
# beta, the boundary layer and the adaptation gain chosen from them, with the rules.
controller:
  bandwidth: 40                             # rad/s, closed-loop tracking bandwidth
  sample_time: 1.0e-4                       # s
  actuator_limit: 5.0                       # N m, motor peak torque
  # The fault flag FAULT_OFF_LAYER_LONG (32) once s has stayed outside the boundary layer for
  # 50 ms: the law no longer slides (the sine's start leaves it for 16 ms).
  layer_fault_after: 0.05                   # s
  # The generated code also gets a reference filter: firmware gives a set-point, the filter
  # gives w .. w^(4) (five poles at -20 rad/s): two_wheel_encoder_reference_step.
  reference_filter: { bandwidth: 20 }

scenarios:
  # A 1 rad sine on the elastic train: about 0.5 counts after settling.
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
  # A smooth 1 rad step against Coulomb friction on the motor: the filters' disturbance
  # estimate absorbs it (about 0.6 counts; the full-state law leaves 4e-4 rad).
  coulomb_step:
    duration: 3
    step: 1.0e-5
    reference: { kind: smooth_step, amplitude: 1, start: 0.1, rise_time: 0.5 }
    plant: physical
    coulomb: [{ body: wheel1, torque: 0.005 }]
    expect: { max_error: 1.0e-3 }
  # With the declared tooth backlash too: at standstill the load coasts across the gap and
  # bounces off the motor's teeth, about 2e-3 rad (one gap, 42 counts; undeclared, 9e-3): a
  # limit cycle at rest (u +-7e-2 N m at 16 Hz), allowed here and reported by the verdict.
  rough_step:
    duration: 3
    step: 1.0e-5
    reference: { kind: smooth_step, amplitude: 1, start: 0.1, rise_time: 0.5 }
    plant: physical
    backlash: [{ coupling: 0, width: 1.0e-4 }]
    coulomb: [{ body: wheel1, torque: 0.005 }]
    expect: { max_error: 3.0e-3, allow_limit_cycle: true }
  # The sine through the same gap: about 3e-3 rad (undeclared, 1.5e-2, and lost at two
  # corners of the box), with the same rattle through the motion (u +-7e-2 N m at 17 Hz),
  # allowed and reported.
  rough_sine:
    duration: 5
    step: 1.0e-5
    reference: { kind: sine, amplitude: 1, frequency: 2 }
    plant: physical
    backlash: [{ coupling: 0, width: 1.0e-4 }]
    coulomb: [{ body: wheel1, torque: 0.005 }]
    expect: { max_error: 4.0e-3, allow_limit_cycle: true }
  # Firmware's view: set-point steps (1 rad, then back to 0.2 rad) through the generated
  # reference filter, which gives the law w .. w^(4); Coulomb friction on the motor.
  setpoint_steps:
    duration: 5
    step: 1.0e-5
    reference: { kind: steps, steps: [[0.1, 1.0], [2.5, 0.2]] }
    reference_filter: true
    plant: physical
    coulomb: [{ body: wheel1, torque: 0.005 }]
    expect: { max_error: 1.0e-3, after: 0.5 }
