"""Fixed-gain position observer with time-delayed vision (thesis §4.2.2, §8.1.1).

States (W = NED): position ``r``, velocity ``v`` and the body-z accelerometer bias ``b_z``
(the x-y bias is unobservable in the cascade, §8.1.1). Input: the world translational
acceleration from the AHRS attitude and the accelerometer, eq. (4.22):
``a_bar = M_WB f_B + g_W``. Observer (8.6) with the delayed residual of (8.9)::

    r_dot = v                             - k1 e
    v_dot = a_bar + M_WB(:,3) b_z         - k2 e            (8.4)
    b_dot =                               - k3 M_BW(3,:) e  (8.5)
    e     = r_hat(t - tau) - r_vision(t - tau)

discretised by forward Euler at the IMU rate. The vision sample (100 Hz
VICON / 25 Hz webcam) gives ``e``, which is *held* for one vision period (the sampled form of the
continuous design of eq. 8.7, so Table 8.2's gains apply).
Gains ``K = [k1 k2 k3]`` come from :func:`quad_estimation.observer_gains.design_gains`
(Table 8.2 reproduced from ``(w_a, w_b, v)``, ``gains: table``), from the same Kalman design
(8.7) for the per-sample noise of the sampled accelerometer and vision
(:func:`~quad_estimation.observer_gains.sampled_design`, ``gains: sampled``: the VICON profile's
default, [14.8 109.4 100]), or manual; ``gains: profile`` picks the profile's default set.

Delay handling (``delay_mode``), all using :class:`~quad_estimation.delay_buffer.DelayBuffer`
of the states and inputs of the last ``history_s``:

* ``none``: ``e = r_hat(now) - r_vision`` (no compensation; the baseline).
* ``thesis``: eq. (8.9): ``e = r_hat(t_capture) - r_vision`` with the *buffered* prediction
  (linearly interpolated between IMU steps), applied to the current state from arrival on
  (error assumed constant over tau).
* ``replay`` (default): rewind to the buffered state at ``t_capture``, apply the held
  correction from there and re-propagate the stored inputs (``a_bar``, ``M_WB(:,3)``) up to
  now, rewriting the history. For this linear observer this is exactly the estimate a
  delay-free observer would have produced; the measured RMSE is lower (bench/estimation.py).

Robustness: NaN / future / older-than-history / out-of-order / duplicate vision samples are
rejected and counted; a chi-square gate on ``|e|^2 / (P_rr + sigma_v^2)`` rejects outliers
(after ``gate_reset_count`` consecutive rejections the next sample is accepted, so a
displaced estimate re-acquires); the innovation norm is clipped to ``innovation_clip_sigma``
steady-state sigmas, which bounds the correction rate after a dropout (smooth recovery).
Without vision the observer coasts on the accelerometer, the covariance grows open loop
(:func:`~quad_estimation.observer_gains.coast_covariance`) and the health flag is COASTING.

Outputs: :attr:`r`, :attr:`v`, :attr:`b_z`, :attr:`covariance` (7x7 over r, v, b_z),
:attr:`accel_world` (``a_bar + M_WB(:,3) b_z`` plus the low-passed velocity correction: the
observer's estimate of the true acceleration, used by the AHRS accelerometer compensation).
Sign of ``b_z``: the true body-z specific force is the measured one plus ``b_z`` (8.4).
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.params import ParamSpec, validate
from quad_common.rotations import G0

from . import health as H
from .delay_buffer import BufferedState, DelayBuffer, stamp_rejection
from .float_kernels import dcm_f, pv_step_f
from .observer_gains import PROFILES, design_gains, error_covariance, sampled_psd, van_loan

#: the covariance is advanced in Van Loan steps of at most this (s): one discretisation over a long coast
#: loses the covariance to cancellation (a negative position variance after 20 s)
_COV_STEP_S = 1.0
#: an IMU gap beyond this (s) advances the covariance as this one does: the position std is past every
#: health threshold long before, and the growth stays finite
_COV_MAX_GAP_S = 3600.0
#: largest per-axis variance kept (m^2, (m/s)^2, (m/s^2)^2): a diverging propagation is scaled down to it
_VAR_MAX = 1e12

POSITION_OBSERVER_PARAMS = [
    ParamSpec("profile", "vicon", "vision system profile (Tables 8.1/8.2): rate, latency, design noise",
              choices=("vicon", "webcam")),
    ParamSpec("gains", "profile", "'profile': the profile's default set (VICON: 'sampled', webcam: 'table'); "
              "'table': design_gains() of the profile's Table 8.2 (w_a, w_b, v); 'sampled': eq. 8.7 for the "
              "per-sample noise stds w_a (at imu_dt), w_b and vision_std (at the vision rate), see "
              "observer_gains.sampled_design; 'design': design_gains(w_a, w_b, v) below; 'manual': k1, k2, k3 below",
              choices=("profile", "table", "sampled", "design", "manual")),
    ParamSpec("w_a", 0.3, "design accelerometer noise (m/s^2), eq. 8.7 / Table 8.2 ('sampled': std per IMU sample)",
              1e-6, 100.0),
    ParamSpec("w_b", 0.01, "design bias random walk (m/s^2/sqrt(s)), Table 8.2", 1e-8, 10.0),
    ParamSpec("v", 0.01, "design position noise (m), Table 8.2", 1e-6, 10.0),
    ParamSpec("k1", 7.8, "manual gain k1 (1/s)", 0.0, 1e4),
    ParamSpec("k2", 30.3, "manual gain k2 (1/s^2)", 0.0, 1e6),
    ParamSpec("k3", 1.0, "manual gain k3 (1/s^3)", 0.0, 1e6),
    ParamSpec("estimate_bias", True, "estimate the body-z accelerometer bias b_z (eq. 8.4/8.5)"),
    ParamSpec("delay_mode", "replay", "delayed-measurement handling: 'none' | 'thesis' (eq. 8.9) | 'replay'",
              choices=("none", "thesis", "replay")),
    ParamSpec("vision_rate_hz", 0.0, "nominal vision rate (Hz); the innovation is held 1/rate s; 0 = profile",
              0.0, 1e4),
    ParamSpec("vision_std", 0.0, "vision position noise std (m) for covariance and gate; 0 = profile", 0.0, 10.0),
    ParamSpec("history_s", 0.3, "length of the state/input history (s); must exceed the latency", 0.0, 10.0),
    ParamSpec("imu_dt", 0.001, "nominal IMU period (s), sizes the history", 1e-5, 1.0),
    ParamSpec("max_dt", 0.05, "largest IMU gap integrated in one step (s); longer gaps are clamped", 1e-4, 1.0),
    ParamSpec("future_tol_s", 0.002, "tolerance on capture stamps later than the filter time (s)", 0.0, 1.0),
    ParamSpec("reinit_gap_s", 0.25, "an IMU gap longer than this (the AHRS died and restarted) leaves the state "
              "stale: re-initialise at the next vision fix keeping b_z (the navigation core re-aligns r and v from the "
              "fixes) (s); 0 disables", 0.0, 60.0),
    ParamSpec("lockout_s", 1.0, "every correction clipped this long with an innovation above diverged_error_m "
              "is a lock-out: the covariance is widened and the clip follows it until it re-converges (s); "
              "0 disables", 0.0, 60.0),
    ParamSpec("diverged_error_m", 0.5, "innovation above which a persistently clipped estimate counts as "
              "locked out (m)", 0.01, 100.0),
    ParamSpec("vision_wait_s", 0.5, "a vision sample captured up to this far ahead of the filter's IMU time "
              "waits until the propagation reaches its capture time (the IMU path lags, e.g. a loaded "
              "AHRS); later ones are rejected as future (s)", 0.0, 5.0),
    ParamSpec("gate", 100.0, "chi-square gate on |e|^2 / (P_rr + sigma_v^2) (3 dof); 0 disables", 0.0, 1e9),
    ParamSpec("gate_reset_count", 10, "consecutive gated samples after which the next one is accepted", 1, 10**6),
    ParamSpec("innovation_clip_sigma", 5.0, "clip |e| to this many steady-state sigmas (bounded "
              "re-convergence); 0 disables", 0.0, 1e6),
    ParamSpec("init_vel_std", 1.0, "velocity std (m/s) of the state set by the first vision fix (its velocity is "
              "unknown: the covariance, hence gate and clip, start wide and the acquisition is not gated)", 0.0, 100.0),
    ParamSpec("coast_timeout_s", 0.1, "no accepted vision for this long -> COASTING (s)", 1e-3, 1e6),
    ParamSpec("fail_pos_std", 2.0, "position std (m) above which the health is FAILED", 1e-3, 1e6),
    ParamSpec("max_bias", 3.0, "|b_z| clamp (m/s^2)", 0.0, 100.0),
    ParamSpec("accel_smooth_s", 0.03, "time constant of the correction low-pass in accel_world (s)", 1e-4, 10.0),
]


def _gains_stable(K, dt: float, with_bias: bool) -> bool:
    """Continuous (Routh-Hurwitz of s^3 + k1 s^2 + k2 s + k3) and forward-Euler (at ``dt``) stability."""
    k1, k2, k3 = K
    if with_bias:
        if not (k1 > 0.0 and k2 > 0.0 and k3 > 0.0 and k1 * k2 > k3):
            return False
        A = np.array([[-k1, 1.0, 0.0], [-k2, 0.0, 1.0], [-k3, 0.0, 0.0]])
    else:
        if not (k1 > 0.0 and k2 > 0.0):
            return False
        A = np.array([[-k1, 1.0], [-k2, 0.0]])
    return bool(np.max(np.abs(np.linalg.eigvals(np.eye(len(A)) + A * dt))) < 1.0)


def _steady_covariance(K, w_a, w_b, sigma, period) -> np.ndarray:
    """error_covariance() for a stable gain; without the bias state (k3 = 0) that of (r, v) with the bias row
    zero (its open-loop walk has no steady state)."""
    if K[2] > 0.0:
        P = error_covariance(K, w_a, w_b, sigma, period)
    else:
        P = error_covariance((K[0], K[1], 1e-9 * max(K[0] * K[1], 1e-12)), w_a, 0.0, sigma, period)
        P[2, :] = P[:, 2] = 0.0
    P = 0.5 * (P + P.T)
    if not (np.all(np.isfinite(P)) and P[0, 0] > 0.0 and P[1, 1] > 0.0):
        P = np.diag([sigma * sigma + 1e-12, (K[0] * sigma) ** 2 + 1e-12, w_b * w_b])   # guard: a usable scale
    return P


class PositionObserver(BufferedState):
    """Delayed-vision position observer (eqs. 8.6, 8.9). See module docstring.

    1 kHz loop::

        obs.step(t, f_b, q_ahrs)                         # propagate with a_bar (4.22)
        obs.update_vision(t_capture, r_vision)            # whenever a sample is delivered
    """

    sensors = ("imu", "vision")

    def __init__(self, params: dict | None = None, r0=None, v0=None, t0: float | None = None):
        p = validate(POSITION_OBSERVER_PARAMS, params or {})
        self.params = p
        prof = PROFILES[p["profile"]]
        rate = p["vision_rate_hz"] or prof["rate_hz"]
        self.period = 1.0 / max(rate, 0.01)          # guard: a (denormal) rate near 0 would make the hold infinite
        self.sigma_v = p["vision_std"] or prof["sigma_m"]
        mode = p["gains"]
        if mode == "profile":
            mode = prof["default_gains"]
            sig_a, w_b = prof["sigma_a"], prof["w_b"]
        else:
            sig_a, w_b = p["w_a"], p["w_b"]
        self.gain_set = mode
        K = None
        try:
            K = self._designed_gains(mode, p, prof, sig_a, w_b)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError):
            # an accepted but ill-conditioned noise design (the Riccati solver of eq. 8.7 fails): the
            # profile's Table 8.2 set is used instead, as for unstable gains below
            K = None
        if K is None or not _gains_stable(K, p["imu_dt"], p["estimate_bias"]):
            # manual / designed gains that the parameter ranges allow but that make the observer unstable
            # (continuous: k3 > k1 k2; sampled at imu_dt: |eig(I + A_cl dt)| >= 1) would diverge: the
            # profile's Table 8.2 set is used instead and the status says so
            self.design = (prof["w_a"], prof["w_b"], prof["v"])
            K, _ = design_gains(*self.design, with_bias=p["estimate_bias"])
            self.gain_set = "table (the configured gains are unstable)"
        self.K = K
        self._k1, self._k2, self._k3 = K
        self._mode = p["delay_mode"]
        w_a, w_b = self.design[0], self.design[1]
        # steady-state per-axis error covariance of the fixed-gain observer (r, v, b)
        self._P_ss = _steady_covariance(K, w_a, w_b, self.sigma_v, self.period)
        self._S_ss = self._P_ss[0, 0] + self.sigma_v ** 2
        self._clip = p["innovation_clip_sigma"] * math.sqrt(self._S_ss)
        Acl = np.array([[-K[0], 1.0, 0.0], [-K[1], 0.0, 1.0], [-K[2], 0.0, 0.0]])
        Aol = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
        Gq = np.diag([0.0, w_a * w_a, w_b * w_b])
        k = np.array(K).reshape(3, 1)
        self._lyap = {True: (Acl, Gq + (self.sigma_v ** 2 * self.period) * (k @ k.T)), False: (Aol, Gq)}
        self._vl_cache: dict = {}
        cap = int(math.ceil(p["history_s"] / p["imu_dt"])) + 2
        self._hist = DelayBuffer(max(cap, 2))
        self.health = H.EstimatorHealth("position_observer", self.sensors)
        self.lockouts = 0                              # lock-outs resolved by widening the covariance
        self.gap_reinits = 0                           # ... after an IMU gap (reinit_gap_s)
        self.reset(r0, v0, t0=t0)

    # ------------------------------------------------------------------ state
    def _designed_gains(self, mode, p, prof, sig_a, w_b):
        """The gains (k1, k2, k3) of the configured gain set (may raise on an ill-conditioned design)."""
        if mode == "table":
            self.design = (prof["w_a"], prof["w_b"], prof["v"])
            K, _ = design_gains(*self.design, with_bias=p["estimate_bias"])
        elif mode == "sampled":
            # (8.7) with the continuous-equivalent PSDs of the sampled noises (observer_gains docstring).
            # The covariance output, the gate and the innovation clip keep the Table-8.2 convention (w_a,
            # w_b used as intensities): the white-noise PSDs cover neither the unobservable x-y bias nor
            # the attitude errors, so they would gate and clip a re-acquisition (first fix, dropout) hard.
            w_a, v = sampled_psd(sig_a, p["imu_dt"], self.sigma_v, self.period)
            K, _ = design_gains(w_a, w_b, v, with_bias=p["estimate_bias"])
            self.design = (sig_a, w_b, v)
        elif mode == "design":
            self.design = (p["w_a"], p["w_b"], p["v"])
            K, _ = design_gains(*self.design, with_bias=p["estimate_bias"])
        else:
            self.design = (p["w_a"], p["w_b"], p["v"])
            K = (p["k1"], p["k2"], p["k3"] if p["estimate_bias"] else 0.0)
        return K

    def reset(self, r0=None, v0=None, b_z: float = 0.0, t0: float | None = None) -> None:
        """Set the state. Without r0 the first accepted vision sample initialises the position."""
        self.initialized = r0 is not None
        r = (0.0, 0.0, 0.0) if r0 is None else tuple(float(x) for x in r0)
        v = (0.0, 0.0, 0.0) if v0 is None else tuple(float(x) for x in v0)
        if not all(math.isfinite(x) for x in r + v + (b_z,)):
            raise ValueError("PositionObserver.reset: non-finite state")
        self._x = r + v + (float(b_z),)
        self._u = (0.0, 0.0, 0.0, 0.0, 0.0, 1.0)      # last a_bar, M_WB(:,3)
        self._t = None if t0 is None else float(t0)
        self._e = (0.0, 0.0, 0.0)
        self._hold_end = -math.inf
        self._corr = [0.0, 0.0, 0.0]                   # low-passed velocity-correction rate
        self._last_stamp = None
        self._t_vision = -math.inf if self.initialized else math.nan
        self._gated_run = 0
        self._P = self._P_ss.copy()
        self._P_t = self._t if self._t is not None else 0.0
        self._degraded_until = -math.inf
        self._degraded_reason = ""
        self._clipped = False
        self._clip_since = None                        # capture time since which every correction is clipped
        self._widened = False                          # lock-out: covariance widened, clip follows it
        self._pending = []                             # vision captured ahead of the IMU time
        self._restart_history()

    @property
    def b_z(self) -> float:
        return self._x[6]

    @property
    def state_tuple(self) -> tuple:
        """(r_x, r_y, r_z, v_x, v_y, v_z, b_z) as floats."""
        return self._x

    def state_at(self, t: float):
        """Buffered (r, v, b_z) tuple at a past time t (linear interpolation), None outside the history.

        After a replay this is the corrected trajectory; used to compare the estimate with a
        delayed measurement at its capture time (thesis Fig. 8.4)."""
        if t > self._hist.newest_t + 1e-12:
            return None
        return self._hist.state_at(t, 7, 7)[1]

    @property
    def accel_world(self) -> tuple:
        """Estimated world translational acceleration a_bar + M_WB(:,3) b_z + low-passed correction."""
        u, b, c = self._u, self._x[6], self._corr
        return (u[0] + u[3] * b + c[0], u[1] + u[4] * b + c[1], u[2] + u[5] * b + c[2])

    @property
    def accel_world_bandwidth(self) -> float:
        """Natural frequency sqrt(k2) (rad/s) of the observer's error dynamics: the bandwidth with
        which :attr:`accel_world` tracks an acceleration error (for the AHRS gain cap)."""
        return math.sqrt(self._k2) if self._k2 > 0.0 else 0.0

    @property
    def accel_world_if_aided(self):
        """:attr:`accel_world` while vision is recent (health OK/DEGRADED), else None (AHRS falls back)."""
        if self._t is None or not self.initialized or not (self._t - self._t_vision <= self.params["coast_timeout_s"]):
            return None
        return self.accel_world

    # ------------------------------------------------------------- covariance
    def _vanloan(self, closed: bool, T: float):
        """Van Loan discretisation of the per-axis error covariance over ``T``. Cached on T quantised
        to 0.1 ms (real-time stamps jitter, so exact keys would all miss and every call would pay a
        scipy expm, measured 25 % of the node's CPU): the covariance is advanced by the grid value
        of T, an error far below its own uncertainty."""
        Tq = max(1, int(T * 1e4 + 0.5))
        key = (closed, Tq)
        hit = self._vl_cache.get(key)
        if hit is not None:
            return hit
        T = Tq * 1e-4
        res = van_loan(*self._lyap[closed], T)
        if len(self._vl_cache) < 8192:
            self._vl_cache[key] = res
        return res

    def _advance_cov(self, now: float) -> None:
        T = now - self._P_t
        if T <= 0.0:
            return
        # closed-loop Lyapunov step only while the corrections are applied in full; a clipped
        # (re-converging) or missing innovation leaves the covariance growing open loop
        closed = (now - self._t_vision) <= self.params["coast_timeout_s"] and not self._clipped
        P = self._P
        T = min(T, _COV_MAX_GAP_S)
        while T > 0.0:
            h = T if T <= _COV_STEP_S else _COV_STEP_S
            Phi, Qd = self._vanloan(closed, h)
            P = Phi @ P @ Phi.T + Qd
            T -= h
        d = P.diagonal()
        if not (math.isfinite(P.sum()) and d.min() >= 0.0):
            P = np.diag((_VAR_MAX, _VAR_MAX, _VAR_MAX))     # lost: as uncertain as it can be, never NaN
        elif d.max() > _VAR_MAX:
            P = P * (_VAR_MAX / d.max())
        self._P = P
        self._P_t = now

    @property
    def axis_covariance(self) -> np.ndarray:
        """Per-axis 3x3 error covariance of (r, v, b), propagated to now."""
        if self._t is not None:
            self._advance_cov(self._t)
        return self._P.copy()

    @property
    def covariance(self) -> np.ndarray:
        """7x7 error covariance over (r, v, b_z); b_z correlates along M_WB(:,3)."""
        P = self.axis_covariance
        C = np.zeros((7, 7))
        C[0:3, 0:3] = P[0, 0] * np.eye(3)
        C[0:3, 3:6] = C[3:6, 0:3] = P[0, 1] * np.eye(3)
        C[3:6, 3:6] = P[1, 1] * np.eye(3)
        z = np.array(self._u[3:6])
        C[0:3, 6] = C[6, 0:3] = P[0, 2] * z
        C[3:6, 6] = C[6, 3:6] = P[1, 2] * z
        C[6, 6] = P[2, 2]
        return C

    @property
    def pos_std(self) -> float:
        return math.sqrt(max(float(self.axis_covariance[0, 0]), 0.0))

    # ------------------------------------------------------------- propagation
    def _integrate(self, x, u, dt, e):
        """One forward-Euler step of (8.6) with input u = (a_bar, M_WB(:,3)) and held residual e (or None)."""
        r0, r1, r2, v0, v1, v2, b = x
        ax, ay, az, zx, zy, zz = u
        r0, r1, r2, v0, v1, v2 = pv_step_f(r0, r1, r2, v0, v1, v2, ax + zx * b, ay + zy * b, az + zz * b, dt)
        if e is not None:
            ex, ey, ez = e
            k1dt, k2dt = self._k1 * dt, self._k2 * dt
            r0 -= k1dt * ex
            r1 -= k1dt * ey
            r2 -= k1dt * ez
            v0 -= k2dt * ex
            v1 -= k2dt * ey
            v2 -= k2dt * ez
            b -= self._k3 * dt * (zx * ex + zy * ey + zz * ez)
            mb = self.params["max_bias"]
            b = mb if b > mb else -mb if b < -mb else b
        return (r0, r1, r2, v0, v1, v2, b)

    def step(self, t: float, f_b, q) -> bool:
        """Propagate to ``t`` with the accelerometer ``f_b`` (B) and the AHRS attitude ``q`` (q_WB).

        Returns False (and counts) for non-finite inputs or a stamp not after the previous one.
        """
        fx, fy, fz = f_b[0], f_b[1], f_b[2]
        q0, q1, q2, q3 = q[0], q[1], q[2], q[3]
        if not (math.isfinite(t) and H.within(H.MAX_ACCEL, fx, fy, fz) and H.within(2.0, q0, q1, q2, q3)):
            return self.health.reject("imu", H.NAN)
        nq = q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3
        if not (0.25 < nq < 4.0):                     # not an attitude (a unit quaternion, within slack)
            return self.health.reject("imu", H.NAN)
        m = dcm_f(q0, q1, q2, q3)
        u = (m[0] * fx + m[1] * fy + m[2] * fz, m[3] * fx + m[4] * fy + m[5] * fz,
             m[6] * fx + m[7] * fy + m[8] * fz + G0, m[2], m[5], m[8])
        if self._t is None:
            self._t = t
            self._P_t = t
            self._u = u
            self._hist.push(t, self._x + u)
            return True
        dt = t - self._t
        if dt <= 0.0:
            return self.health.reject("imu", H.DUPLICATE if dt == 0.0 else H.OUT_OF_ORDER)
        if self.initialized and dt > self.params["reinit_gap_s"] > 0.0:
            # the input stopped for a while: what the state says is as old as the gap, and the vision held
            # for it belongs to the gap. Start over at the next fix (the bias is still good), as at start-up;
            # integrating on (clamped) let one such restart run away (seen: 54 m, the estimate at 0.3 m).
            self.initialized = False
            self._pending.clear()
            self._clip_since = None
            self.gap_reinits += 1
            gap = dt
        else:
            gap = None
        if dt > self.params["max_dt"]:
            dt = self.params["max_dt"]
        held = self._t < self._hold_end
        e = self._e if held else None
        x = self._integrate(self._x, u, dt, e)
        # low-passed velocity-correction rate (for accel_world)
        a = dt / self.params["accel_smooth_s"]
        a = 1.0 if a > 1.0 else a
        c = self._corr
        if held:
            k2 = self._k2
            c[0] += a * (-k2 * e[0] - c[0])
            c[1] += a * (-k2 * e[1] - c[1])
            c[2] += a * (-k2 * e[2] - c[2])
        else:
            c[0] -= a * c[0]
            c[1] -= a * c[1]
            c[2] -= a * c[2]
        self._x = x
        self._u = u
        self._t = t
        self._hist.push(t, x + u)
        if gap is not None:
            self._degrade(f"IMU gap of {gap:.2f} s: re-initialising at the next vision fix")
        if self._pending and self._pending[0][0] <= t + self.params["future_tol_s"]:
            self._drain_pending()
        return True

    def _drain_pending(self) -> None:
        """Apply the waiting vision samples the propagation has now reached (in capture order)."""
        ready = [p for p in self._pending if p[0] <= self._t + self.params["future_tol_s"]]
        self._pending = [p for p in self._pending if p[0] > self._t + self.params["future_tol_s"]]
        for tc, r in ready:
            self.update_vision(tc, r)

    # ------------------------------------------------------------------ vision
    def update_vision(self, t_capture: float, r_vision) -> bool:
        """Vision position (W, m) captured at ``t_capture`` (delivered now). Returns True if accepted."""
        h = self.health
        if self._t is None:
            return h.reject("vision", H.TOO_OLD)
        y0, y1, y2 = (float(r_vision[0]), float(r_vision[1]), float(r_vision[2]))
        if not H.within(H.MAX_POSITION, y0, y1, y2):
            return h.reject("vision", H.NAN)
        why = stamp_rejection(t_capture, self._t, self._hist.oldest_t, self._last_stamp,
                              self.params["future_tol_s"])
        if why == H.FUTURE and t_capture <= self._t + self.params["vision_wait_s"] and self.initialized:
            # captured after the filter's IMU time: the IMU path lags (the vision path does not wait
            # for the AHRS); applied by step() when the propagation gets there, never dropped
            if len(self._pending) < 64 and (not self._pending or t_capture > self._pending[-1][0]):
                self._pending.append((float(t_capture), (y0, y1, y2)))
                return False
        if why is not None:
            return h.reject("vision", why)
        if not self.initialized:
            return self._init_from_vision(t_capture, (y0, y1, y2))
        tc = min(t_capture, self._t)
        i, xr = self._hist.state_at(tc, 3, 3)
        if self._mode == "none":
            xr = self._x
        elif xr is None:        # before the history (it restarted after the stamp check's oldest entry)
            return h.reject("vision", H.TOO_OLD)
        e = (xr[0] - y0, xr[1] - y1, xr[2] - y2)
        self._advance_cov(self._t)
        S = self._P[0, 0] + self.sigma_v ** 2
        e2 = e[0] * e[0] + e[1] * e[1] + e[2] * e[2]
        nis = e2 / S
        gate = self.params["gate"]
        if gate > 0.0 and nis > gate:
            self._gated_run += 1
            if self._gated_run < self.params["gate_reset_count"]:
                self._degrade("vision gated")
                return h.reject("vision", H.GATED, e, nis)
        self._gated_run = 0
        clipped = False
        # the clip bounds the correction of a re-acquisition (smooth recovery after a dropout). A lock-out
        # (every correction clipped for lockout_s with a large innovation: a start in flight at the wrong
        # velocity) widens the covariance instead (velocity by init_vel_std, position by the innovation) and
        # the clip then follows it until it has re-converged, so the corrections get through in full
        clip = self._clip
        if self._widened:
            if self._P[0, 0] < 4.0 * self._P_ss[0, 0]:
                self._widened = False
            else:
                clip = max(clip, self.params["innovation_clip_sigma"] * math.sqrt(S))
        if clip > 0.0 and e2 > clip * clip:
            s = clip / math.sqrt(e2)
            e = (e[0] * s, e[1] * s, e[2] * s)
            clipped = True
            if self._clip_since is None:
                self._clip_since = t_capture
            elif (not self._widened and t_capture - self._clip_since >= self.params["lockout_s"] > 0.0
                  and e2 > self.params["diverged_error_m"] ** 2):
                self._widened = True
                self._clip_since = None
                self._P[1, 1] += self.params["init_vel_std"] ** 2
                self._P[0, 0] += e2 / 3.0
                self.lockouts += 1
                self._degrade("locked out by the clip: covariance widened")
        else:
            self._clip_since = None
        self._clipped = clipped
        if self._mode == "replay":
            self._replay(i, e)
        else:
            self._e = e
            self._hold_end = self._t + self.period
        # covariance: closed loop from now on (re-converging from the coasted value)
        self._t_vision = self._t
        self._last_stamp = t_capture
        h.accept("vision", self._t, e, nis)
        if clipped:
            self._degrade("re-converging (innovation clipped)")
        return True

    def _degrade(self, reason: str) -> None:
        self._degraded_until = self._t + 3.0 * self.period
        self._degraded_reason = reason

    def _replay(self, i: int, e) -> None:
        """Rewind to history entry i, hold e from there for one period, re-propagate to now (the steps of
        :meth:`_integrate` on the buffered inputs)."""
        buf = self._hist
        n = len(buf)
        ts, ps, cap = buf.stamps, buf.payloads, buf.cap
        s0 = buf.slot(i)
        t_prev = ts[s0]
        x = ps[s0][:7]
        hold_end = t_prev + self.period
        v_before = self._x[3:6]
        integrate = self._integrate
        max_dt = self.params["max_dt"]
        rows = []
        sl = s0
        for _ in range(i + 1, n):
            sl += 1
            if sl == cap:
                sl = 0
            tj = ts[sl]
            u = ps[sl][7:13]
            # each history step as step() integrated it: an IMU gap clamped to max_dt
            dt = tj - t_prev
            x = integrate(x, u, dt if dt <= max_dt else max_dt, e if t_prev < hold_end else None)
            rows.append((sl, x + u))
            t_prev = tj
        if not math.isfinite(sum(x)):
            return                         # never let an inf/NaN into the state: the fix is not replayed
        for sl, row in rows:
            ps[sl] = row
        self._x = x
        self._e = e
        self._hold_end = hold_end
        # the replay's velocity change enters the correction-rate low-pass as an impulse
        a = 1.0 / (self.params["accel_smooth_s"])
        c = self._corr
        for k in range(3):
            c[k] += a * (x[3 + k] - v_before[k])

    def shift_time(self, dt_shift: float) -> None:
        """The vision delay in use changed by ``dt_shift`` (new minus old, s): the fixes fused so far were
        placed ``dt_shift`` too late (or early), and a vision-locked estimate follows the track that much
        behind (ahead), ``r_hat(t) ~ r(t - dt_shift)``. Move the state and its history forward by the shift
        to first order, ``r += dt_shift v``, ``v += dt_shift a`` (``a = a_bar + M_WB(:,3) b_z``), so the
        state is consistent with the new delay at once instead of re-converging through clipped
        corrections (a 100 ms change at 2 m/s is 0.2 m). Shifts beyond ``history_s`` are clamped to it."""
        if not (self.initialized and math.isfinite(dt_shift)) or dt_shift == 0.0:
            return
        h = self.params["history_s"]
        d = dt_shift if abs(dt_shift) <= h else math.copysign(h, dt_shift)

        def moved(e):
            r0, r1, r2, v0, v1, v2, b, ax, ay, az, zx, zy, zz = e
            return (r0 + d * v0, r1 + d * v1, r2 + d * v2, v0 + d * (ax + zx * b), v1 + d * (ay + zy * b),
                    v2 + d * (az + zz * b), b, ax, ay, az, zx, zy, zz)
        buf = self._hist
        ps = buf.payloads
        for i in range(len(buf)):
            sl = buf.slot(i)
            ps[sl] = moved(ps[sl])
        self._x = moved(self._x + self._u)[:7]

    def _init_from_vision(self, t_capture: float, y) -> bool:
        # position from the fix; the velocity is kept (zero at start-up, the last estimate after a gap):
        # its std init_vel_std opens gate and clip for the acquisition
        x = self._x
        self._x = (y[0], y[1], y[2], x[3], x[4], x[5], x[6])
        self.initialized = True
        self._restart_history()
        self._P = self._P_ss.copy()
        self._P[1, 1] += self.params["init_vel_std"] ** 2      # v = 0 is a guess: unknown velocity
        self._P_t = self._t
        self._t_vision = self._t
        self._last_stamp = t_capture
        self.health.accept("vision", self._t, (0.0, 0.0, 0.0), 0.0)
        return True

    # ----------------------------------------------------------------- health
    def refresh_health(self) -> str:
        """Re-evaluate and return the health flag: FAILED (not initialised / covariance beyond
        ``fail_pos_std``), COASTING (no vision for ``coast_timeout_s``), DEGRADED (recent gated or
        clipped vision samples), else OK."""
        h = self.health
        if self._t is None or not self.initialized:
            h.set_status(H.FAILED, "not initialised")
        elif self.pos_std > self.params["fail_pos_std"]:
            h.set_status(H.FAILED, "position covariance beyond limit")
        elif self._t - self._t_vision > self.params["coast_timeout_s"]:
            h.set_status(H.COASTING, "no vision")
        elif self._t < self._degraded_until:
            h.set_status(H.DEGRADED, self._degraded_reason)
        else:
            h.set_status(H.OK)
        return h.status
