# AscTec Hummingbird: ROS 2 parameter file for every node of the stack.
# `/**` holds the vehicle model shared by all nodes; node sections hold node parameters.
# Provenance: [T] thesis, [R] rotorpy 3.0.0 hummingbird_params (UPenn), [U] UZH rpg_quadrotor_control
# Hummingbird model, [D] derived here, [A] assumption (identify on the vehicle).
/**:
  ros__parameters:
    vehicle:
      mass: 0.5                        # kg [R]
      inertia: [3.65e-3, 3.68e-3, 7.03e-3]   # kg m^2 [R]
      cg_offset: [0.0, 0.0, 0.0]       # m, reference point -> CG, FRD [A]
      arm_length: 0.17                 # m [T] (thesis §1.6: 17 cm)
      rotor_layout: plus               # [T] eq. 4.39: 1 front, 2 right, 3 back, 4 left
      k_n: 3.5                         # N per rotor at n = 1 [D] = T_max/4 (thesis 14 N), n = omega/omega_max
      rotor_exponent: 2.0              # F = k_n n^p [D]: n is the physical normalised rotor speed (k_eta omega^2 [R])
      k_m: 0.024416                    # m [D] = k_m/k_eta of [R] = 1.36e-7 / 5.57e-6
      tau_motor: 0.03                  # s [U] (rotorpy's 5 ms is optimistic)
      omega_max: 792.7                 # rad/s [D] = sqrt(3.5 N / 5.57e-6 N/(rad/s)^2 [R])
      thrust_min: 2.0                  # N [T] §5.1
      thrust_max: 14.0                 # N [T] §5.1
      drag_linear: [0.1, 0.1, 0.05]    # N/(m/s) [A] rotor-induced drag; gives a visible f_x at 5 m/s (R-12)
      drag_quadratic: [0.005, 0.005, 0.01]   # N/(m/s)^2 [A]
      gyro_range_dps: 400.0            # deg/s [T] §6.3.2.3
      max_speed: 10.0                  # m/s [T] 10-15 m/s

simulator:
  ros__parameters:
    gps_origin_lat: 48.2656            # Garching [A]; the EKF uses the same origin
    gps_origin_lon: 11.6708
    gps_origin_alt: 480.0

ahrs:
  ros__parameters:
    ahrs:
      estimate_gyro_bias: true         # bias estimated in flight on top of the start-up calibration
      accel_compensation: external     # subtract the observer's/EKF's world acceleration (improvement over §4.2.1)
      estimate_accel_bias: true        # horizontal accelerometer bias, learnt while the heading turns with vision
                                       # (quad_estimation.accel_bias; the thesis §8.1.1 cascade cannot observe it)
      # mag_declination_deg is a property of the flying site, not of the vehicle: config/stack.yaml sets the
      # simulator's site; a real vehicle's bring-up sets its site's value

ekf:
  ros__parameters:
    ekf:
      origin: [48.2656, 11.6708, 480.0]
      estimate_gyro_bias: true         # 15 states: gyro bias added to the thesis's 12
      gps_error_states: true           # + the slowly varying GPS position error (first-order Gauss-Markov)
      init_pos_std: 0.5                # m: the vehicle starts on the take-off pad at the world origin [A]; the
                                       # GPS error at power-up is then observable (it decorrelates in gps_gm_tau)

reference_model:
  ros__parameters:
    omega: 3.0                         # rad/s, all four poles at -omega (6.106) [A]

# position_controller and rate_controller gains: automatic, one design for both nodes (quad_control.gains
# flight_gains): the time-scale candidates lowered until every loop keeps 45 deg of phase and 6 dB of gain
# margin with this vehicle's motor lag, the 1 kHz hold and delay, the accelerometer low-pass, L1's filter
# and the VICON observer (./quad bench margins prints them); gains.l1_omega_c is the L1 filter bandwidth the
# rate loop flies (the l1 block has none). The position block's defaults are the margin-checked choice
# (fz_source complementary, accel_lpf_omega 60 rad/s) [D]. gains.pos_z_candidate xy: the automatic vertical
# bandwidth at most the horizontal one, the thesis vehicle's flight-tested equal bandwidths (the general
# default 'motor' bounds it by the motor lag only) [T]; both nodes hold the gains block.

position_controller:
  ros__parameters:
    gains:
      pos_z_candidate: xy
    position:
      disturbance_rate_gain: 1.0       # the disturbance-force rate fed forward in b2's inversion (6.20), the
                                       # term 6.19 neglects (quad_control.disturbance_rate; 0 = off, the
                                       # thesis's law; off on ground contact) [D]

rate_controller:
  ros__parameters:
    gains:
      pos_z_candidate: xy
    supervisor:
      fallback_hover_time: 3.0         # s: level hover before descending; a node restarted by the bring-up
                                       # (process start 1-2 s, DDS discovery 1-2 s wall) is back within it [A]
