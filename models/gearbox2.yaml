# gearbox2.yaml: a two-stage gearbox (i = 4 x 5 = 20) between a servo motor and an indexing
# table. Stage 1 is a helical pair with a polymer-rimmed gear whose tooth compliance matters;
# stage 2 is a steel spur pair on the table, stiff enough to be a rigid mesh. The table's
# inertia depends on the fixture (+-20 %) and the polymer mesh stiffness on temperature (+-30 %).
# Physical specifications only: `gearforge design models/gearbox2.yaml` chooses every gain.
name: gearbox2
description: "servo motor, elastic polymer stage (4:1), rigid steel stage (5:1), indexing table"

parameters:
  J_m:  { value: 2.0e-4, unit: "kg m^2" }     # motor rotor + pinion 1
  J_i:  { value: 6.0e-4, unit: "kg m^2" }     # intermediate shaft: gear 1 + pinion 2
  J_t:  { nominal: 0.25, range: [0.2, 0.3], unit: "kg m^2" }   # gear 2 + table + fixture
  r_p1: { value: 0.010, unit: "m" }           # stage 1 pinion pitch radius
  r_g1: { value: 0.040, unit: "m" }           # stage 1 gear pitch radius
  i_2:  { value: 5 }                          # stage 2 ratio
  k_1:  { nominal: 1.0e6, range: [0.7e6, 1.3e6], unit: "N/m" }   # polymer mesh stiffness
  b_m:  { value: 2.0e-4, unit: "N m s/rad" }  # motor bearings
  b_t:  { value: 0.02, unit: "N m s/rad" }    # table bearing

train:
  bodies:
    - { name: motor, inertia: J_m, damping: b_m }
    - { name: inter, inertia: J_i }
    - { name: table, inertia: J_t, damping: b_t }
  couplings:
    - { kind: mesh, from: motor, to: inter, radii: [r_p1, r_g1], stiffness: k_1 }
    - { kind: rigid_mesh, from: inter, to: table, ratio: i_2 }
  input: motor
  output: table

disturbance:                  # N m: bearing friction of the motor and the table
  torques: [{ torque: 0.01, at: motor }, { torque: 0.2, at: table }]

controller:
  bandwidth: 30               # rad/s
  # beta = 10 delta_d: with the default reserve (3 delta_d) a table lighter than about 0.23 kg m^2
  # loses tracking while the estimates are still far (gearforge sweep: 8 of 32 runs).
  switching: { margin: 10 }
  sample_time: 1.0e-4         # s
  actuator_limit: 4.0         # N m, motor peak torque

scenarios:
  # Index 90 degrees in 0.4 s.
  index:
    duration: 2
    reference: { kind: smooth_step, amplitude: 1.5708, start: 0.1, rise_time: 0.4 }
    plant: physical
  # The same with the heaviest fixture, a hot (soft) polymer mesh, backlash and Coulomb friction.
  rough_index:
    duration: 2
    step: 1.0e-5
    reference: { kind: smooth_step, amplitude: 1.5708, start: 0.1, rise_time: 0.4 }
    plant: physical
    truth: { J_t: 0.3, k_1: 0.7e6 }
    backlash: [{ coupling: 0, width: 2.0e-5 }]
    coulomb: [{ body: motor, torque: 0.01 }, { body: table, torque: 0.2 }]
    expect: { max_error: 0.02 }
  # An oscillating test motion with the lightest fixture and a cold (stiff) mesh.
  sweep_sine:
    duration: 4
    reference: { kind: sine, amplitude: 0.5, frequency: 3 }
    plant: physical
    truth: { J_t: 0.2, k_1: 1.3e6 }
