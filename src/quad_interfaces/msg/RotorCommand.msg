# Rotor-speed command to the motor controllers (thesis §5.1; the AscTec FCS_CMD_Bus).
# header.stamp: time of the gyro sample this command was computed from (for latency
# measurement and the simulator's lockstep protocol); header.frame_id: base_link.
std_msgs/Header header

# Normalised rotor speeds n_i = omega_i / omega_max in [0, 1], rotor order 1..4 of the
# vehicle's layout (plus layout: 1 front, 2 right, 3 back, 4 left; thesis eq. 4.39).
# Never NaN: the controllers sanitise before publishing.
float64[4] n

# Demands behind n, for logging only.
float64 thrust                 # total thrust demand T (N, >= 0, along -z of FRD = +z of base_link FLU)
geometry_msgs/Vector3 moment   # moment demand in base_link FLU (N m): x roll, y pitch, z yaw

bool armed                     # false: n is the idle/stop command
