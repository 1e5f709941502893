# Health and innovation report of an estimator (AHRS, position observer, EKF).
uint8 HEALTH_OK=0
uint8 HEALTH_DEGRADED=1       # running, some measurements rejected or noisy
uint8 HEALTH_COASTING=2       # an aiding sensor (vision, GPS) is missing: prediction only, covariance growing
uint8 HEALTH_FAILED=3         # not usable (not initialised, diverged)

std_msgs/Header header
string estimator              # ahrs | position_observer | ekf
uint8 health

string[] innovation_names     # e.g. vision_x, vision_y, vision_z, acc_x, heading, gps_n, baro
float64[] innovations         # last innovation per name (SI units, map ENU / base_link FLU as named)
float64[] normalized_innovations   # innovation^2 / innovation variance (NIS), same order

uint32 accepted
uint32 rejected_nan           # non-finite values
uint32 rejected_future        # stamped in the future
uint32 rejected_old           # older than the delay buffer
uint32 rejected_gate          # outside the chi-square gate
uint32 rejected_other         # wrong frame, wrong size, out of range

float64 position_std          # sqrt of the largest position variance (m), 0 if not estimated
float64 attitude_std          # sqrt of the largest attitude variance (rad)
float64 last_aiding_age       # seconds since the last accepted aiding measurement
