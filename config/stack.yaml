# Which nodes the simulated stack runs, and with which parameters (used by ./quad fly and the
# integration tests through quad_bringup.stack). Every node also gets config/<vehicle>.yaml.
# `profiles` limits a node to some sensor profiles; `${...}` are filled from the command line.
# `resume: true`: the node keeps an in-air restart record (quad_common.resume) when the bring-up restarts
# nodes, so one restarted mid-flight resumes instead of starting as on the ground.
# `nice` is the node's scheduling niceness (negative: served first when the CPU is contended, as a
# flight computer runs its inner loop; the sensor source and the 1 kHz rate loop highest).
# `rt_priority` (1..99, SCHED_FIFO) puts the rate loop above everything else, as a flight computer runs
# its inner loop. Opt-in: applied only with QUAD_RT=1 in the environment (not validated as the default
# by the test suite). Needs root or CAP_SYS_NICE (else a warning, and the niceness holds). Measured in
# real time at speed 1 (bench/ros_loop.py, vehicle hovering): rate loop alone at SCHED_FIFO
# flies (9-10 mm worst) with IMU -> rotor p50 0.42-0.53 ms, p99 3.4-5.8 ms (default: 0.8 / 4.6 ms);
# the simulator too at SCHED_FIFO 50 gave p50 0.50 / p99 1.9-3.1 ms but the outer chain starved and
# the vehicle fell back and landed (3 of 3 runs); every node at SCHED_FIFO starved the position loop.
nodes:
  simulator:
    nice: -10
    package: quad_sim
    executable: simulator
    params: {clock_mode: "${clock}", vision_profile: "${vision}", gps_enabled: "${gps}", seed: "${seed}",
             clock_rate: "${clock_rate}"}
    ready_topics: [imu/data_raw, ground_truth/odom]
  ahrs:
    nice: -5
    package: quad_estimation
    executable: ahrs
    resume: true
    # ahrs.mag_declination_deg / ekf.mag_declination_deg: the simulated site (quad_sim sensors mag_field_ned:
    # declination 3 deg), a site setting rather than a vehicle one
    params: {heading_source: "${heading_source}", vision_profile: "${vision}", imu_queue_depth: "${imu_queue_depth}",
             ahrs.mag_declination_deg: 3.0}
    ready_topics: [imu/data]
  position_observer:
    nice: -5
    package: quad_estimation
    executable: position_observer
    resume: true
    profiles: [vicon, webcam]
    params: {observer.profile: "${sensors}"}
    ready_topics: [odom]
  ekf:
    nice: -5
    package: quad_estimation
    executable: ekf
    profiles: [gps]
    params: {ekf.mag_declination_deg: 3.0}
    ready_topics: [odom]
  reference_model:
    nice: -5
    package: quad_reference
    executable: reference_model
    ready_topics: [reference]
  position_controller:
    nice: -5
    package: quad_control
    executable: position_controller
    params: {design: "${design}"}
    ready_topics: [inner_cmd]
  rate_controller:
    nice: -10
    rt_priority: 49
    package: quad_control
    executable: rate_controller
    resume: true
    params: {l1_enabled: "${l1}", design: "${design}", imu_queue_depth: "${imu_queue_depth}"}
    ready_topics: [rotor_cmd]
