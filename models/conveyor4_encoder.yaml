# conveyor4_encoder.yaml: the belt conveyor of conveyor4.yaml (where the train is explained),
# tracked from one 16-bit encoder on the tail drum instead of the exact state. Order 6, with the
# belt's mode at 1102 rad/s over the box: the K-filters' Kalman poles mirror it at a damping of
# 1e-4, the design trusts the reading 256 times less to keep the loop with the filters stable at
# every corner, and it holds the estimates at their start, so that the filters run as one filter
# of the estimate (docs/method.md 3.6).
name: conveyor4_encoder
description: "conveyor4.yaml measured by one 16-bit encoder on the tail drum (output feedback)"

parameters:
  J_m:  { value: 3.0e-3, unit: "kg m^2" }     # motor rotor
  J_g:  { value: 1.0e-3, unit: "kg m^2" }     # gearbox input shaft + coupling hub
  J_d:  { value: 0.6, unit: "kg m^2" }        # drive drum
  J_t:  { nominal: 1.5, range: [1.0, 2.5], unit: "kg m^2" }   # tail drum + belt and material
  k_c:  { value: 2.0e3, unit: "N m/rad" }     # jaw coupling
  i_g:  { value: 15 }                         # gearbox ratio
  r_d:  { value: 0.15, unit: "m" }            # drum radius
  k_b:  { nominal: 2.0e5, range: [1.4e5, 2.6e5], unit: "N/m" }   # belt stiffness EA/L
  b_m:  { value: 1.0e-3, unit: "N m s/rad" }
  b_t:  { value: 0.8, unit: "N m s/rad" }     # idlers and material, referred to the tail drum

train:
  bodies:
    - { name: motor, inertia: J_m, damping: b_m }
    - { name: gear_in, inertia: J_g }
    - { name: drive, inertia: J_d }
    - { name: tail, inertia: J_t, damping: b_t }
  couplings:
    - { kind: shaft, from: motor, to: gear_in, stiffness: k_c }
    - { kind: rigid_mesh, from: gear_in, to: drive, ratio: i_g }
    - { kind: mesh, from: drive, to: tail, radii: [r_d, r_d], stiffness: k_b }
  input: motor
  output: tail

# The controller sees only this encoder (2^16 counts per revolution, 1 count = 9.6e-5 rad,
# 14 um of belt on the 0.15 m drum).
sensors:
  - { body: tail, kind: encoder, counts_per_rev: 65536 }

disturbance:                  # N m: motor friction and the belt's running resistance
  torques: [{ torque: 0.02, at: motor }, { torque: 3.0, at: tail }]

controller:
  bandwidth: 40               # rad/s: the running resistance needs it (design: steady |e| 0.03 rad)
  sample_time: 1.0e-4         # s
  actuator_limit: 12.0        # N m

scenarios:
  # Start the belt and bring it to 2 rad/s of the tail drum (0.3 m/s).
  start:
    duration: 6
    reference: { kind: expression, expr: "2*(t - 1 + exp(-t))" }
    plant: physical
  # The same start after an 8-hour shift at 2 rad/s: the tail drum 57,600 rad from where
  # the drive was switched on (the motor 15 times as far). f32 steps there are 3.9e-3 rad, 41
  # counts of the encoder: handed over as they are, the f32 loop ends 3.2e-4 rad off (f64:
  # 9.8e-6) and its u strays by 0.89 of max |u| from the reference's, which `verify` fails
  # (ten times as far, u hums +-3 N m at 32 Hz). The firmware keeps its own count of turns and
  # hands the controller the angles less an origin it moves by whole turns (`rebase_every`,
  # the generated conveyor4_encoder_rebase), and f32 tracks as at the start of the shift
  # (9.4e-6).
  after_shift:
    duration: 6
    reference: { kind: expression, expr: "57600 + 2*(t - 1 + exp(-t))" }
    initial_state: [864000, 864000, 57600, 0, 0, 0]
    plant: physical
    rebase_every: 6.283185307179586
  # Index the belt by 2 rad with full material load, gear backlash and Coulomb friction.
  rough_index:
    duration: 6
    step: 2.0e-5
    reference: { kind: smooth_step, amplitude: 2, start: 0.2, rise_time: 2 }
    plant: physical
    truth: { J_t: 2.5, k_b: 1.4e5 }
    backlash: [{ coupling: 0, width: 2.0e-3 }]
    coulomb: [{ body: tail, torque: 3.0 }, { body: motor, torque: 0.02 }]
    expect: { max_error: 0.05 }
