# One step of the state estimate (position observer, EKF, or the simulator's truth): everything the
# position loop, the reference model, the rate loop's supervisor and the AHRS read, in one message on
# the stack's estimate topic `nav_state` (one delivery per step instead of odom + imu/data + accel/world).
# The estimators publish the same estimate as nav_msgs/Odometry on `odom` (and `accel/world`) for tools
# and other consumers (RViz, Foxglove, bags, REP-105).
# Frames as nav_msgs/Odometry: header.frame_id the world frame (map, ENU, REP-103), child_frame_id the
# body (base_link, FLU); SI units.
std_msgs/Header header
string child_frame_id

geometry_msgs/Point position            # m, map
geometry_msgs/Vector3 velocity          # m/s, map (world frame, unlike Odometry's body-frame twist)
geometry_msgs/Quaternion orientation    # base_link in map
geometry_msgs/Vector3 angular_velocity  # rad/s, base_link, gyro bias removed
geometry_msgs/Vector3 specific_force    # m/s^2, base_link: the accelerometer (bias-corrected, averaged)
geometry_msgs/Vector3 acceleration      # m/s^2, map: the estimator's translational acceleration (gravity not included)
bool acceleration_valid                 # false while the estimator is not aided (`acceleration` then unset)

float64 position_std                    # m, largest axis; negative: unknown
float64 velocity_std                    # m/s, largest axis; negative: unknown