# per sensor profile, extra node parameters (the thesis §8.2: GPS needs smaller outer-loop gains)
profile_params:
  # pre-arm: the estimate must have converged (position std, largest axis; measured at rest on the
  # ground: VICON 5 mm, webcam 3.1 cm, GPS EKF 1.9 m)
  # in flight: an estimate above flight_max_pos_std falls back and lands (vision lost for ~2.5 s: the observer
  # coasting passes 1 m; a 2 s dropout, 0.7 m, flies on). GPS: off, the EKF dead-reckons outages by design
  vicon:
    rate_controller: {supervisor.arm_max_pos_std: 0.05, supervisor.flight_max_pos_std: 1.0}
  webcam:
    rate_controller: {supervisor.arm_max_pos_std: 0.2, supervisor.flight_max_pos_std: 1.0}
  gps:
    position_controller: {gains.pos_omega_xy: 1.0, gains.pos_omega_z: 1.5}
    reference_model: {omega: 1.5}
    # the EKF's velocity at rest wanders with the GPS error (0.85 m/s seen before take-off): looser
    rate_controller: {supervisor.arm_max_pos_std: 10.0, supervisor.arm_max_speed: 3.0}
  # webcam: the estimation bench re-designs the observer gains for the simulator's 5 cm webcam noise
  # (observer.gains: design, w_a 0.1, w_b 0.01, v 0.05; ahrs.comp_source_bandwidth 1.48); not yet validated
  # in the closed topic loop, so the stack keeps Table 8.2's gains here
# topics recorded into the run's MCAP bag (besides /diagnostics); the raw sensor topics at every sample,
# so that ./quad replay can run the estimators on the flight again
record:
  - {topic: imu/data_raw, type: sensor_msgs/msg/Imu}
  - {topic: imu/data, type: sensor_msgs/msg/Imu, every: 10}
  - {topic: vision/pose, type: geometry_msgs/msg/PoseStamped}
  - {topic: gps/fix, type: sensor_msgs/msg/NavSatFix}
  - {topic: gps/vel, type: geometry_msgs/msg/TwistStamped}
  - {topic: baro/pressure, type: sensor_msgs/msg/FluidPressure}
  - {topic: mag/field, type: sensor_msgs/msg/MagneticField}
  - {topic: /tf, type: tf2_msgs/msg/TFMessage}
  - {topic: /tf_static, type: tf2_msgs/msg/TFMessage, durability: transient_local}   # latched: mounts sent at start
  - {topic: ground_truth/odom, type: nav_msgs/msg/Odometry}
  - {topic: odom, type: nav_msgs/msg/Odometry, every: 5}
  - {topic: reference, type: quad_interfaces/msg/ReferenceState, every: 5}
  - {topic: inner_cmd, type: quad_interfaces/msg/InnerLoopCommand, every: 5}
  - {topic: rotor_cmd, type: quad_interfaces/msg/RotorCommand, every: 5}
  - {topic: rate_controller/status, type: quad_interfaces/msg/ControllerStatus}
  - {topic: position_controller/status, type: quad_interfaces/msg/ControllerStatus}
  - {topic: ahrs/status, type: quad_interfaces/msg/EstimatorStatus}
  - {topic: position_observer/status, type: quad_interfaces/msg/EstimatorStatus}
  - {topic: ekf/status, type: quad_interfaces/msg/EstimatorStatus}
  - {topic: /diagnostics, type: diagnostic_msgs/msg/DiagnosticArray}   # the nodes' counters (1 Hz): raw IMU samples each estimator received / missed
