# three_body_encoders.yaml: the three-body train of three_body.yaml (motor - gear mesh - wheel -
# elastic shaft - load, where the model is explained), tracked from two encoders, on the load
# and on the motor, as most servo axes are built (three_body_encoder.yaml reads the load alone).
name: three_body_encoders
description: "three_body.yaml measured by 17-bit encoders on the load and on the motor (output feedback)"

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

# The controller sees these two encoders (2^17 counts per revolution, 1 count = 4.79e-5 rad):
# the load's, which the law tracks, first. The estimator is the Kalman filter of the train with
# both readings (docs/method.md, section 3.6). The motor's angle is 4 times the load's plus the
# twist of the mesh and the shaft, and the shaft's stiffness is known only to 350 .. 650
# N m/rad: `gearforge design` shows how far that leaves the motor's reading off (0.1 rad at the
# design's motion), and the estimator trusts it no closer. The generated step takes
# meas = (load, motor).
sensors:
  - { body: load, kind: encoder, counts_per_rev: 131072 }
  - { body: motor, kind: encoder, counts_per_rev: 131072 }

disturbance:                                # N m: Coulomb friction on the motor and on the load
  torques: [{ torque: 2.0e-3, at: motor }, { torque: 2.0e-3, at: load }]

# three_body.yaml runs at 20 rad/s; here the filters' disturbance estimate (integral action,
# its pole at 5 x the bandwidth) holds the load against its Coulomb friction and the mesh
# backlash at 60 rad/s, with |u| below 0.35 N m.
controller:
  bandwidth: 60                             # rad/s
  sample_time: 1.0e-4                       # s
  actuator_limit: 10.0                      # N m
  saturation_fault_after: 0.05              # s at the limit before the drive reports a fault
  adaptation: { hold: true }                # the estimates held: a second sensor needs it

scenarios:
  # A 0.5 rad sine on the elastic train, and the shaft at both ends of its range.
  sine:
    duration: 5
    reference: { kind: sine, amplitude: 0.5, frequency: 1 }
    plant: physical
  soft_shaft:
    duration: 5
    reference: { kind: sine, amplitude: 0.5, frequency: 1 }
    plant: physical
    truth: { k_s: 350 }
  stiff_shaft:
    duration: 5
    reference: { kind: sine, amplitude: 0.5, frequency: 1 }
    plant: physical
    truth: { k_s: 650 }
  # A smooth 1 rad step against Coulomb friction on motor and load.
  coulomb_step:
    duration: 3
    step: 1.0e-5
    reference: { kind: smooth_step, amplitude: 1, start: 0.1, rise_time: 1 }
    plant: physical
    coulomb: [{ body: motor, torque: 0.002 }, { body: load, torque: 0.002 }]
    expect: { max_error: 1.0e-3 }
  # three_body.yaml's imperfections: 1e-5 m of backlash in the motor mesh and Coulomb
  # friction; the full-state law at 20 rad/s leaves 0.1 rad here.
  rough_step:
    duration: 3
    step: 1.0e-5
    reference: { kind: smooth_step, amplitude: 1, start: 0.1, rise_time: 1 }
    plant: physical
    backlash: [{ coupling: 0, width: 1.0e-5 }]
    coulomb: [{ body: motor, torque: 0.002 }, { body: load, torque: 0.002 }]
    expect: { max_error: 1.0e-3 }
  rough_sine:
    duration: 5
    step: 1.0e-5
    reference: { kind: sine, amplitude: 0.5, frequency: 1 }
    plant: physical
    backlash: [{ coupling: 0, width: 1.0e-5 }]
    coulomb: [{ body: motor, torque: 0.002 }]
    expect: { max_error: 1.0e-3 }
