# Output of the 4th-order position reference model (thesis §6.3, eqs. 6.103-6.118).
# All vectors in the world frame given by header.frame_id (map, ENU, REP-103); SI units.
# The states are consistent: integrating snap reproduces jerk, acceleration, velocity, position.
std_msgs/Header header

geometry_msgs/Vector3 position       # m
geometry_msgs/Vector3 velocity       # m/s
geometry_msgs/Vector3 acceleration   # m/s^2 (kinematic, gravity not included)
geometry_msgs/Vector3 jerk           # m/s^3
geometry_msgs/Vector3 snap           # m/s^4

float64 yaw                # heading about map +z (ENU, counter-clockwise from east), rad
float64 yaw_rate           # rad/s
float64 yaw_acceleration   # rad/s^2

bool saturated             # a nonlinear limit (speed, thrust, tilt, rate, angular acceleration) is active
bool hedging               # pseudo-control hedging is slowing the reference