# Layouts of `./quad fly --link URL` (quad_bringup.vehicle_fly): the parts of the stack a real (or emulated)
# autopilot needs, next to the mavlink_bridge. `nodes` names nodes of the `nodes` section above (their
# package, executable, parameters and readiness topics, with the layout's `params` on top) or gives a
# package and executable of its own. Every layout runs composed in one process unless `--compose` says
# otherwise (companion computers have one or two slow cores). The stack's time is the machine's clock
# (no simulator: use_sim_time false); the bridge maps vehicle time with TIMESYNC.
# `cpu_cores`: the layout's CPU need (cores: CPU seconds of the composed process per second of flight, the
# 2 m circle), measured with ./quad fly --link against sim_vehicle in lockstep (bench/mavlink.py's vehicle
# flights; sim_vehicle's own CPU not included; 2 shared cores, load ~20, so +-30 %); ./quad fly warns before
# take-off when it exceeds the cores this process may run on.
vehicle_layouts:
  # PX4 (OFFBOARD) / ArduPilot (GUIDED, GUID_OPTIONS 8): body rates + thrust, the vehicle's own estimate
  rates_vehicle_estimate:
    autopilots: [px4, ardupilot]
    estimate: vehicle
    cpu_cores: 0.3        # measured 0.26 (ArduPilot), 0.29 (PX4)
    nodes:
      mavlink_bridge:
        package: quad_mavlink
        executable: mavlink_bridge
        nice: -10
        ready_topics: [mavlink/preflight]
        params: {command_mode: rates, odom_topic: odom, nav_state_topic: nav_state, armed_topic: armed,
                 service_namespace: mavlink, imu_rate: 50.0, estimate_rate: 100.0, status_rate: 2.0}
      reference_model: {}
      position_controller: {params: {estimate_timeout: 0.3}}
  # PX4 / ArduPilot rates mode on our own estimators (AHRS + delayed-vision observer, thesis ch. 3-4) fed by
  # the vehicle's IMU and the motion capture on vision/pose (with sim_vehicle: its ATT_POS_MOCAP stand-in)
  rates_own_estimate:
    autopilots: [px4, ardupilot]
    estimate: own
    cpu_cores: 0.7        # measured 0.67 (ArduPilot, 250 Hz SCALED_IMU)
    nodes:
      mavlink_bridge:
        package: quad_mavlink
        executable: mavlink_bridge
        nice: -10
        ready_topics: [mavlink/preflight]
        params: {command_mode: rates, odom_topic: mavlink/odom, nav_state_topic: mavlink/nav_state,
                 armed_topic: armed, service_namespace: mavlink, imu_rate: 250.0, estimate_rate: 10.0,
                 status_rate: 2.0, vision_from_vehicle: true, mocap_rate: 50.0}
      ahrs: {params: {heading_source: vision}}
      position_observer: {params: {observer.profile: vicon}}
      reference_model: {}
      position_controller: {params: {estimate_timeout: 0.3}}
  # the generic / AscTec-style vehicle (sim_vehicle --autopilot generic): our rate loop on the ROS side,
  # normalised rotor speeds out (motors mode), the vehicle's estimate
  motors_vehicle_estimate:
    autopilots: [generic]
    estimate: vehicle
    cpu_cores: 1.2        # measured 1.14 (1 kHz rotor loop across the link)
    nodes:
      mavlink_bridge:
        package: quad_mavlink
        executable: mavlink_bridge
        nice: -10
        ready_topics: [mavlink/preflight]
        params: {command_mode: motors, odom_topic: odom, nav_state_topic: nav_state, attitude_topic: imu/data,
                 armed_topic: mavlink/armed, service_namespace: mavlink, imu_rate: 1000.0, estimate_rate: 100.0}
      reference_model: {}
      position_controller: {params: {estimate_timeout: 0.3}}
      rate_controller: {params: {supervisor.command_timeout: 0.3}}
  motors_own_estimate:
    autopilots: [generic]
    estimate: own
    cpu_cores: 1.6        # not measured: motors_vehicle_estimate + the estimators' share of rates_own_estimate
    nodes:
      mavlink_bridge:
        package: quad_mavlink
        executable: mavlink_bridge
        nice: -10
        ready_topics: [mavlink/preflight]
        params: {command_mode: motors, odom_topic: mavlink/odom, nav_state_topic: mavlink/nav_state,
                 armed_topic: mavlink/armed, service_namespace: mavlink, imu_rate: 1000.0, estimate_rate: 10.0,
                 vision_from_vehicle: true, mocap_rate: 100.0}
      ahrs: {params: {heading_source: vision}}
      position_observer: {params: {observer.profile: vicon}}
      reference_model: {}
      position_controller: {params: {estimate_timeout: 0.3}}
      rate_controller: {params: {supervisor.command_timeout: 0.3}}
