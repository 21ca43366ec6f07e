# two_wheel.yaml: the paper's physical plant (1): a motor drives wheel 1 (radius r1), which
# meshes with wheel 2 (radius r2) carrying the load; phi2 is tracked.
#
#   T = 1/2 J1 phi1'^2 + 1/2 J2 phi2'^2,   V = 1/2 c cos^2(delta) (r1 phi1 - r2 phi2)^2,
#   D = 1/2 b1 phi1'^2 + 1/2 b2 phi2'^2,   generalised force u on phi1.
#
# SI units throughout. J1 is motor rotor plus pinion, J2 the wheel with its load. The tooth
# stiffness c and the pressure angle delta are unknown constants in the ranges below; the
# normal form has order 4 with the single lumped unknown kappa = c cos^2(delta).
# The disturbance is a torque bound on the motor side; the design refers it through theta_g
# (~ 3e7 /(N m s^4)) to the normal form.
name: two_wheel
description: "two wheels in mesh (paper eq. 1): motor + pinion drives a loaded wheel, i = 2.5"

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
  output: wheel2

disturbance: { torque: 5.0e-3, at: wheel1 }   # N m: Coulomb friction on the motor side

# Physical specifications only: `gearforge design models/two_wheel.yaml` prints the surface,
# beta, the boundary layer and the adaptation gain chosen from them, with the rules.
controller:
  bandwidth: 40                             # rad/s, closed-loop tracking bandwidth
  sample_time: 1.0e-4                       # s
  actuator_limit: 5.0                       # N m, motor peak torque

scenarios:
  # Tracking a 2 rad/s sine on the physical train (mesh elasticity, viscous friction only).
  sine:
    duration: 5
    reference: { kind: sine, amplitude: 1, frequency: 2 }
    plant: physical
  # A smooth 1 rad step with tooth backlash in the mesh and Coulomb friction on the motor.
  smooth_step:
    duration: 3
    step: 1.0e-5
    reference: { kind: smooth_step, amplitude: 1, start: 0.1, rise_time: 0.5 }
    plant: physical
    backlash: [{ coupling: 0, width: 1.0e-4 }]
    coulomb: [{ body: wheel1, torque: 0.005 }]
    # The full-state law does not settle in the gap: a limit cycle at rest (u +-0.8 N m at
    # 8.5 Hz, |e| up to 0.034 rad), allowed here and reported by the verdict.
    expect: { max_error: 0.1, allow_limit_cycle: true }
  # The true mesh is 30 % softer and the pressure angle off nominal: kappa adapts.
  soft_mesh:
    duration: 5
    reference: { kind: sine, amplitude: 1, frequency: 2 }
    plant: physical
    truth: { c: 7.0e5, delta: 0.38 }
  # The derived normal form itself with nominal parameters.
  nominal:
    duration: 5
    reference: { kind: sine, amplitude: 1, frequency: 2 }
    plant: normal_form
  # The sine with the same backlash and Coulomb friction.
  rough_sine:
    duration: 5
    step: 1.0e-5
    reference: { kind: sine, amplitude: 1, frequency: 2 }
    plant: physical
    backlash: [{ coupling: 0, width: 1.0e-4 }]
    coulomb: [{ body: wheel1, torque: 0.005 }]
    # Backlash and Coulomb friction: |e| stays near 0.12 rad on this 1 rad sine. The law rattles
    # in the gap (u +-0.5 N m near 7.5 Hz), too irregularly to be called one cycle (it explains
    # 0.35 of u's excursions); allowed, should a corner's be.
    expect: { max_error: 0.2, allow_limit_cycle: true }

  # Faults (README, "Faults in closed loop"). Run each with `--projection none` too.
  # Sensor noise beyond what the design assumes, and a torque disturbance ~3x delta_d.
  noisy_sensors:
    duration: 5
    reference: { kind: sine, amplitude: 1, frequency: 2 }
    plant: physical
    noise: { kind: uniform, bound: 0.02, seed: 3 }
    measurement_noise: { kind: uniform, bound: 1.0e-4, seed: 4 }
  # A sudden 30 % loss of mesh stiffness at t = 2 s (a cracked tooth), on the normal form.
  stiffness_loss:
    duration: 5
    reference: { kind: sine, amplitude: 1, frequency: 2 }
    truth: { c: "1.0e6*(1 - 0.3/(1 + exp(-200*(t - 2))))" }
  # Stiffness and pressure angle varying in time.
  time_varying:
    duration: 5
    reference: { kind: sine, amplitude: 1, frequency: 2 }
    truth: { c: "1.0e6*(1 + 0.3*sin(3*t))", delta: "0.35 + 0.04*sin(2*t)" }
  # The actuator saturates: 0.15 N m where the sine needs about 0.7 N m at the start.
  saturation:
    duration: 5
    reference: { kind: sine, amplitude: 1, frequency: 2 }
    plant: physical
    actuator_limit: 0.15
  # The controller's sample instants jitter by up to 20 % of the sample time.
  jitter:
    duration: 5
    reference: { kind: sine, amplitude: 1, frequency: 2 }
    plant: physical
    jitter: { kind: uniform, bound: 0.2, seed: 5 }
