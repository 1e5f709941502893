# Monte-Carlo campaign: the Hummingbird with its default flight stack (design b2 + L1, VICON) under
# the everyday uncertainty of a lab vehicle: build tolerances of mass, CG, inertia, arm and rotors,
# sensor quality, a light indoor draught, and a small error of the state the flight starts from.
# No faults. Missions are short (one lap of a figure-eight or circle, then hold and land) so that a
# few hundred runs fit a 2-core machine; every run arms, takes off, flies, lands and disarms.
# Format: docs/campaign.md. The plant gets the dispersed values, the controller the nominal ones.
name: nominal_dispersion
description: >-
  Hummingbird, design b2 + L1, VICON; build tolerances, sensor quality, light draught, small initial
  state errors; no faults.
runs: 200
seed: 1
flight:
  mission: [figure8, circle]
  sensors: vicon
  design: b2
  l1: true
  vehicle: hummingbird
  laps: 1.0                 # one lap: a run is ~15-20 simulated seconds (arm, take-off, mission, land)
failure:
  max_err_m: 0.5            # a run whose position error ever exceeds 0.5 m counts as failed
dispersions:
  vehicle.mass: {normal: [0.0, 0.03], mode: rel}              # +-3 % (1 sigma): battery, payload mounting
  vehicle.cg_offset: {normal: [0.0, 0.003], size: 3, mode: add}   # 3 mm per axis
  vehicle.inertia: {normal: [0.0, 0.05], size: 3, mode: rel}  # 5 % per axis
  vehicle.arm_length: {normal: [0.0, 0.01], mode: rel}
  rotor.gain: {normal: [1.0, 0.02], size: 4}                  # per-rotor thrust constant, 2 %
  rotor.moment_gain: {normal: [1.0, 0.05], size: 4}          # per-rotor moment constant k_m, 5 %
  rotor.speed_limit: {uniform: [0.95, 1.0], size: 4}          # reachable rotor speed (battery, motor)
  vehicle.tau_motor: {uniform: [-0.2, 0.2], mode: rel}        # motor time constant
  sim.gyro_noise_std: {uniform: [0.5, 1.5], mode: scale}
  sim.gyro_bias_std: {uniform: [0.5, 1.5], mode: scale}
  sim.accel_noise_std: {uniform: [0.5, 1.5], mode: scale}
  sim.accel_bias_std: {uniform: [0.5, 1.5], mode: scale}
  sim.vicon_pos_noise_m: {uniform: [0.5, 2.0], mode: scale}
  sim.vicon_latency_s: {uniform: [0.03, 0.06]}
  wind.speed: {uniform: [0.0, 0.5]}                           # indoor draught (m/s)
  wind.from_deg: {uniform: [0.0, 360.0]}
  sim.turbulence_sigma: {uniform: [0.0, 0.1], size: 3}
  init.position: {normal: [0.0, 0.02], size: 3}               # m, NED
  init.attitude: {normal: [0.0, 0.02], size: 3}               # rad
  init.rate: {normal: [0.0, 0.05], size: 3}                   # rad/s
