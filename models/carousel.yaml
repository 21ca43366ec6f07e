# carousel.yaml: a tool-changer carousel. A small servo drives the carousel through a
# torsionally soft elastomer coupling; the carousel's inertia depends on the tools fitted and
# the coupling's stiffness on its temperature. One 20-bit encoder on the carousel.
#
# The servo's Coulomb friction is what shapes this design. With the K-filters' disturbance
# pole at its default (5 bandwidths, 150 rad/s, slower than every Kalman pole), each reversal
# of the friction torque is a step the disturbance estimate is too slow to absorb, and the
# carousel hunts at standstill (2e-3 rad, lost at the heavy corners of the box).
# `estimator.disturbance_bandwidth` puts the pole at 700 rad/s, about the slowest Kalman pole
# (707 rad/s, `gearforge design` prints them), and the index then settles within 4.6-5.6e-5
# rad (8-9 counts) at nominal and every corner (docs/method.md, section 3.6, for the
# trade-off against backlash).
name: carousel
description: "servo, elastomer coupling, tool carousel; 20-bit encoder on the carousel"

parameters:
  J_m: { value: 2.0e-4, unit: "kg m^2" }                            # servo rotor + hub
  J_c: { nominal: 0.02, range: [0.015, 0.03], unit: "kg m^2" }      # carousel, empty to full
  b_m: { value: 2.0e-4, unit: "N m s/rad" }                         # servo bearings
  b_c: { value: 5.0e-3, unit: "N m s/rad" }                         # carousel bearing
  k_c: { nominal: 900.0, range: [600.0, 1200.0], unit: "N m/rad" }  # elastomer coupling

train:
  bodies:
    - { name: servo, inertia: J_m, damping: b_m }
    - { name: carousel, inertia: J_c, damping: b_c }
  couplings:
    - { kind: shaft, from: servo, to: carousel, stiffness: k_c }
  input: servo
  output: carousel

sensors:
  - { body: carousel, kind: encoder, counts_per_rev: 1048576 }

disturbance: { torque: 0.01, at: servo }   # N m: Coulomb friction of the servo

controller:
  bandwidth: 30                            # rad/s
  # The coupling's mode reaches 2466 rad/s at the light, stiff corner: at 100 us the sampled
  # loop is unstable there, and `check` names 25 us.
  sample_time: 2.5e-5
  actuator_limit: 3.0                      # N m
  estimator: { disturbance_bandwidth: 700 } # rad/s, see the header

scenarios:
  # A 45-degree index (3 rad/s, 30 rad/s^2) against the servo's friction, then standstill.
  index:
    duration: 3
    step: 5.0e-6
    reference: { kind: move, distance: 0.7854, max_velocity: 3.0, max_acceleration: 30.0, start: 0.1 }
    plant: physical
    coulomb: [{ body: servo, torque: 0.01 }]
    expect: { max_error: 1.0e-4, after: 1.5 }
  # The same with every tool fitted and a warm, soft coupling.
  full_index:
    duration: 3
    step: 5.0e-6
    reference: { kind: move, distance: 0.7854, max_velocity: 3.0, max_acceleration: 30.0, start: 0.1 }
    plant: physical
    truth: { J_c: 0.03, k_c: 600.0 }
    coulomb: [{ body: servo, torque: 0.01 }]
    expect: { max_error: 1.0e-4, after: 1.5 }
  # A 0.3 rad sine at 3 rad/s.
  wobble:
    duration: 4
    reference: { kind: sine, amplitude: 0.3, frequency: 3 }
    plant: physical
    expect: { max_error: 1.0e-4 }
