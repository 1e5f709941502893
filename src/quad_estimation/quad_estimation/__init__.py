"""AHRS, delayed-vision position observer and full-state EKF (thesis §4.2, §8).

Pure-Python cores (no rclpy), W = NED, B = FRD, q_WB scalar first, SI units:

* :class:`~quad_estimation.ahrs_eskf.AhrsEskf` (``AHRS_PARAMS``): quaternion error-state KF,
  thesis §4.2.1 (4.5, 4.14-4.20), with translational-acceleration compensation and guard;
* :class:`~quad_estimation.position_observer.PositionObserver` (``POSITION_OBSERVER_PARAMS``):
  fixed-gain r, v, b_z observer with delayed vision, §8.1.1 (8.6, 8.9), delay modes
  none / thesis / replay;
* :func:`~quad_estimation.observer_gains.design_gains`: Table 8.2 from (w_a, w_b, v);
* :class:`~quad_estimation.ekf_full.FullStateEkf` (``EKF_PARAMS``): 12/15(+3)-state EKF,
  §4.2.3 / §8.2, GPS/baro/magnetometer/vision by arrival, gating and bounded recovery;
* :class:`~quad_estimation.health.EstimatorHealth`: shared health flag and counters;
* :class:`~quad_estimation.delay_buffer.DelayBuffer`: state/input history for delayed samples;
* :class:`~quad_estimation.motion_alignment.MotionAlignment`: start on a moving vehicle (r, v, q from
  the IMU and the first vision fixes);
* :class:`~quad_estimation.navigation.Navigation`: the estimators with start-up, routing and
  re-initialisation, composed as the nodes are (AttitudeEstimation, PositionEstimation, GpsNavigation).
"""
from .ahrs_eskf import AHRS_PARAMS, AhrsEskf
from .delay_buffer import DelayBuffer, stamp_rejection
from .ekf_full import EKF_PARAMS, FullStateEkf
from .health import COASTING, DEGRADED, FAILED, HEALTH_CODES, OK, EstimatorHealth
from .observer_gains import PROFILES, TABLE_8_2, design_gains, profile_gains
from .motion_alignment import MotionAlignment
from .navigation import (AttitudeEstimation, AttitudeOutput, GpsNavigation, NavEstimate, Navigation,
                         PositionEstimation)
from .position_observer import POSITION_OBSERVER_PARAMS, PositionObserver

__all__ = ["AHRS_PARAMS", "AhrsEskf", "DelayBuffer", "stamp_rejection", "EKF_PARAMS", "FullStateEkf",
           "OK", "DEGRADED", "COASTING", "FAILED", "HEALTH_CODES", "EstimatorHealth", "PROFILES", "TABLE_8_2",
           "design_gains", "profile_gains", "POSITION_OBSERVER_PARAMS", "PositionObserver", "MotionAlignment",
           "Navigation", "NavEstimate", "AttitudeOutput", "AttitudeEstimation", "PositionEstimation", "GpsNavigation"]
