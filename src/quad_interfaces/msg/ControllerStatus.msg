# Status of a controller node (position or rate), published at a reduced rate.
uint8 STATE_DISARMED=0
uint8 STATE_ARMED=1           # normal closed-loop flight
uint8 STATE_FALLBACK_HOVER=2  # an input went stale or invalid: level hover on the last good estimate
uint8 STATE_DESCENT=3         # controlled descent after the fallback timeout
uint8 STATE_LANDED=4          # on the ground after a descent, motors idle

std_msgs/Header header
string node                   # position_controller | rate_controller
string design                 # b2 | b1g | b1e | a | g1 | g2 | h
uint8 state

bool sat_roll_pitch           # allocation limited L/M (priority 1, eq. 5.2)
bool sat_thrust               # allocation limited T (priority 2, eq. 5.3)
bool sat_yaw                  # allocation limited N (priority 3, eq. 5.4)
bool sat_rates                # commanded rates hit the rate limit

geometry_msgs/Vector3 pseudo_control        # position loop: jerk-level pseudo-control (m/s^3, map ENU); rate loop: omega_dot_b (rad/s^2, FLU)
geometry_msgs/Vector3 angular_accel_cmd     # omega_dot_d sent to the inertial decoupling, FLU (rad/s^2)
float64 thrust                               # thrust demand (N)

bool l1_enabled
geometry_msgs/Vector3 l1_estimate           # L1 uncertainty estimate Delta f_omega hat (eq. 7.7), FLU (rad/s^2)
geometry_msgs/Vector3 l1_adaptive           # filtered adaptive command omega_dot_a (eq. 7.8), FLU (rad/s^2)
geometry_msgs/Vector3 l1_predictor_error    # omega_hat - omega (eq. 7.6), FLU (rad/s)

uint32 rejected_inputs        # messages rejected (NaN, bad length, bad frame, ...)
uint32 stale_events           # number of times an input went stale
float64 loop_rate_hz          # measured control-loop rate
string message
