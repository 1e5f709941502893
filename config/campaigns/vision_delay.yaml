# Monte-Carlo campaign of the online vision-delay estimate (quad_estimation.vision_delay): the nominal
# dispersion's lab vehicle, but the VICON fixes are stamped when they arrive (as a ROS driver that stamps
# at reception does), their latency is unknown and different on every run, and the stack is configured
# with the Table 8.1 latency of 40 ms. The estimate starts there and replaces it once the evidence rejects
# it. `./quad bench campaign_delay` flies the same draws three ways (estimated, configured 40 ms only,
# true delay given). Format: docs/campaign.md.
name: vision_delay
description: >-
  Hummingbird, design b2 + L1, VICON stamped at arrival; latency 20-120 ms unknown, configured 40 ms
  (Table 8.1); build tolerances, sensor quality, light draught; no faults.
runs: 200
seed: 3
flight:
  mission: [figure8, circle]
  sensors: vicon
  design: b2
  l1: true
  vehicle: hummingbird
  laps: 2.0                 # two laps: the estimate needs 5-10 s of manoeuvre before it replaces the configured value
failure:
  max_err_m: 0.5
stack:
  position_observer: {vision_delay.initial: 0.04}   # the configured delay: Table 8.1's VICON latency
dispersions:
  sim.vision_stamp: {fixed: arrival}                 # fixes stamped at arrival: the delay behind the stamp is the latency
  sim.vicon_latency_s: {uniform: [0.02, 0.12]}       # camera system + network + driver, unknown to the stack
  vehicle.mass: {normal: [0.0, 0.03], mode: rel}
  vehicle.cg_offset: {normal: [0.0, 0.003], size: 3, mode: add}
  vehicle.inertia: {normal: [0.0, 0.05], size: 3, mode: rel}
  vehicle.arm_length: {normal: [0.0, 0.01], mode: rel}
  rotor.gain: {normal: [1.0, 0.02], size: 4}
  rotor.moment_gain: {normal: [1.0, 0.05], size: 4}
  rotor.speed_limit: {uniform: [0.95, 1.0], size: 4}
  vehicle.tau_motor: {uniform: [-0.2, 0.2], mode: rel}
  sim.gyro_noise_std: {uniform: [0.5, 1.5], mode: scale}
  sim.gyro_bias_std: {uniform: [0.5, 1.5], mode: scale}
  sim.accel_noise_std: {uniform: [0.5, 1.5], mode: scale}
  sim.accel_bias_std: {uniform: [0.5, 1.5], mode: scale}
  sim.vicon_pos_noise_m: {uniform: [0.5, 2.0], mode: scale}
  wind.speed: {uniform: [0.0, 0.5]}
  wind.from_deg: {uniform: [0.0, 360.0]}
  sim.turbulence_sigma: {uniform: [0.0, 0.1], size: 3}
  # no init.* errors: a step of the true attitude that no sensor sees breaks the estimator's gyro frame
  # for the rest of its window (docs/replay.md, "what breaks it"), and a real vehicle's attitude does not step
