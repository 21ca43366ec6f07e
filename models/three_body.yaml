# three_body.yaml: motor - gear mesh - wheel - elastic shaft - load.
#
# The motor pinion (radius r_m) meshes with a wheel (radius r_w, ratio i = 4); the wheel drives
# the load through a long torsionally elastic shaft of unknown stiffness k_s (no shaft
# damping). Three bodies coupled elastically give a normal form of order 6:
#
#   V = 1/2 k_m (r_m phi_motor - r_w phi_wheel)^2 + 1/2 k_s (phi_wheel - phi_load)^2
#
# SI units. The load angle is tracked.
name: three_body
description: "motor, gear mesh, wheel, elastic shaft, load: order-6 drive train"

parameters:
  J_m: { value: 1.5e-3, unit: "kg m^2" }      # motor rotor + pinion
  J_w: { value: 8.0e-3, unit: "kg m^2" }      # gear wheel + shaft hub
  J_l: { value: 5.0e-2, unit: "kg m^2" }      # load
  r_m: { value: 0.015, unit: "m" }            # pinion pitch radius
  r_w: { value: 0.06, unit: "m" }             # wheel pitch radius
  k_m: { value: 8.0e5, unit: "N/m" }          # mesh stiffness (known from the gear data)
  b_m: { value: 1.0e-3, unit: "N m s/rad" }   # motor bearing friction
  b_w: { value: 2.0e-3, unit: "N m s/rad" }   # wheel bearing friction
  b_l: { value: 1.0e-2, unit: "N m s/rad" }   # load friction
  k_s: { nominal: 500.0, range: [350.0, 650.0], unit: "N m/rad" }   # shaft stiffness, unknown

train:
  bodies:
    - { name: motor, inertia: J_m, damping: b_m }
    - { name: wheel, inertia: J_w, damping: b_w }
    - { name: load, inertia: J_l, damping: b_l }
  couplings:
    - { kind: mesh, from: motor, to: wheel, radii: [r_m, r_w], stiffness: k_m }
    - { kind: shaft, from: wheel, to: load, stiffness: k_s }
  input: motor
  output: load

disturbance:                                # N m: Coulomb friction on the motor and on the load
  torques: [{ torque: 2.0e-3, at: motor }, { torque: 2.0e-3, at: load }]

controller:
  bandwidth: 20                             # rad/s
  sample_time: 1.0e-4                       # s
  actuator_limit: 10.0                      # N m
  saturation_fault_after: 0.05              # s at the limit before the drive reports a fault

scenarios:
  nominal:
    duration: 5
    reference: { kind: smooth_step, amplitude: 1, rise_time: 1 }
  sine:
    duration: 5
    reference: { kind: sine, amplitude: 0.5, frequency: 1 }
    plant: physical
    initial_state: [0, 0, 0, 0, 0, 0]
  # Backlash in the motor mesh and Coulomb friction on motor and load, tracking a smooth step.
  rough_step:
    duration: 3
    step: 1.0e-5
    reference: { kind: smooth_step, amplitude: 1, start: 0.1, rise_time: 1 }
    plant: physical
    backlash: [{ coupling: 0, width: 1.0e-5 }]
    coulomb: [{ body: motor, torque: 0.002 }, { body: load, torque: 0.002 }]
    # The full-state law does not settle in the gap: a limit cycle at rest (u +-0.54 N m at
    # 3.4 Hz, |e| up to 0.1 rad), allowed here and reported by the verdict.
    expect: { max_error: 0.2, allow_limit_cycle: true }
  # The same imperfections on a sine.
  rough_sine:
    duration: 5
    step: 1.0e-5
    reference: { kind: sine, amplitude: 0.5, frequency: 1 }
    plant: physical
    backlash: [{ coupling: 0, width: 1.0e-5 }]
    coulomb: [{ body: motor, torque: 0.002 }]
    # Backlash and Coulomb friction: |e| stays near 0.14 rad on this 0.5 rad sine, with a limit
    # cycle in the gap through the motion (u +-0.46 N m at 3.3 Hz), allowed and reported.
    expect: { max_error: 0.3, allow_limit_cycle: true }
