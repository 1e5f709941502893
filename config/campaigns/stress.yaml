# Monte-Carlo stress campaign: the default flight stack (design b2 + L1, VICON) far from nominal:
# wide build tolerances, slow motors, poor sensors, late vision, wind up to 4 m/s with turbulence,
# and one-off faults (the thesis §7.3 arm mass, a vision dropout, a rotor losing a share of its
# thrust), each present in a share of the runs. Failures are expected here; the report says which
# parameter drives them. Format: docs/campaign.md.
name: stress
description: >-
  Hummingbird, design b2 + L1, VICON; wide tolerances, slow motors, poor sensors, wind to 4 m/s with
  turbulence, arm mass / vision dropout / rotor thrust loss faults.
runs: 200
seed: 7
flight:
  mission: [figure8, circle, lissajous]
  sensors: vicon
  design: b2
  l1: true
  vehicle: hummingbird
  laps: 1.0
failure:
  max_err_m: 1.0
  max_tilt_deg: 60.0
dispersions:
  vehicle.mass: {uniform: [-0.1, 0.15], mode: rel}
  vehicle.cg_offset: {normal: [0.0, 0.01], size: 3, mode: add}
  vehicle.inertia: {uniform: [-0.2, 0.3], size: 3, mode: rel}
  vehicle.arm_length: {normal: [0.0, 0.03], mode: rel}
  rotor.gain: {truncnormal: [1.0, 0.06, 0.8, 1.2], size: 4}
  rotor.moment_gain: {uniform: [0.7, 1.3], size: 4}
  rotor.speed_limit: {uniform: [0.85, 1.0], size: 4}
  vehicle.tau_motor: {uniform: [0.7, 2.0], mode: scale}
  sim.gyro_noise_std: {uniform: [0.5, 3.0], mode: scale}
  sim.gyro_bias_std: {uniform: [0.5, 3.0], mode: scale}
  sim.accel_noise_std: {uniform: [0.5, 3.0], mode: scale}
  sim.accel_bias_std: {uniform: [0.5, 3.0], mode: scale}
  sim.accel_vibration_std: {uniform: [0.5, 2.0], mode: scale}
  sim.vicon_pos_noise_m: {uniform: [1.0, 10.0], mode: scale}
  sim.vicon_latency_s: {uniform: [0.02, 0.12]}
  wind.speed: {uniform: [0.0, 4.0]}
  wind.from_deg: {uniform: [0.0, 360.0]}
  wind.down: {normal: [0.0, 0.2]}
  sim.turbulence_sigma: {uniform: [0.0, 1.0], size: 3}
  init.position: {normal: [0.0, 0.1], size: 3}
  init.attitude: {normal: [0.0, 0.1], size: 3}
  init.rate: {normal: [0.0, 0.3], size: 3}
faults:
  arm_mass: {probability: 0.3, mass_kg: {uniform: [0.05, 0.18]}, rotor: {choice: [1, 2, 3, 4]},
             t_s: {uniform: [2.0, 6.0]}}
  vision_dropout: {probability: 0.3, duration_s: {uniform: [0.2, 2.0]}, t_s: {uniform: [2.0, 6.0]}}
  rotor_thrust_loss: {probability: 0.2, share: {uniform: [0.05, 0.3]}, rotor: {choice: [1, 2, 3, 4]},
                      t_s: {uniform: [2.0, 6.0]}}
