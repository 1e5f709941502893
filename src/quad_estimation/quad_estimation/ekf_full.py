"""Full-state error-state EKF for the GPS system (thesis §4.2.3, §8.2).

Nominal state (W = NED, B = FRD): position ``r``, velocity ``v``, attitude ``q_WB``,
accelerometer bias ``b_a`` and, optionally, gyro bias ``b_g``. Error state (12, or 15 with
``estimate_gyro_bias``): ``[dr, dv, dPsi, db_a (, db_g)]`` (thesis §4.2.3), ``dPsi`` the
world-frame attitude error of (4.7)/(4.11).

Time update (combining 4.3/4.5 and 4.21, sign of 4.35: true = measured + bias)::

    r_dot = v,   v_dot = M_W~B (f~_B + b_a) + g_W,   q_dot = 1/2 Xi(q) (omega~ - b_g)

Error model (4.36)/(4.37) with the docs/thesis.md E-08 correction (``M_W~B`` in the noise
block of the velocity row)::

    dr_dot = dv
    dv_dot = -[f~_W x] dPsi + M_W~B db_a + M_W~B n_a
    dPsi_dot = -M_W~B db_g + M_W~B n_g          (4.14; the b_g column only with the option)
    db_a_dot = n_ba,  db_g_dot = n_bg

Covariance (2.100)-(2.102): ``Phi = I + F T + F^2 T^2 / 2`` over ``cov_decimation`` IMU
samples (``f~_W`` averaged over them), ``P = Phi P Phi^T + Q_d`` with isotropic noise (so
``M Q M^T = Q``).

Measurement updates, each triggered by arrival (§8.2 "data flag"), against the nominal
state *buffered at the capture time* (delay handling as in the observer: ``delay_mode``
'none' = current state, 'thesis' = buffered residual with the correction applied now
(8.8), 'replay' = correction injected at the capture time and the stored IMU inputs
re-propagated):

* GPS (5 Hz) ``lat, lon, alt`` -> local W about ``origin`` (``quad_common.geodesy``),
  ``H = [I 0 0 0]``; GPS velocity ``H = [0 I 0 0]`` (joint 6-dof update);
* barometer ``h = -z``: ``H = [0 0 -1 0...]`` (ISA altitude, auto-zeroed on the first sample);
* magnetometer heading ``H = [0_8 1 0...]`` (analogous to 4.20);
* vision position (and heading), optional, as GPS.

Beyond the thesis (task issue; the thesis notes, §4.2.3, that after a GPS dropout the EKF
"would respond with large corrections" that upset attitude):

* chi-square innovation gating (``gate_prob``), rejections counted; after
  ``gate_reset_count`` consecutive rejected fixes the next one is accepted (re-acquisition);
* bounded re-convergence: during ``recovery_s`` after an aiding outage (extended while the
  NIS stays high) fixes are not gated; the position fix (which jumps on re-acquisition) is
  fused as a Schmidt "consider" update that changes only position, velocity and GPS error,
  its position step bounded to ``recovery_pos_rate`` (the position slews to the new fix); the velocity fix is
  fused with R inflated so that the NIS stays at the ``recovery_prob`` quantile and its
  attitude correction bounded to ``max_att_step_deg`` by scaling the attitude rows of the
  gain. The same window follows a long run of gated fixes (re-acquisition). The covariance update
  uses the Joseph form, which is valid for any gain, so the covariance stays consistent.

NaN, future stamps, stamps older than the history, out-of-order and duplicate samples are
rejected and counted in :attr:`health`; without GPS (and vision) the filter coasts with a
growing covariance and the flag COASTING. Outputs: :attr:`r`, :attr:`v`, :attr:`q`,
:attr:`accel_bias`, :attr:`gyro_bias`, :attr:`P`, :meth:`nav_state`.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.special import gammaincinv

from quad_common.geodesy import altitude_from_pressure, geodetic_to_ned
from quad_common.params import ParamSpec, validate
from quad_common.rotations import G0, wrap_pi, yaw_from_quat
from quad_common.types import NavState

from . import health as H
from .health import MAX_ACCEL, MAX_GYRO  # inputs beyond these are rejected before they reach the state
from .delay_buffer import BufferedState, DelayBuffer, stamp_rejection
from .float_kernels import dcm_f, pv_step_f, quat_inject_f, quat_step_exact_f, quat_step_thesis_f

EKF_PARAMS = [
    ParamSpec("estimate_gyro_bias", False, "add the gyro bias (3 error states -> 15) to the thesis's 12"),
    ParamSpec("integrator", "thesis", "attitude propagation, as the AHRS", choices=("thesis", "exact")),
    ParamSpec("k_norm", 50.0, "norm feedback gain of eq. 4.5 (1/s)", 0.0, 1e4),
    ParamSpec("accel_noise", 0.1, "accelerometer white-noise density (m/s^2/sqrt(Hz))", 1e-6, 100.0),
    ParamSpec("gyro_noise", 0.003, "gyro white-noise density (rad/s/sqrt(Hz))", 1e-7, 1.0),
    ParamSpec("accel_bias_walk", 1e-3, "accelerometer bias random walk (m/s^2/sqrt(s))", 0.0, 10.0),
    ParamSpec("gyro_bias_walk", 1e-4, "gyro bias random walk (rad/s/sqrt(s))", 0.0, 1.0),
    ParamSpec("init_pos_std", 5.0, "initial position std (m)", 1e-4, 1e5),
    ParamSpec("init_vel_std", 1.0, "initial velocity std (m/s)", 1e-4, 1e3),
    ParamSpec("init_att_std_deg", 5.0, "initial roll/pitch std (deg)", 1e-3, 180.0),
    ParamSpec("init_yaw_std_deg", 20.0, "initial yaw std (deg)", 1e-3, 180.0),
    ParamSpec("init_accel_bias_std", 0.2, "initial accelerometer bias std (m/s^2)", 0.0, 10.0),
    ParamSpec("init_gyro_bias_std", 0.01, "initial gyro bias std (rad/s)", 0.0, 1.0),
    ParamSpec("gps_pos_std", [3.0, 3.0, 5.0], "GPS position std N, E, D (m) when the fix has no accuracy",
              1e-3, 1e4),
    ParamSpec("gps_error_states", False, "model the slowly varying GPS position error as a first-order "
              "Gauss-Markov process (3 more error states); the fix's accuracy then splits into this "
              "correlated part and the white part gps_white_std"),
    ParamSpec("gps_gm_sigma", [2.0, 2.0, 4.0], "std of the correlated GPS error N, E, D (m)", 1e-3, 1e4),
    ParamSpec("gps_gm_tau", 30.0, "correlation time of the GPS error (s)", 0.1, 1e6),
    ParamSpec("gps_white_std", [0.3, 0.3, 0.6], "white GPS position noise N, E, D (m) with gps_error_states",
              1e-3, 1e4),
    ParamSpec("gps_vel_std", 0.2, "GPS velocity std (m/s)", 1e-3, 100.0),
    ParamSpec("use_gps_accuracy", True, "use the fix's h_acc/v_acc as position std when present"),
    ParamSpec("use_gps_velocity", True, "fuse the GPS velocity"),
    ParamSpec("origin", [48.2656, 11.6708, 480.0], "local world origin lat (deg), lon (deg), alt (m); default "
              "= the simulator's gps_origin (Garching)", -1e4, 1e5),
    ParamSpec("origin_from_first_fix", False, "set the origin from the first valid GPS fix"),
    ParamSpec("baro_std", 0.5, "barometric altitude std (m)", 1e-3, 1e3),
    ParamSpec("baro_auto_zero", True, "zero the barometer on its first sample against the current altitude "
              "estimate (assumes the initial altitude is known, e.g. at take-off)"),
    ParamSpec("baro_ref_alt", 0.0, "ISA pressure altitude of the W origin (m) when not auto-zeroed", -1e3, 1e5),
    ParamSpec("mag_std", 0.05, "magnetometer heading std (rad)", 1e-5, 10.0),
    ParamSpec("mag_declination_deg", 0.0, "azimuth of the horizontal field in W (deg)", -180.0, 180.0),
    ParamSpec("mag_min_horizontal", 0.1, "reject a magnetometer sample whose horizontal part is below this "
              "fraction of its norm", 0.0, 1.0),
    ParamSpec("vision_pos_std", 0.01, "vision position std (m)", 1e-5, 100.0),
    ParamSpec("vision_yaw_std", 0.01, "vision heading std (rad)", 1e-5, 10.0),
    ParamSpec("delay_mode", "replay", "delayed-measurement handling: 'none' | 'thesis' | 'replay'",
              choices=("none", "thesis", "replay")),
    ParamSpec("gate_prob", 0.9999, "chi-square gate quantile for every update", 0.5, 1.0 - 1e-12),
    ParamSpec("gate_reset_count", 15, "consecutive gated fixes after which the next is accepted (inflated R)",
              1, 10**6),
    ParamSpec("outage_s", 1.0, "no accepted GPS/vision for this long is an outage (COASTING) (s)", 0.01, 1e6),
    ParamSpec("recovery_s", 5.0, "bounded re-convergence window after an outage (s); it is extended "
              "while the aiding NIS still exceeds the recovery quantile", 0.0, 1e6),
    ParamSpec("recovery_prob", 0.95, "during recovery R is inflated so the NIS stays below this quantile",
              0.5, 1.0 - 1e-12),
    ParamSpec("recovery_pos_rate", 2.0, "during recovery the position slews to the fix at most this fast "
              "(m/s)", 0.01, 1e4),
    ParamSpec("max_att_step_deg", 0.1, "largest attitude correction of one position/velocity update during "
              "the recovery window (deg); 0 disables", 0.0, 180.0),
    ParamSpec("cov_decimation", 2, "propagate the covariance every N IMU samples", 1, 1000),
    ParamSpec("history_s", 0.5, "state/input history for delayed measurements (s)", 0.0, 10.0),
    ParamSpec("imu_dt", 0.001, "nominal IMU period (s)", 1e-5, 1.0),
    ParamSpec("max_dt", 0.05, "largest IMU gap integrated in one step (s)", 1e-4, 1.0),
    ParamSpec("future_tol_s", 0.002, "tolerance on stamps later than the filter time (s)", 0.0, 1.0),
    ParamSpec("gyro_range_dps", 400.0, "gyro range (deg/s); saturation grows the attitude variance", 1.0, 1e5),
    ParamSpec("sat_rate_err", 1.0, "assumed rate error while the gyro is saturated (rad/s)", 0.0, 100.0),
    ParamSpec("fail_pos_std", 100.0, "position std (m) above which the health is FAILED", 1e-3, 1e7),
]



#: largest GPS accuracy (std, m) taken from a fix; beyond it (or negative, NaN) the configured std is used
MAX_GPS_ACC_M = 1e4


P_CAP = 1e12   # variance a covariance overflow restarts at, per state (SI units squared)


def gps_accuracy(cov) -> tuple:
    """(h_acc_m, v_acc_m) from a NavSatFix position covariance (3x3, ENU, m^2), or None for each part
    that is missing or unusable: a negative, non-finite or absurd (> MAX_GPS_ACC_M^2) variance never
    reaches ``sqrt`` (the fuzz campaign's math-domain error) or the filter's R."""
    if cov is None:
        return None, None
    try:
        e, n, u = float(cov[0][0]), float(cov[1][1]), float(cov[2][2])
    except (TypeError, IndexError, ValueError):
        return None, None
    lim = MAX_GPS_ACC_M ** 2
    h = math.sqrt(max(e, n)) if (0.0 <= e <= lim and 0.0 <= n <= lim) else None
    v = math.sqrt(u) if 0.0 <= u <= lim else None
    return h, v


def _chi2_ppf(prob: float, dof: int) -> float:
    """Chi-square quantile (scipy.special only; scipy.stats takes ~1 s to import)."""
    return 2.0 * float(gammaincinv(0.5 * dof, prob))


class FullStateEkf(BufferedState):
    """12/15-state error-state EKF (thesis §4.2.3), measurement updates by arrival (§8.2)."""

    sensors = ("imu", "gps", "baro", "mag", "vision")
    aiding = ("gps", "vision")

    def __init__(self, params: dict | None = None, r0=None, v0=None, q0=None, t0: float | None = None,
                 accel_bias=None, gyro_bias=None):
        p = validate(EKF_PARAMS, params or {})
        self.params = p
        self._bg_on = p["estimate_gyro_bias"]
        self._gm_on = p["gps_error_states"]
        n = 12
        self._ebg = n if self._bg_on else None
        n += 3 if self._bg_on else 0
        self._egm = n if self._gm_on else None
        n += 3 if self._gm_on else 0
        self.n = n
        self._gm_a = 1.0 / p["gps_gm_tau"]
        self._exact = p["integrator"] == "exact"
        self._k_norm = min(p["k_norm"], 0.9 / p["imu_dt"])
        self._mode = p["delay_mode"]
        self._decl = math.radians(p["mag_declination_deg"])
        self._max_step = math.radians(p["max_att_step_deg"])
        self._sat_lim = math.radians(p["gyro_range_dps"]) * 0.98
        self._gates = {d: _chi2_ppf(p["gate_prob"], d) for d in range(1, 7)}
        self._rec_nis = {d: _chi2_ppf(p["recovery_prob"], d) for d in range(1, 7)}
        cap = int(math.ceil(p["history_s"] / p["imu_dt"])) + 2
        self._hist = DelayBuffer(max(cap, 2))
        self.health = H.EstimatorHealth("ekf", self.sensors)
        self.origin = tuple(p["origin"])
        self.reset(r0, v0, q0, t0, accel_bias, gyro_bias)

    # ------------------------------------------------------------------ state
    def reset(self, r0=None, v0=None, q0=None, t0: float | None = None, accel_bias=None, gyro_bias=None) -> None:
        """Initial state and covariance; ``gyro_bias`` e.g. from the start-up calibration at rest."""
        r = (0.0, 0.0, 0.0) if r0 is None else tuple(float(x) for x in r0)
        v = (0.0, 0.0, 0.0) if v0 is None else tuple(float(x) for x in v0)
        q = (1.0, 0.0, 0.0, 0.0) if q0 is None else tuple(float(x) for x in q0)
        nq = math.sqrt(sum(x * x for x in q))
        if not (nq > 1e-9):
            raise ValueError("FullStateEkf.reset: invalid quaternion")
        q = tuple(x / nq for x in q)
        ba = (0.0, 0.0, 0.0) if accel_bias is None else tuple(float(x) for x in accel_bias)
        bg = (0.0, 0.0, 0.0) if gyro_bias is None else tuple(float(x) for x in gyro_bias)
        x = r + v + q + ba + bg + (0.0, 0.0, 0.0)
        if not all(math.isfinite(e) for e in x):
            raise ValueError("FullStateEkf.reset: non-finite state")
        self._x = x
        self._u = (0.0,) * 6
        self._f = (0.0, 0.0, -G0)
        p = self.params
        d = [p["init_pos_std"] ** 2] * 3 + [p["init_vel_std"] ** 2] * 3 \
            + [math.radians(p["init_att_std_deg"]) ** 2] * 2 + [math.radians(p["init_yaw_std_deg"]) ** 2] \
            + [p["init_accel_bias_std"] ** 2] * 3
        if self._bg_on:
            d += [p["init_gyro_bias_std"] ** 2] * 3
        if self._gm_on:
            d += [s * s for s in p["gps_gm_sigma"]]
        self._P = np.diag(d)
        self._t = None if t0 is None else float(t0)
        self._cov_T = 0.0
        self._cov_f = [0.0, 0.0, 0.0]
        self._cov_n = 0
        self._sat_T = 0.0
        self._baro_ref = None if p["baro_auto_zero"] else p["baro_ref_alt"]
        self._last_stamp: dict = {}
        self._t_aid = -math.inf
        self._aided_once = False
        self._recover_until = -math.inf
        self._gated_run: dict = {}
        self._degraded_until = -math.inf
        self._degraded_reason = ""
        self._origin_set = not p["origin_from_first_fix"]
        self._restart_history()

    @property
    def q(self) -> np.ndarray:
        return np.array(self._x[6:10])

    @property
    def q_tuple(self) -> tuple:
        return self._x[6:10]

    @property
    def accel_bias(self) -> np.ndarray:
        return np.array(self._x[10:13])

    @property
    def gyro_bias(self) -> np.ndarray:
        return np.array(self._x[13:16])

    @property
    def gps_error(self) -> np.ndarray:
        """Estimated correlated GPS position error (W, m); zero without ``gps_error_states``."""
        return np.array(self._x[16:19])

    @property
    def P(self) -> np.ndarray:
        self._propagate_cov()
        return self._P.copy()

    @property
    def accel_world(self) -> tuple:
        """Translational acceleration of the last step, M (f + b_a) + g_W (for the AHRS compensation)."""
        u = self._u
        return (u[3], u[4], u[5])

    def nav_state(self) -> NavState:
        """Estimate as a NavState: r, v, q, bias-corrected rates and specific force of the last sample."""
        x, u = self._x, self._u
        return NavState(r=np.array(x[0:3]), v=np.array(x[3:6]), q=np.array(x[6:10]),
                        omega=np.array(u[0:3]), f_b=np.array(self._f), t=self.t)

    # ------------------------------------------------------------- propagation
    def _nominal(self, x, gx, gy, gz, fx, fy, fz, dt):
        """One strap-down step; returns (x_new, (f_W, a_W)). The GPS error decays (Gauss-Markov)."""
        r0, r1, r2, v0, v1, v2, q0, q1, q2, q3, a0, a1, a2, b0, b1, b2, e0, e1, e2 = x
        fx += a0
        fy += a1
        fz += a2
        m = dcm_f(q0, q1, q2, q3)
        wx = m[0] * fx + m[1] * fy + m[2] * fz
        wy = m[3] * fx + m[4] * fy + m[5] * fz
        wz = m[6] * fx + m[7] * fy + m[8] * fz
        az = wz + G0
        r0, r1, r2, v0, v1, v2 = pv_step_f(r0, r1, r2, v0, v1, v2, wx, wy, az, dt)
        if self._exact:
            q = quat_step_exact_f(q0, q1, q2, q3, gx - b0, gy - b1, gz - b2, dt)
        else:
            q = quat_step_thesis_f(q0, q1, q2, q3, gx - b0, gy - b1, gz - b2, dt, self._k_norm)
        if e0 != 0.0 or e1 != 0.0 or e2 != 0.0:
            d = 1.0 - dt * self._gm_a
            e0 *= d
            e1 *= d
            e2 *= d
        return (r0, r1, r2, v0, v1, v2) + q + (a0, a1, a2, b0, b1, b2, e0, e1, e2), (wx, wy, wz, az)

    def predict(self, t: float, gyro, accel) -> bool:
        """IMU time update to ``t`` with gyro (rad/s) and accelerometer (m/s^2) samples (B frame)."""
        gx, gy, gz = gyro[0], gyro[1], gyro[2]
        fx, fy, fz = accel[0], accel[1], accel[2]
        isf = math.isfinite
        if not (isf(t) and -MAX_GYRO <= gx <= MAX_GYRO and -MAX_GYRO <= gy <= MAX_GYRO and -MAX_GYRO <= gz <= MAX_GYRO
                and -MAX_ACCEL <= fx <= MAX_ACCEL and -MAX_ACCEL <= fy <= MAX_ACCEL and -MAX_ACCEL <= fz <= MAX_ACCEL):
            return self.health.reject("imu", H.NAN)       # non-finite or far beyond any sensor's range
        if self._t is None:
            self._t = t
            self._hist.push(t, self._x + self._u)
            return True
        dt = t - self._t
        if dt <= 0.0:
            return self.health.reject("imu", H.DUPLICATE if dt == 0.0 else H.OUT_OF_ORDER)
        if dt > self.params["max_dt"]:
            dt = self.params["max_dt"]
        lim = self._sat_lim
        if abs(gx) > lim or abs(gy) > lim or abs(gz) > lim:
            self._sat_T += dt
        x, fw = self._nominal(self._x, gx, gy, gz, fx, fy, fz, dt)
        if not isf(sum(x)):          # never let an inf/NaN into the state (the sum overflows first)
            return self.health.reject("imu", H.NAN)
        self._x = x
        self._u = (gx - x[13], gy - x[14], gz - x[15], fw[0], fw[1], fw[3])
        self._f = (fx + x[10], fy + x[11], fz + x[12])
        self._t = t
        c = self._cov_f
        c[0] += fw[0] * dt
        c[1] += fw[1] * dt
        c[2] += fw[2] * dt
        self._cov_T += dt
        self._cov_n += 1
        if self._cov_n >= self.params["cov_decimation"]:
            self._propagate_cov()
        self._hist.push(t, x + (gx, gy, gz, fx, fy, fz))
        return True

    def _propagate_cov(self) -> None:
        T = self._cov_T
        if T <= 0.0:
            return
        p, n = self.params, self.n
        fx, fy, fz = (c / T for c in self._cov_f)
        M = np.array(dcm_f(*self._x[6:10])).reshape(3, 3)
        F = np.zeros((n, n))
        F[0:3, 3:6] = np.eye(3)
        F[3:6, 6:9] = -np.array([[0.0, -fz, fy], [fz, 0.0, -fx], [-fy, fx, 0.0]])
        F[3:6, 9:12] = M
        if self._bg_on:
            F[6:9, self._ebg:self._ebg + 3] = -M
        if self._gm_on:
            j = self._egm
            F[j:j + 3, j:j + 3] = -self._gm_a * np.eye(3)
        FT = F * T
        Phi = np.eye(n) + FT + 0.5 * (FT @ FT)
        P = Phi @ self._P @ Phi.T
        qa = p["accel_noise"] ** 2
        qg = p["gyro_noise"] ** 2 * T + (p["sat_rate_err"] * self._sat_T) ** 2
        idx = np.arange(3)
        P[idx, idx] += qa * T ** 3 / 3.0
        P[idx, idx + 3] += qa * T * T / 2.0
        P[idx + 3, idx] += qa * T * T / 2.0
        P[idx + 3, idx + 3] += qa * T
        P[idx + 6, idx + 6] += qg
        P[idx + 9, idx + 9] += p["accel_bias_walk"] ** 2 * T
        if self._bg_on:
            P[idx + self._ebg, idx + self._ebg] += p["gyro_bias_walk"] ** 2 * T
        if self._gm_on:
            j = self._egm
            for k in range(3):
                P[j + k, j + k] += 2.0 * self._gm_a * p["gps_gm_sigma"][k] ** 2 * T
        if not np.isfinite(P).all():
            # overflow (a state driven to absurd values by inputs at the edge of the accepted range): the
            # covariance restarts uncorrelated at P_CAP per state ("nothing known"), counted as a guard
            P = np.eye(n) * P_CAP
            self.health.reject("imu", H.GUARD)
            self._degrade("covariance overflow: restarted at its cap")
        self._P = 0.5 * (P + P.T)
        self._cov_T = 0.0
        self._cov_f = [0.0, 0.0, 0.0]
        self._cov_n = 0
        self._sat_T = 0.0

    # ----------------------------------------------------------------- updates
    def _lookup(self, sensor: str, t_capture: float):
        """Stamp checks and the buffered nominal at t_capture: returns (i, x_c) or None (rejected)."""
        if self._t is None:
            self.health.reject(sensor, H.TOO_OLD)
            return None
        why = stamp_rejection(t_capture, self._t, self._hist.oldest_t, self._last_stamp.get(sensor),
                              self.params["future_tol_s"])
        if why is not None:
            self.health.reject(sensor, why)
            return None
        if self._mode == "none":
            return len(self._hist) - 1, self._x
        # position/velocity interpolated (attitude and biases: the nearest earlier entry)
        i, x = self._hist.state_at(min(t_capture, self._t), 19, 6)
        if x is None:          # before the history (it restarted after the stamp check's oldest entry)
            self.health.reject(sensor, H.TOO_OLD)
            return None
        return i, x

    def _check_outage(self) -> bool:
        """Start the recovery window if this aiding sample ends an outage; True while recovering."""
        if self._aided_once and self._t - self._t_aid > self.params["outage_s"]:
            self._recover_until = self._t + self.params["recovery_s"]     # first fix after an outage
            if self._gm_on:
                self._reset_gps_error()      # re-acquisition: the receiver's error is re-drawn
        return self._t < self._recover_until

    def _update(self, sensor: str, t_capture: float, i: int, y, Hm, R, aiding: bool, only=None,
                pos_step: float | None = None) -> bool:
        """Gated Kalman update (Joseph form); y innovation, Hm (m x n), R (m x m).

        ``only``: error-state indices this update may change (the others get a zero gain row, a
        Schmidt "consider" update); None = all. ``pos_step``: bound on the position correction
        (the gain is scaled, not R inflated).
        """
        self._propagate_cov()
        P = self._P
        m = len(y)
        y = np.asarray(y, dtype=float)
        if not (np.isfinite(y).all() and np.isfinite(R).all()):
            return self.health.reject(sensor, H.NAN)
        PHt = P @ Hm.T
        S = Hm @ PHt + R
        try:
            Si = np.linalg.inv(S)
        except np.linalg.LinAlgError:
            return self.health.reject(sensor, H.GATED)
        with np.errstate(over="ignore", invalid="ignore"):     # a huge innovation overflows: rejected below
            nis = float(y @ Si @ y)
        if not math.isfinite(nis):
            return self.health.reject(sensor, H.NAN)
        recovering = aiding and self._t < self._recover_until
        if nis > self._gates[m] and not recovering:
            run = self._gated_run.get(sensor, 0) + 1
            self._gated_run[sensor] = run
            if run < self.params["gate_reset_count"]:
                self._degrade(f"{sensor} gated")
                return self.health.reject(sensor, H.GATED, y, nis)
            # persistent disagreement: re-acquire through a bounded re-convergence window
            recovering = True
            self._recover_until = self._t + self.params["recovery_s"]
        self._gated_run[sensor] = 0
        if recovering or nis > self._gates[m]:
            # bounded re-convergence: R inflated so that the NIS stays at the recovery quantile
            lim = self._rec_nis[m]
            if nis > lim:
                if pos_step is None:
                    R = R * (nis / lim)
                    S = Hm @ PHt + R
                    Si = np.linalg.inv(S)
                if aiding:      # still re-converging: keep the bounded mode for another second
                    recovering = True
                    self._recover_until = max(self._recover_until, self._t + 1.0)
        K = PHt @ Si
        if only is not None:
            mask = np.ones(self.n, dtype=bool)
            mask[only] = False
            K[mask, :] = 0.0
        dx = K @ y
        if recovering and self._max_step > 0.0:
            ang = math.sqrt(float(dx[6:9] @ dx[6:9]))
            if ang > self._max_step:
                s = self._max_step / ang
                K[6:9] *= s
                dx[6:9] *= s
                self._degrade("attitude correction bounded")
        if pos_step is not None:
            step = math.sqrt(float(dx[0:3] @ dx[0:3]))
            if step > pos_step:
                K *= pos_step / step        # only position, velocity (and GPS-error) rows are non-zero
                dx *= pos_step / step
                self._degrade("position slew bounded")
        A = np.eye(self.n) - K @ Hm
        P = A @ P @ A.T + K @ R @ K.T
        if not (np.isfinite(dx).all() and np.isfinite(P).all()) or float(np.diagonal(P).min()) < 0.0:
            # overflow, or round-off that left the covariance indefinite (a negative variance: measurement
            # and state scales 1e300 apart): the update is refused, state and P unchanged
            return self.health.reject(sensor, H.NAN)
        self._P = 0.5 * (P + P.T)
        # during recovery the correction is applied at the current time (no replay), so the bound
        # on the attitude step holds exactly for the estimate the controller sees
        self._inject(i, dx, replay=not recovering)
        self._last_stamp[sensor] = t_capture
        if aiding:
            self._t_aid = self._t
            self._aided_once = True
        self.health.accept(sensor, self._t, y, nis)
        return True

    def _degrade(self, reason: str) -> None:
        self._degraded_until = self._t + 1.0
        self._degraded_reason = reason

    def _add(self, x, dx):
        q = quat_inject_f(x[6], x[7], x[8], x[9], float(dx[6]), float(dx[7]), float(dx[8]))
        ba = (x[10] + dx[9], x[11] + dx[10], x[12] + dx[11])
        j = self._ebg
        bg = (x[13] + dx[j], x[14] + dx[j + 1], x[15] + dx[j + 2]) if j is not None else x[13:16]
        j = self._egm
        gm = (x[16] + dx[j], x[17] + dx[j + 1], x[18] + dx[j + 2]) if j is not None else x[16:19]
        return tuple(float(x[j] + dx[j]) for j in range(6)) + q + tuple(float(b) for b in ba + bg + gm)

    def _inject(self, i: int, dx, replay: bool = True) -> None:
        if not replay or self._mode != "replay" or i >= len(self._hist) - 1:
            self._x = self._add(self._x, dx)
            return
        buf = self._hist
        ent = buf.at(i)
        x = self._add(ent[:19], dx)
        rows = [(i, x + ent[19:25])]
        t_prev = buf.t_at(i)
        max_dt = self.params["max_dt"]
        for j in range(i + 1, len(buf)):
            tj = buf.t_at(j)
            u = buf.at(j)[19:25]
            # each history step as predict integrated it: an IMU gap clamped to max_dt
            x, fw = self._nominal(x, u[0], u[1], u[2], u[3], u[4], u[5], min(tj - t_prev, max_dt))
            rows.append((j, x + u))
            t_prev = tj
        if not math.isfinite(sum(x)):
            # never let an inf/NaN into the state: the correction is applied at the newest state instead
            self._x = self._add(self._x, dx)
            return
        for j, row in rows:
            buf.set(j, row)
        self._x = x

    # GPS --------------------------------------------------------------------
    def update_gps(self, t_capture: float, lat_deg: float, lon_deg: float, alt_m: float, v_ned=None,
                   h_acc_m: float | None = None, v_acc_m: float | None = None) -> bool:
        """GPS fix (geodetic) captured at t_capture; converted to W about :attr:`origin`."""
        if not (abs(lat_deg) <= 90.0 and math.isfinite(lon_deg) and abs(alt_m) <= 1e6):
            return self.health.reject("gps", H.NAN)
        if not self._origin_set:
            self.origin = (float(lat_deg), float(lon_deg), float(alt_m))
            self._origin_set = True
        r = geodetic_to_ned(lat_deg, lon_deg, alt_m, self.origin)
        return self.update_gps_ned(t_capture, r, v_ned, h_acc_m, v_acc_m)

    def update_gps_ned(self, t_capture: float, r_w, v_w=None, h_acc_m: float | None = None,
                       v_acc_m: float | None = None) -> bool:
        """GPS position (and velocity) already in W (m, m/s)."""
        sensor = "gps"
        p = self.params
        use_v = p["use_gps_velocity"] and v_w is not None and all(math.isfinite(x) for x in v_w)
        if not all(math.isfinite(x) for x in r_w):
            return self.health.reject(sensor, H.NAN)
        found = self._lookup(sensor, t_capture)
        if found is None:
            return False
        i, xc = found
        recovering = self._check_outage()
        if self._gm_on:
            xc = xc[:16] + self._x[16:19] if recovering else xc
        m = 6 if use_v else 3
        Hm = np.zeros((m, self.n))
        Hm[0:3, 0:3] = np.eye(3)
        if self._gm_on:
            j = self._egm
            Hm[0:3, j:j + 3] = np.eye(3)
            sd = list(p["gps_white_std"])
        else:
            sd = list(p["gps_pos_std"])
            if p["use_gps_accuracy"]:
                if h_acc_m is not None and 0.0 < h_acc_m <= MAX_GPS_ACC_M:
                    sd[0] = sd[1] = float(h_acc_m)
                if v_acc_m is not None and 0.0 < v_acc_m <= MAX_GPS_ACC_M:
                    sd[2] = float(v_acc_m)
        y = [r_w[0] - xc[0] - xc[16], r_w[1] - xc[1] - xc[17], r_w[2] - xc[2] - xc[18]]
        rd = [s * s for s in sd]
        if recovering:
            # re-acquisition: the position fix (which may jump) only slews position, velocity and the
            # GPS error (consider update); the velocity fix corrects the rest with a bounded attitude step
            only = [0, 1, 2, 3, 4, 5] + ([self._egm, self._egm + 1, self._egm + 2] if self._gm_on else [])
            dt_fix = min(1.0, max(0.0, t_capture - self._last_stamp.get(sensor, t_capture - 0.2)))
            ok = self._update(sensor, t_capture, i, y, Hm[0:3], np.diag(rd), aiding=True, only=only,
                              pos_step=p["recovery_pos_rate"] * max(dt_fix, 0.02))
            if not (ok and use_v):
                return ok
            Hv = np.zeros((3, self.n))
            Hv[:, 3:6] = np.eye(3)
            yv = [v_w[0] - xc[3], v_w[1] - xc[4], v_w[2] - xc[5]]
            return self._update(sensor, t_capture, i, yv, Hv, np.eye(3) * p["gps_vel_std"] ** 2, aiding=True)
        if use_v:
            Hm[3:6, 3:6] = np.eye(3)
            y += [v_w[0] - xc[3], v_w[1] - xc[4], v_w[2] - xc[5]]
            rd += [p["gps_vel_std"] ** 2] * 3
        return self._update(sensor, t_capture, i, y, Hm, np.diag(rd), aiding=True)

    def _reset_gps_error(self) -> None:
        """Zero the GPS-error estimate (state and history) and reset its covariance to the prior."""
        self._propagate_cov()
        j = self._egm
        P = self._P
        P[j:j + 3, :] = 0.0
        P[:, j:j + 3] = 0.0
        for k, s in enumerate(self.params["gps_gm_sigma"]):
            P[j + k, j + k] = s * s
        self._x = self._x[:16] + (0.0, 0.0, 0.0) + self._x[19:]
        buf = self._hist
        for k in range(len(buf)):
            e = buf.at(k)
            buf.set(k, e[:16] + (0.0, 0.0, 0.0) + e[19:])

    # barometer ----------------------------------------------------------------
    def update_baro(self, t: float, pressure_pa: float) -> bool:
        sensor = "baro"
        if not (1.0 <= pressure_pa <= 1e6):        # non-finite, non-positive or absurd
            return self.health.reject(sensor, H.NAN)
        found = self._lookup(sensor, t)
        if found is None:
            return False
        i, xc = found
        h = altitude_from_pressure(pressure_pa)
        if self._baro_ref is None:
            self._baro_ref = h + xc[2]       # h - h_ref = -z
            self._last_stamp[sensor] = t
            self.health.accept(sensor, self._t, (0.0,), 0.0)
            return True
        y = [(h - self._baro_ref) + xc[2]]
        Hm = np.zeros((1, self.n))
        Hm[0, 2] = -1.0
        return self._update(sensor, t, i, y, Hm, np.array([[self.params["baro_std"] ** 2]]), aiding=False)

    # magnetometer -------------------------------------------------------------
    def update_mag(self, t: float, field_b) -> bool:
        sensor = "mag"
        mx, my, mz = (float(field_b[0]), float(field_b[1]), float(field_b[2]))
        if not all(math.isfinite(x) for x in (mx, my, mz)):
            return self.health.reject(sensor, H.NAN)
        found = self._lookup(sensor, t)
        if found is None:
            return False
        i, xc = found
        m = dcm_f(*xc[6:10])
        wx = m[0] * mx + m[1] * my + m[2] * mz
        wy = m[3] * mx + m[4] * my + m[5] * mz
        if not (math.hypot(wx, wy) > self.params["mag_min_horizontal"] * math.sqrt(mx * mx + my * my + mz * mz)):
            return self.health.reject(sensor, H.GATED)
        y = [wrap_pi(self._decl - math.atan2(wy, wx))]
        Hm = np.zeros((1, self.n))
        Hm[0, 8] = 1.0
        return self._update(sensor, t, i, y, Hm, np.array([[self.params["mag_std"] ** 2]]), aiding=False)

    # vision -------------------------------------------------------------------
    def update_vision(self, t_capture: float, r_w, yaw: float | None = None) -> bool:
        sensor = "vision"
        if not all(math.isfinite(x) for x in r_w) or (yaw is not None and not math.isfinite(yaw)):
            return self.health.reject(sensor, H.NAN)
        found = self._lookup(sensor, t_capture)
        if found is None:
            return False
        i, xc = found
        self._check_outage()
        p = self.params
        m = 3 if yaw is None else 4
        Hm = np.zeros((m, self.n))
        Hm[0:3, 0:3] = np.eye(3)
        y = [r_w[0] - xc[0], r_w[1] - xc[1], r_w[2] - xc[2]]
        rd = [p["vision_pos_std"] ** 2] * 3
        if yaw is not None:
            Hm[3, 8] = 1.0
            y.append(wrap_pi(yaw - yaw_from_quat(xc[6:10])))
            rd.append(p["vision_yaw_std"] ** 2)
        return self._update(sensor, t_capture, i, y, Hm, np.diag(rd), aiding=True)

    # ----------------------------------------------------------------- health
    def refresh_health(self) -> str:
        """FAILED (not initialised / covariance beyond limit), COASTING (no GPS/vision for
        ``outage_s``; entering recovery when it returns), DEGRADED (recent gating, bounded
        corrections or recovery), else OK."""
        h = self.health
        if self._t is None:
            h.set_status(H.FAILED, "not initialised")
            return h.status
        P = self.P
        pos_std = math.sqrt(max(P[0, 0], P[1, 1], P[2, 2], 0.0))      # guard: a variance is never < 0
        age = self._t - self._t_aid
        if pos_std > self.params["fail_pos_std"]:
            h.set_status(H.FAILED, "position covariance beyond limit")
        elif age > self.params["outage_s"]:
            h.set_status(H.COASTING, "no GPS/vision")
        elif self._t < self._recover_until and self._aided_once:
            h.set_status(H.DEGRADED, "re-converging after outage")
        elif self._t < self._degraded_until:
            h.set_status(H.DEGRADED, self._degraded_reason)
        else:
            h.set_status(H.OK)
        return h.status
