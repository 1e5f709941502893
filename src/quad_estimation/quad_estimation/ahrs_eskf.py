"""AHRS: quaternion error-state Kalman filter (thesis §4.2.1, eqs. 4.2-4.20).

Nominal state ``q_WB`` (scalar first, W = NED, B = FRD), propagated with the gyro rates
by eq. (4.5) (with the factor 1/2 of the quaternion kinematics, eq. 4.3) with the norm feedback ``2 k lambda``,
``lambda = 1 - |q|^2`` (4.4), ``k dt < 1``; or, as an option, by the exact exponential map.
Error state ``dPsi = [dPhi, dTheta, dPsi]`` (4.7): attitude of the estimated world frame
relative to the true one, ``M_WB = (I + [dPsi x]) M_W~B`` (4.11); optionally plus the gyro
bias ``b_g`` (B frame, ``omega = omega_meas - b_g``) as the task's "bias estimation" option
(the thesis calibrates it at start-up, §4.2.1).

Error propagation (4.14): ``dPsi_dot = M_W~B d omega`` -> ``F = 0``, ``G = M_W~B``; with the
bias state ``dPsi_dot = -M_W~B db_g``. The gyro noise ``Q_g = sigma_g^2 I`` is isotropic, so
``M Q_g M^T = Q_g`` (continuous PSD). The covariance is propagated
lazily, once before each measurement update, over the accumulated time (exact for the
attitude-only filter; for the bias filter the transition ``[[I, -M T], [0, I]]`` uses the
current ``M``, an error of second order in the rotation between updates).

Accelerometer update (4.15)-(4.19), with the error in the world frame (``dPsi x g_W``, 4.11): the measured
specific force rotated into W~, ``f_W~ = M_W~B f_B``, is compared with the expected specific
force ``s = a_W - g_W``::

    f_W~ - s = [s x] dPsi    ->  rows x, y:  H = [[0, -s_z, s_y], [s_z, 0, -s_x]]

With ``a_W = 0`` (thesis: translational acceleration treated as noise, 4.15) this is
exactly (4.19): ``f_x = g dTheta``, ``f_y = -g dPhi``. The yaw column is dropped unless
``accel_yaw_coupling`` (the thesis corrects heading only from vision / magnetometer).

Improvements over the thesis (task issue), both switchable:

* ``accel_compensation = 'external'``: ``a_W`` is the world translational acceleration known
  from the position observer while it is aided (:attr:`PositionObserver.accel_world_if_aided`, None while
  it coasts: the thesis update then) or the EKF (:attr:`FullStateEkf.accel_world`), i.e. the
  accelerometer is compared with gravity *plus* the known acceleration. In dynamic flight
  (circles, figure-eights) the plain thesis update tilts the estimate towards the
  centripetal acceleration; the compensated one does not. With the observer as the source
  the compensated residual is in effect the observer's correction acceleration, i.e. its
  low-passed (natural frequency sqrt(k2)) and vision-delayed estimate of ``g x dPsi``: the
  cascade becomes a closed loop, so the tilt correction rate is capped at
  ``comp_gain_fraction`` of that bandwidth (else the loop oscillates, e.g. with low webcam
  gains and a gyro-bias state). The x-y accelerometer bias is unobservable in this
  cascade at constant heading (thesis §8.1.1): it sets the tilt error floor (b_xy / g).
* ``estimate_accel_bias``: the horizontal accelerometer bias ``b_x, b_y`` (B) joins the error
  state (module :mod:`~quad_estimation.accel_bias`): the measured specific force is corrected by
  it, its error enters the compensated residual as ``M_W~B db`` (``H`` columns: rows x, y of
  ``M_W~B``, body columns x, y), and it learns only while the heading turns with the compensation
  on (a body-fixed bias then turns against the world-fixed tilt error); else it is frozen at its
  last value.
* ``accel_guard``: R is inflated by the specific-force norm mismatch
  ``| |f_B| - |s| |`` (a signature of unmodelled acceleration that does not depend on the
  attitude estimate, so a wrong initial attitude is not locked out), the update is
  skipped above ``guard_hard``, gated by a chi-square test on the 2-dof innovation, and
  skipped while the gyro is saturated (and ``sat_hold_s`` after), when the attitude
  variance is grown by ``sat_rate_err``. Note that rotor drag makes ``f_x, f_y`` large in
  fast flight, yet at constant velocity ``f_B = -M_BW g_W`` holds exactly, so the guard
  never tests ``f`` against the body z axis.

Heading update (4.20): ``dPsi_3 = wrap(Psi_meas - Psi_hat(t_capture))``, ``H = [0 0 1]``,
from vision (indoors, delayed: compared with the yaw buffered at the capture time plus all
yaw corrections applied since, i.e. the correction carried to now, §8.1.1 / eq. 8.8) or
from the magnetometer (outdoors: tilt-compensated horizontal field, declination
``mag_declination_deg``).

Injection and reset (4.6): ``q <- normalize(dq ⊗ q)``, ``dq = [1, dPsi/2]`` (4.6),
``b_g += db_g``, error state reset to zero.

Rejections (NaN, future stamp, older than the history, out of order, duplicate, outside the
gate) are counted in :attr:`health` (:class:`~quad_estimation.health.EstimatorHealth`);
the filter keeps running. Hot paths (``predict``, ``update_accel``) use Python floats only.
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.params import ParamSpec, validate
from quad_common.rotations import G0, wrap_pi, yaw_from_quat

from . import health as H
from .accel_bias import ACCEL_BIAS_PARAMS, HeadingExcitation, clamp_bias
from .delay_buffer import DelayBuffer, stamp_rejection
from .float_kernels import dcm_f, quat_inject_f, quat_step_exact_f, quat_step_thesis_f

AHRS_PARAMS = [
    ParamSpec("integrator", "thesis", "attitude propagation: 'thesis' = eq. 4.5 (forward Euler, norm "
              "feedback 2k lambda), 'exact' = exponential map", choices=("thesis", "exact")),
    ParamSpec("k_norm", 50.0, "norm feedback gain k of eq. 4.4/4.5 (1/s); k*dt < 1 is enforced", 0.0, 1e4),
    ParamSpec("gyro_noise", 0.003, "gyro white-noise density sigma_g (rad/s/sqrt(Hz)), Q_g = sigma_g^2 I", 1e-7, 1.0),
    ParamSpec("estimate_gyro_bias", False, "add the gyro bias (3 states, B frame) to the error state"),
    ParamSpec("gyro_bias_walk", 2e-4, "gyro bias random-walk density (rad/s/sqrt(s))", 0.0, 1.0),
    ParamSpec("gyro_bias_init_std", 0.005, "initial gyro bias std (rad/s); ~2.5x the 400 deg/h drift (§6.1.4)",
              0.0, 1.0),
    ParamSpec("init_att_std_deg", 30.0, "initial roll/pitch/yaw std (deg)", 0.01, 180.0),
    ParamSpec("accel_compensation", "external", "'external': compare the accelerometer with a_W - g_W, a_W "
              "passed to update_accel (position observer / EKF); 'none': thesis eq. 4.15 (a_W = 0)",
              choices=("external", "none")),
    ParamSpec("accel_std", 30.0, "accelerometer-update noise std per sample without compensation (m/s^2); "
              "large because the unmodelled acceleration is strongly correlated", 1e-4, 1000.0),
    ParamSpec("accel_comp_std", 1.0, "accelerometer-update noise std per sample with a_W compensation (m/s^2)",
              1e-4, 100.0),
    ParamSpec("comp_gain_fraction", 0.2, "with a_w from a source of bandwidth w_a (rad/s, e.g. the observer's "
              "sqrt(k2)), the tilt correction rate is capped at this fraction of w_a: the compensated "
              "residual is that source's low-passed, vision-delayed tilt signal, so a faster AHRS loop "
              "would destabilise the cascade", 0.001, 1.0),
    ParamSpec("comp_source_bandwidth", 5.5, "bandwidth (rad/s) of the a_W source when update_accel is not "
              "given one (the navigation core always passes PositionObserver.accel_world_bandwidth = sqrt(k2): "
              "VICON's sampled design 10.5, Table 8.2 5.5 (VICON) / 3.9 (webcam))", 0.01, 1e4),
    ParamSpec("accel_yaw_coupling", False, "keep the yaw column of H = [s x] (yaw observed from horizontal "
              "acceleration); the thesis corrects yaw only from heading"),
    ParamSpec("accel_guard", True, "guard the accelerometer update (norm-mismatch R inflation, hard skip, "
              "chi-square gate, gyro-saturation skip)"),
    ParamSpec("guard_soft", 0.5, "norm mismatch | |f_B| - |a_W - g_W| | (m/s^2) at which R is doubled", 1e-3, 100.0),
    ParamSpec("guard_hard", 4.0, "norm mismatch (m/s^2) above which the accelerometer update is skipped", 1e-3, 100.0),
    ParamSpec("accel_gate", 25.0, "chi-square gate on the 2-dof accelerometer innovation (NIS)", 1.0, 1e6),
    ParamSpec("gate_reset_count", 300, "consecutive gated accelerometer samples after which the attitude "
              "covariance is re-inflated to its initial value (re-acquisition)", 1, 10**7),
    ParamSpec("gyro_range_dps", 400.0, "gyro measurement range (deg/s), thesis §6.3.2.1", 1.0, 1e5),
    ParamSpec("gyro_sat_fraction", 0.98, "|omega_i| above this fraction of the range counts as saturated", 0.1, 1.0),
    ParamSpec("sat_hold_s", 0.2, "accelerometer updates stay off this long after the gyro left saturation (s)",
              0.0, 10.0),
    ParamSpec("sat_rate_err", 1.0, "assumed rate error while the gyro is saturated (rad/s), grows the variance",
              0.0, 100.0),
    ParamSpec("heading_std_vision", 0.0, "vision heading noise std (rad); 0 = the vision profile's "
              "(observer_gains.PROFILES: VICON 0.01, webcam 0.03; set by the navigation core), 0.01 without one",
              0.0, 10.0),
    ParamSpec("heading_std_mag", 0.05, "magnetometer heading noise std (rad)", 1e-5, 10.0),
    ParamSpec("heading_gate", 25.0, "chi-square gate on the 1-dof heading innovation (NIS)", 1.0, 1e6),
    ParamSpec("heading_gate_reset_count", 50, "consecutive gated heading samples after which the yaw variance "
              "is re-inflated (re-acquisition)", 1, 10**7),
    ParamSpec("mag_declination_deg", 0.0, "magnetic declination: azimuth of the horizontal field in W (deg)",
              -180.0, 180.0),
    ParamSpec("mag_min_horizontal", 0.1, "reject a magnetometer sample whose horizontal part is below this "
              "fraction of its norm", 0.0, 1.0),
    ParamSpec("history_s", 0.3, "delay history for delayed heading measurements (s)", 0.0, 10.0),
    ParamSpec("imu_dt", 0.001, "nominal IMU period (s), sizes the history", 1e-5, 1.0),
    ParamSpec("max_dt", 0.05, "largest IMU gap integrated in one step (s); longer gaps are clamped", 1e-4, 1.0),
    ParamSpec("future_tol_s", 0.002, "tolerance on measurement stamps later than the filter time (s)", 0.0, 1.0),
    ParamSpec("heading_timeout_s", 1.0, "no accepted heading for this long -> COASTING (s)", 0.01, 1e6),
    ParamSpec("accel_timeout_s", 0.5, "no accepted accelerometer update for this long -> DEGRADED (s)", 0.01, 1e6),
    ParamSpec("fail_att_std_deg", 60.0, "attitude std above which the health is FAILED (deg)", 0.1, 360.0),
] + ACCEL_BIAS_PARAMS


class AhrsEskf:
    """Quaternion error-state Kalman filter AHRS (thesis §4.2.1).

    Typical 1 kHz loop::

        ahrs.predict(t, gyro)                       # eq. 4.5
        ahrs.update_accel(accel, obs.accel_world_if_aided, obs.accel_world_bandwidth)   # 4.15-4.19 (+ compensation)
        ahrs.update_heading(t_capture, yaw)          # 4.20, vision (delayed) ...
        ahrs.update_mag(t, field_b)                  # ... or magnetometer
    """

    sensors = ("gyro", "accel", "vision_heading", "mag")

    def __init__(self, params: dict | None = None, q0=None, t0: float | None = None, gyro_bias=None):
        p = validate(AHRS_PARAMS, params or {})
        self.params = p
        self._exact = p["integrator"] == "exact"
        self._k_norm = min(p["k_norm"], 0.9 / p["imu_dt"])
        self._qg = p["gyro_noise"] ** 2
        self._qb = p["gyro_bias_walk"] ** 2
        self._bias_on = p["estimate_gyro_bias"]
        self._abias_on = p["estimate_accel_bias"]
        self._ia = 6 if self._bias_on else 3            # index of b_x in the error state
        self._n = self._ia + (2 if self._abias_on else 0)
        self._qba = p["accel_bias_walk"] ** 2
        self._ba_max = p["accel_bias_max"]
        self._excite = HeadingExcitation(p["accel_bias_window_s"], math.radians(p["accel_bias_min_turn_deg"]))
        self._comp = p["accel_compensation"] == "external"
        self._r_acc = p["accel_std"] ** 2
        self._r_comp = p["accel_comp_std"] ** 2
        self._yaw_coupling = p["accel_yaw_coupling"]
        self._guard = p["accel_guard"]
        self._soft = p["guard_soft"]
        self._hard = p["guard_hard"]
        self._gate_acc = p["accel_gate"]
        self._sat_lim = math.radians(p["gyro_range_dps"]) * p["gyro_sat_fraction"]
        self._decl = math.radians(p["mag_declination_deg"])
        self._max_dt = p["max_dt"]
        cap = int(math.ceil(p["history_s"] / p["imu_dt"])) + 2
        self._hist = DelayBuffer(max(cap, 2))
        self.health = H.EstimatorHealth("ahrs", self.sensors)
        self.reset(q0, t0, gyro_bias)

    # ------------------------------------------------------------------ state
    def reset(self, q0=None, t0: float | None = None, gyro_bias=None, att_std: float | None = None,
              accel_bias=None) -> None:
        """Re-initialise attitude (default level, north), gyro bias, accelerometer bias and covariance.

        ``gyro_bias`` (rad/s, FRD): e.g. the mean gyro output at rest before take-off (the
        thesis's start-up calibration, §4.2.1); it is subtracted from every sample. ``att_std``
        (rad): initial attitude std (default ``init_att_std_deg``), e.g. the accuracy of an
        alignment in motion. ``accel_bias`` (m/s^2, body x-y): the horizontal accelerometer bias to start
        from (a last known value, e.g. before a re-alignment in flight); default ``accel_bias_nominal``.
        """
        if q0 is None:
            q0 = (1.0, 0.0, 0.0, 0.0)
        q = [float(x) for x in q0]
        n = math.sqrt(sum(x * x for x in q))
        if not (n > 1e-9) or not all(math.isfinite(x) for x in q):
            raise ValueError(f"AhrsEskf.reset: invalid quaternion {q0!r}")
        s = 1.0 / n if q[0] >= 0.0 else -1.0 / n
        self._q = (q[0] * s, q[1] * s, q[2] * s, q[3] * s)
        b = (0.0, 0.0, 0.0) if gyro_bias is None else tuple(float(x) for x in gyro_bias)
        if len(b) != 3 or not all(math.isfinite(x) for x in b):
            raise ValueError(f"AhrsEskf.reset: invalid gyro bias {gyro_bias!r}")
        self._b = b
        ba = self.params["accel_bias_nominal"] if accel_bias is None else accel_bias
        self._ba = clamp_bias(tuple(ba)[:2], self._ba_max) if len(ba) >= 2 else (0.0, 0.0)
        n = self._n
        self._P = [0.0] * (n * n)
        sa = math.radians(self.params["init_att_std_deg"]) ** 2
        if att_std is not None and math.isfinite(att_std) and att_std > 0.0:
            sa = min(float(att_std), math.pi) ** 2
        for i in range(3):
            self._P[i * n + i] = sa
        if self._bias_on:
            sb = self.params["gyro_bias_init_std"] ** 2
            for i in range(3, 6):
                self._P[i * n + i] = sb
        if self._abias_on:
            sb = self.params["accel_bias_init_std"] ** 2
            for i in range(self._ia, self._ia + 2):
                self._P[i * n + i] = sb
        self._ba_learning = False
        self._excite.reset()
        self._t = None if t0 is None else float(t0)
        self._dt_acc = 0.0          # time since the last covariance propagation
        self._sat_acc = 0.0         # saturated time since the last covariance propagation
        self._sat_until = -math.inf
        self._gated_run = 0
        self._heading_gated = 0
        self._yaw_cum = 0.0         # sum of all injected world-z corrections (heading delay handling)
        self._last_stamp = {}       # sensor -> last accepted capture stamp
        self._t_accel = -math.inf
        self._t_heading = -math.inf
        self._hist.clear()
        if self._t is not None:
            self._hist.push(self._t, self._q + (0.0,))

    @property
    def t(self) -> float:
        return math.nan if self._t is None else self._t

    @property
    def q(self) -> np.ndarray:
        """Estimated q_WB (scalar first)."""
        return np.array(self._q)

    @property
    def q_tuple(self) -> tuple:
        return self._q

    @property
    def dcm(self) -> np.ndarray:
        """M_WB of the estimate."""
        return np.array(dcm_f(*self._q)).reshape(3, 3)

    @property
    def yaw(self) -> float:
        return yaw_from_quat(self._q)

    @property
    def gyro_bias(self) -> np.ndarray:
        return np.array(self._b)

    @property
    def accel_bias(self) -> tuple:
        """Horizontal accelerometer bias (b_x, b_y) (m/s^2, body FRD; measured = true + b); the nominal
        value while ``estimate_accel_bias`` is off."""
        return self._ba

    @property
    def accel_bias_learning(self) -> bool:
        """The last accelerometer update could observe the bias (module accel_bias)."""
        return self._ba_learning

    @property
    def accel_bias_std(self) -> tuple:
        """sqrt of the b_x, b_y variances (m/s^2); (0, 0) without the state."""
        if not self._abias_on:
            return (0.0, 0.0)
        self._propagate_cov()
        n, i = self._n, self._ia
        return (math.sqrt(max(self._P[i * n + i], 0.0)), math.sqrt(max(self._P[(i + 1) * n + i + 1], 0.0)))

    @property
    def P(self) -> np.ndarray:
        """Error covariance (3x3 attitude, or 6x6 attitude + gyro bias), propagated to now."""
        self._propagate_cov()
        n = self._n
        return np.array(self._P).reshape(n, n)

    @property
    def att_std(self) -> float:
        """sqrt of the largest attitude variance (rad)."""
        self._propagate_cov()
        n = self._n
        return math.sqrt(max(self._P[0], self._P[n + 1], self._P[2 * n + 2]))

    @property
    def saturated(self) -> bool:
        return self._t is not None and self._t < self._sat_until

    # ------------------------------------------------------------- propagation
    def predict(self, t: float, gyro) -> bool:
        """Integrate the gyro rates (rad/s, FRD) from the previous stamp to ``t`` (eq. 4.5).

        Returns False (and counts) for a non-finite sample or a stamp not after the previous one.
        """
        p_, q_, r_ = gyro[0], gyro[1], gyro[2]
        if not (math.isfinite(t) and H.within(H.MAX_GYRO, p_, q_, r_)):
            return self.health.reject("gyro", H.NAN)
        if self._t is None:
            self._t = t
            self._hist.push(t, self._q + (self._yaw_cum,))
            return True
        dt = t - self._t
        if dt <= 0.0:
            return self.health.reject("gyro", H.DUPLICATE if dt == 0.0 else H.OUT_OF_ORDER)
        if dt > self._max_dt:
            dt = self._max_dt
        lim = self._sat_lim
        if p_ > lim or p_ < -lim or q_ > lim or q_ < -lim or r_ > lim or r_ < -lim:
            self._sat_until = t + self.params["sat_hold_s"]
            self._sat_acc += dt
        b = self._b
        q0, q1, q2, q3 = self._q
        if self._exact:
            self._q = quat_step_exact_f(q0, q1, q2, q3, p_ - b[0], q_ - b[1], r_ - b[2], dt)
        else:
            # (normalised by the kernel where a long clamped step at a high rate leaves the norm feedback's basin)
            self._q = quat_step_thesis_f(q0, q1, q2, q3, p_ - b[0], q_ - b[1], r_ - b[2], dt, self._k_norm)
        self._t = t
        self._dt_acc += dt
        self._hist.push(t, self._q + (self._yaw_cum,))
        return True

    def _propagate_cov(self) -> None:
        T = self._dt_acc
        if T <= 0.0:
            return
        P, n = self._P, self._n
        qa = self._qg * T + (self.params["sat_rate_err"] * self._sat_acc) ** 2
        if self._bias_on:
            # Phi = [[I, S, 0], [0, I, 0], [0, 0, I]], S = -M T (accelerometer-bias block, if any, last):
            # A' = A + S C^T + C S^T + S B S^T,  C' = C + S B,  attitude/accel-bias cross D' = D + S E
            m = dcm_f(*self._q)
            S = [-m[i] * T for i in range(9)]
            A = [[P[i * n + j] for j in range(3)] for i in range(3)]
            C = [[P[i * n + 3 + j] for j in range(3)] for i in range(3)]
            B = [[P[(3 + i) * n + 3 + j] for j in range(3)] for i in range(3)]
            SB = [[S[i * 3] * B[0][j] + S[i * 3 + 1] * B[1][j] + S[i * 3 + 2] * B[2][j] for j in range(3)]
                  for i in range(3)]
            for i in range(3):
                si0, si1, si2 = S[i * 3], S[i * 3 + 1], S[i * 3 + 2]
                ci, sbi = C[i], SB[i]
                for j in range(3):
                    cij = ci[j] + sbi[j]
                    P[i * n + 3 + j] = cij
                    P[(3 + j) * n + i] = cij
                    if j < i:
                        continue            # A' is symmetric: the upper triangle, mirrored
                    sj0, sj1, sj2 = S[j * 3], S[j * 3 + 1], S[j * 3 + 2]
                    cj = C[j]
                    v = (A[i][j] + (si0 * cj[0] + si1 * cj[1] + si2 * cj[2]) + (ci[0] * sj0 + ci[1] * sj1 + ci[2] * sj2)
                         + (sbi[0] * sj0 + sbi[1] * sj1 + sbi[2] * sj2))
                    P[i * n + j] = v
                    P[j * n + i] = v
            if self._abias_on:
                ia = self._ia
                for k in (ia, ia + 1):
                    e0, e1, e2 = P[3 * n + k], P[4 * n + k], P[5 * n + k]      # E = P[b_g, b_a]
                    for i in range(3):
                        v = P[i * n + k] + S[i * 3] * e0 + S[i * 3 + 1] * e1 + S[i * 3 + 2] * e2
                        P[i * n + k] = v
                        P[k * n + i] = v
            qb = self._qb * T
            for i in range(3, 6):
                P[i * n + i] += qb
        if self._abias_on:
            qb = self._qba * T
            for i in (self._ia, self._ia + 1):
                P[i * n + i] += qb
        for i in range(3):
            P[i * n + i] += qa
        self._dt_acc = 0.0
        self._sat_acc = 0.0

    # ---------------------------------------------------------- Kalman algebra
    def _ph(self, j: int):
        """Column j of P (P symmetric), i.e. P h^T for h = e_j."""
        n = self._n
        return self._P[j * n:(j + 1) * n]

    def _apply(self, dx) -> None:
        """Inject the error state (4.6, 4.11) and reset it."""
        q0, q1, q2, q3 = self._q
        self._q = quat_inject_f(q0, q1, q2, q3, dx[0], dx[1], dx[2])
        self._yaw_cum += dx[2]
        if self._bias_on:
            b = self._b
            self._b = (b[0] + dx[3], b[1] + dx[4], b[2] + dx[5])
        if self._abias_on:
            ia = self._ia
            if dx[ia] != 0.0 or dx[ia + 1] != 0.0:
                ba = self._ba
                self._ba = clamp_bias((ba[0] + dx[ia], ba[1] + dx[ia + 1]), self._ba_max)

    def _kalman(self, hs, z, r, gate):
        """Joint update with m = len(hs) <= 2 dense rows h (lists of n floats). Returns (nis, accepted)."""
        n, P = self._n, self._P
        m = len(hs)
        # PH^T columns
        phs = []
        for h in hs:
            ph = [0.0] * n
            for j in range(n):
                c = h[j]
                if c != 0.0:
                    col = P[j * n:(j + 1) * n]
                    for i in range(n):
                        ph[i] += col[i] * c
            phs.append(ph)
        if m == 1:
            s = r[0]
            h, ph = hs[0], phs[0]
            for j in range(n):
                s += h[j] * ph[j]
            if not (s > 0.0):
                return math.inf, False
            nis = z[0] * z[0] / s
            if nis > gate:
                return nis, False
            k = [x / s for x in ph]
            dx = [ki * z[0] for ki in k]
            for i in range(n):
                ki = k[i]
                base = i * n
                for j in range(i, n):
                    v = P[base + j] - ki * ph[j]
                    P[base + j] = v
                    P[j * n + i] = v
        else:
            h1, h2 = hs
            p1, p2 = phs
            s11 = r[0]
            s12 = 0.0
            s22 = r[1]
            for j in range(n):
                s11 += h1[j] * p1[j]
                s12 += h1[j] * p2[j]
                s22 += h2[j] * p2[j]
            det = s11 * s22 - s12 * s12
            if not (det > 0.0):
                return math.inf, False
            i11, i12, i22 = s22 / det, -s12 / det, s11 / det
            z1, z2 = z
            nis = z1 * (i11 * z1 + i12 * z2) + z2 * (i12 * z1 + i22 * z2)
            if nis > gate:
                return nis, False
            # K = [p1 p2] S^-1
            ka = [p1[i] * i11 + p2[i] * i12 for i in range(n)]
            kb = [p1[i] * i12 + p2[i] * i22 for i in range(n)]
            dx = [ka[i] * z1 + kb[i] * z2 for i in range(n)]
            for i in range(n):
                a, b_ = ka[i], kb[i]
                base = i * n
                for j in range(i, n):
                    v = P[base + j] - (a * p1[j] + b_ * p2[j])
                    P[base + j] = v
                    P[j * n + i] = v
        # P stays exactly symmetric: the update K S K^T is, so only the upper triangle is computed and
        # mirrored (as the propagation does)
        self._apply(dx)
        return nis, True

    # ---------------------------------------------------------- accelerometer
    def update_accel(self, f_b, a_w=None, a_w_bandwidth: float | None = None, n_avg: int = 1) -> bool:
        """Accelerometer update at the current filter time (eqs. 4.15-4.19).

        ``f_b``: measured specific force (m/s^2, FRD). ``a_w``: world translational acceleration
        (m/s^2, NED) if known (position observer / EKF) and ``accel_compensation='external'``;
        None means unknown (a_W = 0 as in the thesis). ``a_w_bandwidth``: bandwidth (rad/s) of
        the source of ``a_w`` (``PositionObserver.accel_world_bandwidth``; default the parameter
        ``comp_source_bandwidth``); the tilt correction rate is capped at ``comp_gain_fraction``
        times it. ``n_avg``: ``f_b`` is the mean of that many consecutive samples (a decimated
        update); its white-noise variance is R / n_avg, so the continuous-time correction
        bandwidth does not depend on the update rate. Returns True if applied.
        """
        fx, fy, fz = f_b[0], f_b[1], f_b[2]
        if not H.within(H.MAX_ACCEL, fx, fy, fz):
            return self.health.reject("accel", H.NAN)
        if self._t is None:
            return self.health.reject("accel", H.TOO_OLD)
        ba = self._ba
        fx -= ba[0]                 # the horizontal accelerometer bias (module accel_bias; nominal if not estimated)
        fy -= ba[1]
        if self._guard and self._t < self._sat_until:
            return self.health.reject("accel", H.SATURATED)
        comp = self._comp and a_w is not None
        if comp:
            ax, ay, az = a_w[0], a_w[1], a_w[2]
            if not H.within(H.MAX_ACCEL, ax, ay, az):
                comp = False
        if comp:
            sx, sy, sz = ax, ay, az - G0
            r = self._r_comp
        else:
            sx, sy, sz = 0.0, 0.0, -G0
            r = self._r_acc
        if n_avg > 1:
            r = r / n_avg
        m = dcm_f(*self._q)
        wx = m[0] * fx + m[1] * fy + m[2] * fz
        wy = m[3] * fx + m[4] * fy + m[5] * fz
        zx, zy = wx - sx, wy - sy
        gate = math.inf
        if self._guard:
            dn = abs(math.sqrt(fx * fx + fy * fy + fz * fz) - math.sqrt(sx * sx + sy * sy + sz * sz))
            if dn > self._hard:
                self._gated_run += 1
                return self.health.reject("accel", H.GUARD, (zx, zy))
            x = dn / self._soft
            r = r * (1.0 + x * x)
            gate = self._gate_acc
        self._propagate_cov()
        if a_w_bandwidth is None:
            a_w_bandwidth = self.params["comp_source_bandwidth"]
        if comp and a_w_bandwidth > 0.0 and math.isfinite(a_w_bandwidth):
            # cap the per-sample tilt gain P sz^2 / (P sz^2 + R) at k = fraction * bandwidth * dt
            dt_u = self._t - self._t_accel
            dt_u = self.params["imu_dt"] if not (0.0 < dt_u < 0.1) else dt_u
            k = self.params["comp_gain_fraction"] * a_w_bandwidth * dt_u
            if k < 1.0:
                n = self._n
                ps = max(self._P[0], self._P[n + 1]) * sz * sz
                r_min = ps * (1.0 / k - 1.0)
                if r < r_min:
                    r = r_min
        h1 = [0.0] * self._n
        h2 = [0.0] * self._n
        h1[1], h2[0] = -sz, sz
        if self._yaw_coupling:
            h1[2], h2[2] = sy, -sx
        if self._abias_on:
            # the bias error enters the residual as M_W~B (b - b_hat) (module accel_bias): observable only
            # while the heading turns and a_W is the vision-aided observer's; else frozen (no gain, no
            # cross-covariance), so it stays at its last value
            self._excite.push(self._t, math.atan2(m[3], m[0]))
            ia = self._ia
            learn = comp and self._excite.excited()
            self._ba_learning = learn
            if learn:
                h1[ia], h1[ia + 1] = m[0], m[1]
                h2[ia], h2[ia + 1] = m[3], m[4]
            else:
                self._freeze_accel_bias()
        nis, ok = self._kalman((h1, h2), (zx, zy), (r, r), gate)
        if not ok:
            self._gated_run += 1
            if self._gated_run >= self.params["gate_reset_count"]:
                self._reinflate()
            return self.health.reject("accel", H.GATED, (zx, zy), nis)
        self._gated_run = 0
        self._t_accel = self._t
        self.health.accept("accel", self._t, (zx, zy), nis)
        return True

    def _freeze_accel_bias(self) -> None:
        """Drop the cross-covariances of b_x, b_y (their variances stay): no update then moves them."""
        n, P = self._n, self._P
        for k in (self._ia, self._ia + 1):
            row = k * n
            for j in range(n):
                if j != k:
                    P[row + j] = 0.0
                    P[j * n + k] = 0.0

    def _reinflate(self, axes=(0, 1, 2)) -> None:
        """Attitude variance of ``axes`` re-inflated (re-acquisition after a long run of gated
        samples); correlations of those axes are cleared."""
        n, P = self._n, self._P
        for i in axes:
            # yaw: the whole circle (any heading offset passes the gate); tilt: >= 30 deg
            sa = math.pi ** 2 if i == 2 else math.radians(max(30.0, self.params["init_att_std_deg"])) ** 2
            for j in range(n):
                P[i * n + j] = 0.0
                P[j * n + i] = 0.0
            P[i * n + i] = sa
        if 2 in axes:
            self._heading_gated = 0
        if 0 in axes:
            self._gated_run = 0

    # ---------------------------------------------------------------- heading
    def _heading_update(self, sensor: str, z: float, std: float) -> bool:
        self._propagate_cov()
        h = [0.0] * self._n
        h[2] = 1.0
        nis, ok = self._kalman((h,), (z,), (std * std,), self.params["heading_gate"])
        if not ok:
            self._heading_gated += 1
            if self._heading_gated >= self.params["heading_gate_reset_count"]:
                self._reinflate((2,))
            return self.health.reject(sensor, H.GATED, (z,), nis)
        self._heading_gated = 0
        self._t_heading = self._t
        self.health.accept(sensor, self._t, (z,), nis)
        return True

    def update_heading(self, t_capture: float, yaw: float, std: float | None = None,
                       sensor: str = "vision_heading") -> bool:
        """Heading update from a (delayed) heading measurement, eq. (4.20).

        ``t_capture``: capture stamp (s); ``yaw``: measured azimuth (rad, NED). The residual
        is formed against the yaw buffered at ``t_capture`` plus the yaw corrections applied
        since (correction carried to now, §8.1.1).
        """
        if self._t is None:
            return self.health.reject(sensor, H.TOO_OLD)
        if not H.within(1e3, yaw) or (std is not None and not (std > 0.0 and math.isfinite(std))):
            return self.health.reject(sensor, H.NAN)
        why = stamp_rejection(t_capture, self._t, self._hist.oldest_t, self._last_stamp.get(sensor),
                              self.params["future_tol_s"])
        if why is not None:
            return self.health.reject(sensor, why)
        i, w = self._hist.bracket(min(t_capture, self._t))
        if i < 0:
            # within stamp_rejection's 1 ns tolerance below the oldest entry: that entry (index -1 would be
            # the ring's slot before it, empty or long overwritten)
            i, w = 0, 0.0
        e0 = self._hist.at(i)
        if e0 is None:
            return self.health.reject(sensor, H.TOO_OLD)
        psi = yaw_from_quat(e0[:4]) + (self._yaw_cum - e0[4])
        if w > 0.0:
            e1 = self._hist.at(i + 1)
            psi1 = yaw_from_quat(e1[:4]) + (self._yaw_cum - e1[4])
            psi += w * wrap_pi(psi1 - psi)
        z = wrap_pi(yaw - psi)
        if std is None:
            std = self.params["heading_std_vision"] or 0.01      # 0: not resolved by a profile (0.01 rad)
        ok = self._heading_update(sensor, z, std)
        if ok:
            self._last_stamp[sensor] = t_capture
        return ok

    def update_mag(self, t: float, field_b, std: float | None = None) -> bool:
        """Heading update from the magnetometer (outdoors, §8.2): tilt-compensated azimuth of the field."""
        sensor = "mag"
        if self._t is None:
            return self.health.reject(sensor, H.TOO_OLD)
        mx, my, mz = field_b[0], field_b[1], field_b[2]
        if not (math.isfinite(t) and H.within(H.MAX_FIELD, mx, my, mz)):
            return self.health.reject(sensor, H.NAN)
        why = stamp_rejection(t, self._t, self._hist.oldest_t, self._last_stamp.get(sensor),
                              self.params["future_tol_s"])
        if why is not None:
            return self.health.reject(sensor, why)
        m = dcm_f(*self._q)
        wx = m[0] * mx + m[1] * my + m[2] * mz
        wy = m[3] * mx + m[4] * my + m[5] * mz
        nh = math.hypot(wx, wy)
        if not (nh > self.params["mag_min_horizontal"] * math.sqrt(mx * mx + my * my + mz * mz)):
            return self.health.reject(sensor, H.GATED)
        z = wrap_pi(self._decl - math.atan2(wy, wx))
        ok = self._heading_update(sensor, z, std if std is not None else self.params["heading_std_mag"])
        if ok:
            self._last_stamp[sensor] = t
        return ok

    # ----------------------------------------------------------------- health
    def refresh_health(self) -> str:
        """Re-evaluate and return the health flag at the current filter time."""
        h = self.health
        if self._t is None:
            h.set_status(H.FAILED, "not initialised")
        elif self.att_std > math.radians(self.params["fail_att_std_deg"]):
            h.set_status(H.FAILED, "attitude covariance beyond limit")
        elif self.saturated:
            h.set_status(H.DEGRADED, "gyro saturated")
        elif self._t - self._t_accel > self.params["accel_timeout_s"]:
            h.set_status(H.DEGRADED, "no accelerometer update")
        elif self._t - self._t_heading > self.params["heading_timeout_s"]:
            h.set_status(H.COASTING, "no heading aiding")
        else:
            h.set_status(H.OK)
        return h.status
