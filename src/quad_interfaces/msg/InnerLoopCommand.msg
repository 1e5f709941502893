# Command from a position controller to the rate controller (AttitudeTarget-style).
# The mode says which fields are used and what the rate controller does (thesis Figs. 6.3, 6.5):
uint8 MODE_RATES=0        # body_rate (+ body_rate_dot feed-forward) + thrust (+ thrust_rate): design b2 (RD3 + RD1, default)
uint8 MODE_GRAVITY=1      # gravity (+ gravity_rate, gravity_accel) + thrust + yaw_rate: design b1 with gravity vector (ch. 5 a/c/d)
uint8 MODE_ATTITUDE=2     # orientation + thrust: design b1 with Euler angles, attitude flight modes
uint8 MODE_ANG_ACCEL=3    # angular_acceleration + thrust: designs a (RD4), g1, g2, h

# header.stamp: time of the estimate used; header.frame_id: base_link
std_msgs/Header header
uint8 mode

geometry_msgs/Vector3 body_rate              # desired body rates, base_link FLU (rad/s)
geometry_msgs/Vector3 body_rate_dot          # feed-forward of the desired rates, FLU (rad/s^2)
float64 thrust                               # total thrust demand T (N)
float64 thrust_rate                          # T_dot demand (N/s), from the dynamic extension

geometry_msgs/Vector3 gravity                # desired gravity vector g_B = M_BW [0,0,g] in FLU (m/s^2) (eq. 4.44)
geometry_msgs/Vector3 gravity_rate           # its first derivative, FLU (m/s^3)
geometry_msgs/Vector3 gravity_accel          # its second derivative, FLU (m/s^4)
float64 yaw_rate                             # desired body yaw rate about FLU z (rad/s) for MODE_GRAVITY

geometry_msgs/Quaternion orientation         # desired attitude map(ENU) <- base_link(FLU), MODE_ATTITUDE
geometry_msgs/Vector3 angular_acceleration   # desired angular acceleration, FLU (rad/s^2), MODE_ANG_ACCEL
