"""Online estimation of the vision delay: the shift that makes the IMU's motion agree with the vision track.

The delayed-vision observer (thesis §4.2.2, §8.1.1, eq. (8.9) and Fig. 8.4) fuses a vision fix at
its capture time ``t_capture = t_stamp - d``; the delay ``d`` is a parameter there (thesis: known
from the camera system). Here ``d`` is estimated, with the configured value as the initial one.

Principle. For three vision fixes at stamps ``t1 < t2 < t3`` the weighted second difference
``x = s (w1 r1 + w2 r2 + w3 r3) - g_W`` with ``w1 = 1/(t2 - t1)``, ``w3 = 1/(t3 - t2)``,
``w2 = -(w1 + w3)``, ``s = 2 / (t3 - t1)`` cancels any constant and linear function of time: it is a
kernel-weighted mean of the specific force around ``t2``, world frame. The same second difference, at
the candidate times ``t_i - d_j``, of a double integral of the specific force expressed in a
gyro-propagated frame ``G`` (``f_G = M_GB f_B``, the rotation integrated from the bias-corrected
rates alone: exact relative attitude over a window, unknown absolute one) gives the IMU's side
``y_j``. For the true delay ``x = M_WG y + c`` with one constant rotation and offset over the window.
``model: affine`` (default) fits ``x = A y + B tau y + c`` per candidate by least squares (``tau``: time
before the newest update over ``window``): the linear map ``A`` also takes up the accelerometer's scale
and misalignment and the tilt-dependent part of its bias, and ``B`` the steady turn of ``G`` against the
world that a constant gyro rate error causes (with a single rotation these biased the estimate by
0.3-1 ms on the simulator's figure-eight). ``model: rotation`` solves Wahba's problem per candidate by an
SVD of the forgotten cross-covariance. Either way the cost ``J_j`` is the residual variance left. With
``heading_terms`` the affine fit also takes ``f_z cos psi_G`` and ``f_z sin psi_G`` (the G-vertical
specific force times the body's heading in G, through the same second differences) once the heading
has spread over the window: a gyro's cross-axis sensitivity lets the yaw rate tilt G by an angle that
turns with the heading, whose error follows the heading like a time shift of the path's acceleration.

The heading prior. On a steady circle the acceleration turns uniformly, so its time shift by ``d`` is a
rotation about the vertical by ``omega d``, which the free map ``A`` (and, over the window, its drift
``B``) takes up: the delay is not observable from the track alone. The attitude estimate knows the gyro
frame's heading against the world (the vision heading fuses into it): :meth:`push_attitude` pairs each
q_WB with the same sample's q_GB, and q_WG = q_WB q_GB^-1 (low-passed) and the drift of its heading (a
regression over ``window``) centre two priors, on the fit's rotation about the world vertical at the
newest update (``heading_prior_std``) and on its turn over one window (``heading_drift_std``). They add
``r^T (Lam^-1 + G^T H^-1 G)^-1 r`` to every candidate's residual sum of squares (r: the free fit's
rotations minus the centres; a rank-two update of the candidate's normal equations). Only the heading
enters, never the estimate's tilt, and only while the vehicle does not turn (``heading_prior_max_rate``):
the attitude estimate fuses the vision heading at the delay in use, so a turning vehicle's heading is off
by the yaw rate times that delay's error. A heading error ``eps`` of the prior shifts a circle's delay by
``eps / omega``; a figure-eight's delay is told by its track, and the prior changes it little.

Evidence over the flight. The sums restart every ``window`` seconds with a frame fit of their own, and
each finished window's residual curve (sum of squares per candidate) joins an accumulated one, forgotten
over ``memory``: the delay of a camera system is constant, so the standard deviation keeps falling with
the flight time while G's drift never spans more than one window. A finished window whose own estimate
disagrees with the accumulated one (``change_sigma`` combined standard deviations, at least two grid
steps) replaces it: the delay changed. An IMU gap of 0.1 s or more breaks G (the rotation over it is
unknown): the window closes there and no update reaches back across it. No attitude estimate enters the
frame (the heading prior above takes only its heading), so an AHRS's tilt error during accelerations (it
lags the acceleration when the accelerometer update is compensated with a smoothed acceleration) cannot
look like a delay; a constant accelerometer bias
and scale error leave a nearly constant residual. A gyro rate error turns ``G`` against the world:
the forgetting window (``window``) is short enough that the turn over it stays small for the rate
error a calibrated or bias-estimating AHRS leaves (the affine model's ``B`` term takes up a constant
rate error; a vehicle that yaws steadily is where the free map is weaker: it can take up part of the
shift of the turning horizontal specific force, docs/replay.md). The estimate is the grid minimum refined by a
parabola through its neighbours; its standard deviation is ``sqrt(J_min / (N_eff c))`` with ``c`` the
cost's curvature and ``N_eff`` the forgotten sample count.

Time convention: an IMU sample is the instantaneous rate and specific force at its stamp; the
rotation and the double integral over one IMU interval use the mean of its two end samples
(second-order accurate, no half-sample shift). The rates must be the current sample's, bias-corrected
(:class:`~quad_estimation.navigation.PositionEstimation` subtracts the AHRS's bias from every raw
sample; the published, decimated ``imu/data`` rates are up to one output period stale, which
turns ``G`` late like a delay).

Observability: ``c`` is the mean square of the (kernel-filtered) jerk: hovering, or flying at constant
specific force, gives ``c ~ 0`` and an unbounded standard deviation,
and the estimate is not used (:attr:`observable` False, the configured delay holds) until the standard
deviation is below ``std_use``; it stops being used when it rises above twice that. Hence it cannot
make a still vehicle worse. Nor a right configured value: the estimate replaces the configured delay only
once the evidence rejects it (:attr:`differs`: they differ by more than ``keep_sigma`` standard
deviations and by more than ``keep_min``, without interruption for ``keep_hold``); a configured delay the
data agree with keeps being fused.

Pure Python + numpy, SI units, world NED; no exception and no NaN for finite input (every division
guarded; non-finite samples are counted and ignored).
"""
from __future__ import annotations

import math
from bisect import bisect_left
from collections import deque
from operator import itemgetter

import numpy as np

from quad_common.params import ParamError, ParamSpec, validate
from quad_common.rotations import (G0, dcm_from_quat, quat_conj_t, quat_from_rotvec_t, quat_mul_t, rotate,
                                   yaw_from_quat)

#: the largest vision delay accepted anywhere (s): the range of ``initial`` and ``max``, and of the delay the
#: ``ahrs`` node takes from ``vision/delay``
MAX_DELAY_S = 2.0

VISION_DELAY_PARAMS = [
    ParamSpec("enabled", True, "estimate the vision delay online and report it (status, /diagnostics)"),
    ParamSpec("apply", True, "fuse the vision fixes with the estimate once it is observable and disagrees with the "
              "configured delay (false: the configured delay is fused and the estimate only reported)"),
    ParamSpec("initial", 0.0, "configured vision delay: stamp minus capture time, the estimate's initial "
              "value (s)", 0.0, MAX_DELAY_S),
    ParamSpec("max", 0.4, "largest delay searched (s)", 0.01, MAX_DELAY_S),
    ParamSpec("resolution", 0.002, "candidate grid step (s)", 0.0005, 0.02),
    ParamSpec("window", 30.0, "forgetting time constant of the agreement sums (s): a camera system's delay is "
              "constant, so a long memory averages the IMU noise down; the rate-error term of the affine fit keeps "
              "the gyro frame's turn over it from looking like a delay", 0.5, 600.0),
    ParamSpec("span", 0.0, "spacing of the vision fixes in one second difference (s): longer averages the "
              "vision noise down (std ~ 1/span^2) as long as the motion is slower than the span; 0 = the vision "
              "profile's (SPAN_BY_PROFILE: VICON 0.25 s, webcam 1 s), otherwise at least 0.02", 0.0, 1.0),
    ParamSpec("std_use", 0.004, "the estimate is used once its standard deviation is below this (s)",
              1e-4, 0.5),
    ParamSpec("keep_sigma", 4.0, "the configured delay holds while the estimate agrees with it: the estimate replaces "
              "it once they differ by more than this many of the estimate's standard deviations and by more than "
              "keep_min, and from then on (until a detected delay change) the estimate is fused", 0.0, 1e3),
    ParamSpec("keep_hold", 1.0, "how long the disagreement (keep_sigma, keep_min) must hold, without interruption, before "
              "the estimate replaces the configured delay (s): a young fit's estimate can swing further than its "
              "standard deviation says for a fraction of a second", 0.0, 60.0),
    ParamSpec("keep_min", 0.002, "smallest difference between the estimate and the configured delay that replaces "
              "the configured delay (s): below it a residual bias of the fit could only make a right value worse",
              0.0, 0.5),
    ParamSpec("min_samples", 100.0, "forgotten sample count needed before the estimate is used", 1.0, 1e5),
    ParamSpec("model", "affine", "what the agreement fit absorbs besides the delay: 'rotation' (one constant "
              "rotation and offset between the gyro frame and the world, Wahba's problem) or 'affine' (a constant "
              "linear map, its change linear in time and an offset: also the accelerometer scale and misalignment, "
              "the tilt-dependent part of an accelerometer bias, and a constant gyro rate error that turns the "
              "gyro frame steadily against the world)", choices=("rotation", "affine")),
    ParamSpec("heading_terms", True, "affine model: the fit also absorbs a tilt error of the gyro frame that turns "
              "with the heading (f_z cos psi_G, f_z sin psi_G): a gyro's cross-axis sensitivity on a yawing vehicle "
              "tilts the frame G by a fixed body-frame angle, whose effect on the specific force follows the heading "
              "like a time shift would on a circle"),
    ParamSpec("heading_spread_min", 0.2, "the heading terms enter a window's fit only once the body's heading has "
              "spread this much over it (circular standard deviation, rad): at a held heading they are nearly "
              "collinear with the rest and only slow the convergence", 0.0, 3.2),
    ParamSpec("heading_prior_std", 0.003, "affine model, vehicle not turning: standard deviation (rad) of a prior on the "
              "fit's rotation about the vertical, centred on the gyro frame's heading against the world that the "
              "attitude estimate gives (push_attitude). A steady circle's acceleration turns uniformly, so a time "
              "shift of it is a rotation about the vertical, which a free map takes up: the prior lets the circle's "
              "phase tell the delay. 0: the map is free (the attitude estimate never enters)", 0.0, 1.0),
    ParamSpec("heading_drift_std", 0.03, "standard deviation (rad) of the heading prior's second part: the fit's turn "
              "about the vertical over one window (its rate-error term), centred on the gyro frame's heading drift "
              "against the world that the attitude estimate shows (a regression over the window)", 1e-6, 1.0),
    ParamSpec("heading_prior_max_rate", 0.05, "the heading prior applies while the heading rate of the attitude estimate, "
              "low-passed over 2 s, stays "
              "below this (rad/s): the attitude estimate fuses the vision heading at the delay in use, so on a turning "
              "vehicle its heading is off by the yaw rate times that delay's error", 0.0, 10.0),
    ParamSpec("solve_period", 0.1, "time between two solutions of the agreement fit (s; the sums take every fix): "
              "the fit costs one small least-squares solve per candidate delay, so solving at the vision rate "
              "would cost a node several times the rest of the observer; 0: every fix", 0.0, 5.0),
    ParamSpec("memory", 600.0, "time constant over which the evidence of completed windows adds up (s): the "
              "sums restart every `window` seconds with their own frame fit (A, B, c), and each finished window's "
              "residual curve joins an accumulated one, so a constant delay keeps improving with the flight time "
              "(std ~ 1/sqrt(time)) while the gyro frame's drift never spans more than one window; 0: the current "
              "window only", 0.0, 1e6),
    ParamSpec("change_sigma", 5.0, "the accumulated evidence is replaced (the delay changed) when a finished "
              "window's own estimate is observable and differs from the accumulated one by more than this many "
              "combined standard deviations and by more than two grid steps", 2.0, 1e3),
    ParamSpec("bias_smooth_s", 30.0, "time constant of the low-pass on the gyro bias the rates are corrected with "
              "(s): an AHRS bias estimate swings with the manoeuvre (tilt errors during accelerations leak into "
              "it), which turns the frame G in step with the acceleration like a delay; its slow part is kept",
              0.0, 1e4),
]

_HIST_MARGIN = 0.25     # s of IMU history kept beyond max + 2 span
#: second-difference span by vision profile (``span`` 0): millimetre VICON fixes at 100 Hz resolve the
#: jerk over 0.25 s; the webcam's 5 cm at 25 Hz needs 1 s (on a 2-minute figure-eight in its 1 x 2 m
#: volume the std after 2 minutes was 23 / 8.5 / 2.8 ms with 0.25 / 0.5 / 1 s), and its volume and blur
#: limit keep the motion slow enough for it
SPAN_BY_PROFILE = {"vicon": 0.25, "webcam": 1.0}
_BATCH = 32             # regressor rows batched into one matrix product (_flush)
_HEADING_LP_S = 2.0     # s: low-pass of the gyro frame's attitude against the world (the heading prior)
_QG_HIST = 64           # IMU samples of q_GB kept to pair an attitude estimate with its sample
_stamp = itemgetter(0)  # a kept vision fix's stamp
_NCH = 5                # integrated channels: f_G (3), f_G,z cos psi_G, f_G,z sin psi_G


def _interp_rows(tt: np.ndarray, PP: np.ndarray, tq: np.ndarray) -> np.ndarray:
    """Rows of ``PP`` (samples at increasing times ``tt``) linearly interpolated at the times ``tq``,
    clamped to the ends (np.interp per column, with one search for all columns)."""
    i = np.searchsorted(tt, tq, side="right")
    i -= 1
    np.maximum(i, 0, out=i)
    np.minimum(i, tt.size - 2, out=i)
    t0 = tt[i]
    w = (tq - t0) / (tt[i + 1] - t0)
    np.maximum(w, 0.0, out=w)
    np.minimum(w, 1.0, out=w)
    lo = PP[i]
    lo += (PP[i + 1] - lo) * w[:, None]
    return lo


def _heading_cs(q) -> tuple:
    """(cos, sin) of the body's heading in G (``q`` = q_GB): the azimuth of the body x axis, i.e. the
    normalised first column's horizontal part of M_GB; (0, 0) for a body x axis along G's vertical."""
    q0, q1, q2, q3 = q
    m00 = 1.0 - 2.0 * (q2 * q2 + q3 * q3)
    m10 = 2.0 * (q1 * q2 + q0 * q3)
    nh = math.sqrt(m00 * m00 + m10 * m10)
    return (m00 / nh, m10 / nh) if nh > 1e-6 else (0.0, 0.0)


def _channels(q, fx, fy, fz) -> tuple:
    """The integrated channels of one IMU sample: the specific force in the gyro frame G (``q`` = q_GB)
    and its G-vertical component times the cosine and sine of the body's heading in G (the heading terms
    of the affine fit)."""
    a0, a1, a2 = rotate(q, fx, fy, fz)
    c, sn = _heading_cs(q)
    return a0, a1, a2, a2 * c, a2 * sn


class VisionDelayEstimator:
    """``push_imu(t, a_world)`` at the IMU rate, ``push_vision(t_stamp, r)`` per fix; :attr:`delay` is
    the delay to use (the estimate when :attr:`applied`, else the configured value)."""

    def __init__(self, params: dict | None = None, profile: str = "vicon"):
        p = validate(VISION_DELAY_PARAMS, params or {})
        if p["span"] == 0.0:
            p["span"] = SPAN_BY_PROFILE.get(profile, SPAN_BY_PROFILE["vicon"])
        elif p["span"] < 0.02:
            raise ParamError(f"vision_delay.span = {p['span']!r} s: 0 (the profile's) or at least 0.02 s")
        self.p = p
        self._affine = p["model"] == "affine"
        #: the heading prior is on (it needs the affine model's map): attitudes are taken (push_attitude)
        self._prior_on = p["heading_prior_std"] > 0.0 and self._affine
        self.grid = np.arange(0.0, p["max"] + 0.5 * p["resolution"], p["resolution"])
        self._neg_grid = -self.grid
        #: the largest delay reported: ``max`` (the grid's last candidate can lie up to half a step beyond it)
        self.d_max = min(float(self.grid[-1]), float(p["max"]))
        self.configured = min(float(p["initial"]), self.d_max)
        self._cap = 4096
        self.reset()

    def reset(self) -> None:
        n = self.grid.size
        self._t = np.empty(self._cap)
        self._P = np.empty((self._cap, _NCH))    # double integrals of f_G and of the heading channels
        self._n = 0                        # rows of _t / _P written
        self._pend_t, self._pend_P = [], []  # newer rows not written yet (_sync: one block write per fix)
        self._t_prev = None                # stamp of the newest IMU sample kept
        self._p_last = (0.0,) * _NCH       # its row of _P
        self._lp_k = (None, None, 0.0)     # (h, tau, gain) of the bias low-pass's last step
        self._v = (0.0,) * _NCH
        self._a_prev = (0.0,) * _NCH
        self._q = (1.0, 0.0, 0.0, 0.0)            # q_GB, gyro-propagated
        self._w_prev = (0.0, 0.0, 0.0)
        self._bias_lp = None
        self._vis: deque = deque()
        self._S0 = 0.0
        self._Sx = np.zeros(3)             # sum of vision-side vectors x = D_vis - g_W
        self._Sy = np.zeros((n, 3))        # sum of IMU-side vectors y_j (gyro frame), per candidate
        self._B = np.zeros((n, 3, 3))      # sum of x y_j^T
        self._S2 = np.zeros(n)             # sum of |x|^2 + |y_j|^2
        self._Sxx = 0.0                    # affine model: sum |x|^2
        nz = 9 if self.p["heading_terms"] else 7
        self._Szz = np.zeros((n, nz, nz))  # ... sum z_j z_j^T, z_j = (y_j, tau y_j, 1[, h_j])
        self._Sxz = np.zeros((n, 3, nz))   # ... sum x z_j^T
        self._Sh = [0.0, 0.0]              # ... sum of the heading's (cos, sin) in G, for its spread
        self._qg_hist: deque = deque(maxlen=_QG_HIST)   # (t, q_GB) of the newest IMU samples
        self._att_pending = None           # an attitude estimate newer than the newest IMU sample
        self._q_wg = None                  # low-passed q_WG (the gyro frame against the world), its time
        self._t_wg = -math.inf
        self._yaw_rate_lp = math.inf       # world heading rate of the attitude estimate, low-passed (inf: not known)
        self._att_prev = None              # (t, heading) of the previous attitude estimate
        self._wg_ref = None                # q_WG the drift regression's headings are measured from
        self._wg_sums = [0.0] * 5          # forgotten sums of 1, t, t^2, psi, t psi (t from _wg_t0)
        self._wg_t0 = self._wg_tp = 0.0
        self._wg_k = (None, 1.0)           # (step, forgetting factor) of the drift regression's last sample
        self._zbuf, self._xbuf, self._wbuf = [], [], []    # rows not yet in Szz / Sxz (_flush)
        self._t_last = None
        self._t_solve = -math.inf
        self._block_t0 = None              # start of the current window (None: at its first update)
        self._t_scale = self._t_ref = 0.0  # lazy forgetting: sums are scaled to t_scale; tau is (t2 - t_ref)
        self._acc_ssr = np.zeros(n)        # accumulated residual sum of squares per candidate (finished windows)
        self._acc_n = 0.0                  # ... and their forgotten sample count
        self._t_break = -math.inf          # updates whose IMU span reaches back to here are skipped
        self.breaks = 0                    # gyro-frame breaks (IMU gaps: the current window closed there)
        self.windows = 0                   # finished windows in the accumulated evidence
        self.changes = 0                   # times the accumulated evidence was dropped (delay change)
        self.estimate = self.configured
        self.std = math.inf
        self.observable = False
        self.differs = False               # the evidence has rejected the configured delay (keep_sigma)
        self._t_differs = None             # since when the estimate has disagreed with it
        self.rejected = 0
        self.updates = 0

    # ---- inputs -------------------------------------------------------------------------------------
    def push_imu(self, t: float, f_b, gyro, bias=None) -> None:
        """One IMU sample: specific force (m/s^2) and body rates (rad/s), body frame, at ``t`` (s,
        increasing). ``bias``: the gyro bias estimate of this sample (rad/s; the rates are corrected with
        its low-pass, ``bias_smooth_s``); None: ``gyro`` is used as it is (already corrected). The gyro
        frame drifts with the rate error left."""
        fx, fy, fz = float(f_b[0]), float(f_b[1]), float(f_b[2])
        wx, wy, wz = float(gyro[0]), float(gyro[1]), float(gyro[2])
        if bias is not None:
            bx, by, bz = float(bias[0]), float(bias[1]), float(bias[2])
            if math.isfinite(bx + by + bz) and max(abs(bx), abs(by), abs(bz)) < 1.0:
                lp = self._bias_lp
                if lp is None:
                    self._bias_lp = lp = [bx, by, bz]
                else:
                    h = t - self._t_prev if self._t_prev is not None else 0.0
                    tau = self.p["bias_smooth_s"]
                    # first-order low-pass; the gain is in [0, 1] for any h (h <= 0 leaves it unchanged);
                    # the last step's gain is reused for the same step (the IMU's period)
                    lk = self._lp_k
                    if lk[0] == h and lk[1] == tau:
                        k = lk[2]
                    else:
                        k = 1.0 if tau <= 0.0 else (1.0 - math.exp(-h / tau) if h > 0.0 else 0.0)
                        self._lp_k = (h, tau, k)
                    lp[0] += k * (bx - lp[0]); lp[1] += k * (by - lp[1]); lp[2] += k * (bz - lp[2])
            lp = self._bias_lp
            if lp is not None:
                wx, wy, wz = wx - lp[0], wy - lp[1], wz - lp[2]
        if not (math.isfinite(t) and math.isfinite(fx + fy + fz) and math.isfinite(wx + wy + wz)
                and max(abs(fx), abs(fy), abs(fz)) < 1e4 and max(abs(wx), abs(wy), abs(wz)) < 1e3):
            self.rejected += 1
            return
        tp = self._t_prev
        if tp is None:
            self._pend_t.append(t)
            self._pend_P.append((0.0,) * _NCH)
            self._t_prev, self._p_last = t, (0.0,) * _NCH
            self._a_prev = _channels(self._q, fx, fy, fz)
            self._w_prev = (wx, wy, wz)
            return
        dt = t - tp
        if not dt > 0.0:
            self.rejected += 1
            return
        if dt >= 0.1:
            # an IMU gap: the rotation over it is unknown, so G breaks; no update reaches back across the
            # gap, so the integrals skip it (integrating over a long gap would only grow their magnitude)
            self._frame_break(t)
            dt = 0.0
        else:
            # the samples are instantaneous at their stamps (quad_sim.sensors.ImuModel, a MEMS IMU read
            # out at its data-ready time): the rotation over [t_prev, t] is that of the interval's mean
            # rate, as the trapezoid below integrates the specific force. Holding either end's rate
            # (zero-order hold) turns the frame G half a sample early or late, which the horizontal
            # specific force (mostly tilt times thrust) carries into the delay estimate. On floats:
            # q <- q (x) exp(w_mean dt / 2), the operations of rotations.quat_integrate
            wp = self._w_prev
            h = 0.5 * dt
            q0, q1, q2, q3 = quat_mul_t(self._q, quat_from_rotvec_t((wp[0] + wx) * h, (wp[1] + wy) * h,
                                                                    (wp[2] + wz) * h))
            nq = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
            self._q = (q0 / nq, q1 / nq, q2 / nq, q3 / nq) if nq > 1e-9 else (1.0, 0.0, 0.0, 0.0)
        self._w_prev = (wx, wy, wz)
        a = _channels(self._q, fx, fy, fz)
        if self._n + len(self._pend_t) == self._cap:
            self._sync()
            self._compact()
        h = 0.5 * dt
        v0, v1, v2, v3, v4 = self._v
        b0, b1, b2, b3, b4 = self._a_prev
        a0, a1, a2, a3, a4 = a
        nv = (v0 + h * (b0 + a0), v1 + h * (b1 + a1), v2 + h * (b2 + a2), v3 + h * (b3 + a3), v4 + h * (b4 + a4))
        p0, p1, p2, p3, p4 = self._p_last
        row = (p0 + h * (v0 + nv[0]), p1 + h * (v1 + nv[1]), p2 + h * (v2 + nv[2]), p3 + h * (v3 + nv[3]),
               p4 + h * (v4 + nv[4]))
        self._pend_t.append(t)
        self._pend_P.append(row)
        self._t_prev, self._p_last = t, row
        self._v, self._a_prev = nv, a
        if self._prior_on:
            self._qg_hist.append((t, self._q))
            ap = self._att_pending
            if ap is not None and ap[0] <= t + 1e-7:
                self._att_pending = None
                self.push_attitude(*ap)

    def _sync(self) -> None:
        """Write the pending IMU rows into ``_t`` / ``_P`` (one block; push_imu keeps them within the buffer)."""
        k = len(self._pend_t)
        if k:
            n = self._n
            self._t[n:n + k] = self._pend_t
            self._P[n:n + k] = self._pend_P
            self._n = n + k
            self._pend_t.clear()
            self._pend_P.clear()

    def _compact(self) -> None:
        """Drop IMU history older than the search needs; grow the buffer when all of it is needed. The
        kept double integral is rebased by a linear function of time (which cancels in every second
        difference), with the velocity state reduced by the same slope, so the numbers stay small."""
        keep = self.p["max"] + 2.0 * self.p["span"] + _HIST_MARGIN + 1.0
        n = self._n
        i0 = int(np.searchsorted(self._t[:n], self._t[n - 1] - keep))
        i0 = max(0, min(i0, n - 2))
        m = n - i0
        if m > self._cap // 2:
            self._cap *= 2
            self._t = np.resize(self._t, self._cap)
            self._P = np.resize(self._P, (self._cap, _NCH))
        else:
            self._t[:m] = self._t[i0:n]
            self._P[:m] = self._P[i0:n]
            self._n = m
        n = self._n
        t0, P0 = self._t[n - 1], self._P[n - 1].copy()
        self._P[:n] -= P0 + np.outer(self._t[:n] - t0, self._v)
        self._v = (0.0,) * _NCH
        self._p_last = tuple(self._P[n - 1].tolist())

    def push_attitude(self, t: float, q_wb) -> None:
        """The attitude estimate q_WB (scalar first) of the IMU sample at ``t``: with the gyro frame's q_GB of
        the same sample it gives the gyro frame against the world, q_WG = q_WB q_GB^-1, low-passed over
        ``_HEADING_LP_S``, whose heading the fit's prior is centred on (``heading_prior_std``). Only that
        heading is used: the attitude estimate's tilt errors (it lags during accelerations) do not enter the
        fit. An estimate for a sample not pushed yet waits for it."""
        if not self._prior_on:
            return
        try:
            t = float(t)
            a0, a1, a2, a3 = float(q_wb[0]), float(q_wb[1]), float(q_wb[2]), float(q_wb[3])
            if len(q_wb) != 4:
                raise ValueError("not a quaternion")
        except (TypeError, ValueError, IndexError):
            self.rejected += 1
            return
        n2 = a0 * a0 + a1 * a1 + a2 * a2 + a3 * a3
        nq = math.sqrt(n2) if math.isfinite(n2) else 0.0
        if not (math.isfinite(t) and abs(nq - 1.0) < 0.1):       # an attitude estimate is a unit quaternion
            self.rejected += 1
            return
        hist = self._qg_hist
        if not hist or t > hist[-1][0] + 1e-7:
            self._att_pending = (t, (a0 / nq, a1 / nq, a2 / nq, a3 / nq))
            return
        q_gb = None
        for tk, qk in reversed(hist):
            if abs(tk - t) <= 1e-7:
                q_gb = qk
                break
            if tk < t:
                break
        if q_gb is None or t <= self._t_break:
            return
        qa = (a0 / nq, a1 / nq, a2 / nq, a3 / nq)
        # the vehicle's heading rate in the world (signed, low-passed): the gate of the prior
        psi = yaw_from_quat(qa)
        ap = self._att_prev
        if ap is not None and 0.0 < t - ap[0] <= 0.5:
            rate = math.remainder(psi - ap[1], 2.0 * math.pi) / (t - ap[0])
            yr = self._yaw_rate_lp
            self._yaw_rate_lp = rate if not math.isfinite(yr) else yr + min((t - ap[0]) / _HEADING_LP_S, 1.0) * (rate - yr)
        elif ap is None or t - ap[0] > 0.5:
            self._yaw_rate_lp = math.inf
        self._att_prev = (t, psi)
        w = quat_mul_t(qa, quat_conj_t(q_gb))
        if abs(self._yaw_rate_lp) < self.p["heading_prior_max_rate"]:
            self._drift_sample(t, w)
        old = self._q_wg
        if old is None or t - self._t_wg > 1.0:
            self._q_wg = w
        else:
            if old[0] * w[0] + old[1] * w[1] + old[2] * w[2] + old[3] * w[3] < 0.0:
                w = (-w[0], -w[1], -w[2], -w[3])             # the same rotation, on old's side
            k = min(max(t - self._t_wg, 0.0) / _HEADING_LP_S, 1.0)
            m0 = old[0] + k * (w[0] - old[0])
            m1 = old[1] + k * (w[1] - old[1])
            m2 = old[2] + k * (w[2] - old[2])
            m3 = old[3] + k * (w[3] - old[3])
            nm = math.sqrt(m0 * m0 + m1 * m1 + m2 * m2 + m3 * m3)
            self._q_wg = (m0 / nm, m1 / nm, m2 / nm, m3 / nm) if nm > 1e-9 else w
        self._t_wg = t

    def _drift_sample(self, t: float, w) -> None:
        """One heading of the gyro frame against the world (q_WG from the attitude estimate, the vehicle not
        turning) into the regression of its drift: sums forgotten over ``window``, headings about the world
        vertical measured from a reference q_WG (the first one after a frame break)."""
        ref = self._wg_ref
        psi = 0.0
        if ref is not None:
            d = quat_mul_t(w, quat_conj_t(ref))                      # world -> world: rotation since ref
            if d[0] < 0.0:
                d = (-d[0], -d[1], -d[2], -d[3])
            psi = 2.0 * math.atan2(d[3], d[0])                       # its angle about the world vertical
        if ref is None or abs(psi) > 0.5:  # first, or far from the reference (a long drift, a heading reset)
            self._wg_ref, self._wg_sums = w, [0.0] * 5
            self._wg_t0 = self._wg_tp = t
            psi = 0.0
        h = max(t - self._wg_tp, 0.0)
        lk = self._wg_k
        if lk[0] == h:
            k = lk[1]                      # the last sample's factor, for the same step
        else:
            k = math.exp(-h / self.p["window"])
            self._wg_k = (h, k)
        x = t - self._wg_t0
        sm = self._wg_sums
        sm[0] = k * sm[0] + 1.0
        sm[1] = k * sm[1] + x
        sm[2] = k * sm[2] + x * x
        sm[3] = k * sm[3] + psi
        sm[4] = k * sm[4] + x * psi
        self._wg_tp = t

    def _drift_rate(self) -> float:
        """The gyro frame's heading drift against the world (rad/s) from the regression: 0 until its samples
        span at least 2 s (standard deviation of their times above 0.5 s)."""
        s0, s1, s2, s3, s4 = self._wg_sums
        den = s0 * s2 - s1 * s1
        if not (s0 >= 100.0 and den > 0.25 * s0 * s0 and den > 1e-9 * max(s0 * s2, 1e-300)):
            return 0.0
        r = (s0 * s4 - s1 * s3) / den
        return r if math.isfinite(r) and abs(r) < 0.1 else 0.0

    def push_vision(self, t_stamp: float, r) -> None:
        """A vision position (m, NED) stamped ``t_stamp`` (s; stamp = capture time + the unknown delay)."""
        rx, ry, rz = (float(c) for c in r)
        if not (math.isfinite(t_stamp) and math.isfinite(rx) and math.isfinite(ry) and math.isfinite(rz)):
            self.rejected += 1
            return
        vis = self._vis
        if vis and t_stamp <= vis[-1][0]:
            self.rejected += 1
            return
        vis.append((t_stamp, (rx, ry, rz)))
        span = self.p["span"]
        while len(vis) > 2 and vis[1][0] <= t_stamp - 2.0 * span:
            vis.popleft()
        self._sync()
        if not self.p["enabled"] or len(vis) < 3 or self._n < 2:
            return
        t1, r1 = vis[0]
        t3, r3 = vis[-1]
        if t3 - t1 < 1.5 * span:
            return
        mid = 0.5 * (t1 + t3)
        # the inner fix nearest the middle (the earlier one of a tie): the stamps increase, so the nearest
        # is one of the two around mid
        i = bisect_left(vis, mid, 1, len(vis) - 1, key=_stamp)
        if i > len(vis) - 2 or (i > 1 and abs(vis[i - 1][0] - mid) <= abs(vis[i][0] - mid)):
            i -= 1
        t2, r2 = vis[i]
        self._update(t1, t2, t3, r1, r2, r3)

    # ---- estimation ---------------------------------------------------------------------------------
    def _update(self, t1, t2, t3, r1, r2, r3) -> None:
        h1, h2 = t2 - t1, t3 - t2
        if not (h1 > 1e-6 and h2 > 1e-6):
            return
        w1, w3 = 1.0 / h1, 1.0 / h2
        w2 = -(w1 + w3)
        scale = 2.0 / (t3 - t1)
        g = self.grid
        n = self._n
        tt = self._t[:n]
        if t1 - g[-1] < tt[0] or t3 > tt[-1] + 0.05:      # IMU history does not cover every candidate yet
            return
        if t1 - g[-1] <= self._t_break:                 # the IMU span reaches back across a frame break
            return
        # vision side: kernel-mean acceleration minus gravity = kernel-mean specific force, world frame
        x = np.array((scale * (w1 * r1[0] + w2 * r2[0] + w3 * r3[0]),
                      scale * (w1 * r1[1] + w2 * r2[1] + w3 * r3[1]),
                      scale * (w1 * r1[2] + w2 * r2[2] + w3 * r3[2]) - G0))
        affine = self._affine
        heading = affine and self.p["heading_terms"]
        nch = _NCH if heading else 3
        PP = self._P[:n, :nch]
        # the same second difference of every channel at every candidate: linear interpolation of the
        # integrals at t_i - d_j (clamped at the ends as np.interp; the check above keeps them inside)
        m = g.size
        ng = self._neg_grid
        Q = _interp_rows(tt, PP, np.concatenate((ng + t1, ng + t2, ng + t3)))
        Y = (w1 * scale) * Q[0:m]
        Y += (w2 * scale) * Q[m:2 * m]
        Y += (w3 * scale) * Q[2 * m:]
        y = Y[:, 0:3]
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(Y))):
            self.rejected += 1
            return
        self._t_last = t3
        if self._block_t0 is None:
            self._block_t0 = t3
            self._t_scale = self._t_ref = t3
        elif self.p["memory"] > 0.0 and t3 - self._block_t0 >= self.p["window"]:
            self._close_window(t3)
        # forgetting lam = exp(-dt / window) per update, applied lazily: a new term enters with the weight
        # exp((t3 - t_scale) / window) and _settle scales every sum down to t_scale = now
        e = (t3 - self._t_scale) / self.p["window"]
        if e > 50.0:                       # a long gap: settle now rather than let the weight grow
            self._settle()
            e = 0.0
        wgt = math.exp(e)
        self._S0 += wgt
        if affine:
            # regressors z = (y, tau y, 1[, h]), tau = (t2 - t_ref) / window; _settle moves t_ref to the newest
            # update's t3 (every stored z -> T z, tau -> tau - shift / window); h: the heading channels'
            # second differences (the kernel-mean of f_z (cos, sin) psi_G)
            tau = (t2 - self._t_ref) / self.p["window"]
            z = np.empty((g.size, self._Szz.shape[-1]))
            z[:, 0:3] = y
            z[:, 3:6] = tau * y
            z[:, 6] = 1.0
            if heading:
                z[:, 7:9] = Y[:, 3:5]
            self._Sxx += wgt * float(x @ x)
            # the outer products go into the sums in batches (_flush: one matrix product per batch)
            self._zbuf.append(z)
            self._xbuf.append(x)
            self._wbuf.append(wgt)
            if len(self._wbuf) >= _BATCH:
                self._flush()
            if heading:
                c, sn = _heading_cs(self._q)
                sh = self._Sh
                sh[0] += wgt * c
                sh[1] += wgt * sn
        else:
            self._Sx += wgt * x
            yw = wgt * y
            self._Sy += yw
            self._B += x[None, :, None] * yw[:, None, :]
            self._S2 += wgt * (float(x @ x) + np.einsum("ij,ij->i", y, y))
        self.updates += 1
        if t3 - self._t_solve >= self.p["solve_period"]:
            self._t_solve = t3
            self._solve(t3)

    def _flush(self) -> None:
        """Add the batched regressor rows to the affine sums: ``Szz += sum w z z^T``, ``Sxz += sum w x z^T``."""
        if not self._wbuf:
            return
        Z = np.stack(self._zbuf, axis=1)                      # (candidates, k, nz)
        X = np.array(self._xbuf)                              # (k, 3)
        Zw = Z * np.array(self._wbuf)[None, :, None]
        self._Szz += np.matmul(Zw.transpose(0, 2, 1), Z)
        self._Sxz += np.matmul(X.T[None], Zw)
        self._zbuf.clear()
        self._xbuf.clear()
        self._wbuf.clear()

    def _settle(self) -> None:
        """Apply the pending forgetting (every sum scaled to the newest update) and move the affine
        model's time reference to the newest update (tau = time before it over ``window``)."""
        self._flush()
        t = self._t_last
        if t is None:
            return
        affine = self._affine
        k = math.exp(-(t - self._t_scale) / self.p["window"])
        if k != 1.0:
            self._S0 *= k
            if affine:                     # only the selected model's sums are kept (_update)
                self._Sxx *= k
                self._Szz *= k
                self._Sxz *= k
                self._Sh[0] *= k
                self._Sh[1] *= k
            else:
                self._Sx *= k
                self._Sy *= k
                self._B *= k
                self._S2 *= k
            self._t_scale = t
        s_ = (t - self._t_ref) / self.p["window"]
        if s_ != 0.0 and affine:
            Szz, Sxz = self._Szz, self._Sxz
            # rows/columns 3..5 (tau y) -= s_ * rows/columns 0..2 (y): T = [[I,0,0],[-s I,I,0],[0,0,1]]
            Szz[:, 3:6, :] -= s_ * Szz[:, 0:3, :]
            Szz[:, :, 3:6] -= s_ * Szz[:, :, 0:3]
            Sxz[:, :, 3:6] -= s_ * Sxz[:, :, 0:3]
        self._t_ref = t

    def _close_window(self, t: float, judge: bool = True) -> None:
        """The current window is full: its residual curve (sum of squares per candidate) joins the
        accumulated one, which is forgotten over ``memory``, and the sums restart for the next window with
        a frame fit of their own. A finished window whose own estimate is observable and disagrees with the
        accumulated one by more than ``change_sigma`` combined standard deviations replaces it (the delay
        changed): only windows of some length are compared (``judge``: a full one, or half of one closed
        early by a frame break), a young window's fit is too poorly conditioned to judge."""
        self._settle()
        n0 = self._S0
        if n0 >= self.p["min_samples"]:
            J = self.cost(prior=False)
            if judge and self._acc_n > 0.0:
                d_w, s_w = self._minimum(J, n0)
                d_a, s_a = self._minimum(self._acc_ssr / self._acc_n, self._acc_n)
                # at least two grid steps apart: the parabola's refinement of a sharp curve is biased by
                # a fraction of a step, which a very small standard deviation would call a change
                tol = max(self.p["change_sigma"] * math.hypot(s_w, s_a), 2.0 * self.p["resolution"])
                if s_w < self.p["std_use"] and math.isfinite(s_a) and abs(d_w - d_a) > tol:
                    self._acc_ssr[:] = 0.0
                    self._acc_n = 0.0
                    self.windows = 0
                    self.changes += 1
                    self.differs = False       # the new delay is tested against the configured one afresh
                    self._t_differs = None
            lam = math.exp(-(t - self._block_t0) / self.p["memory"])
            self._acc_ssr = lam * self._acc_ssr + J * n0
            self._acc_n = lam * self._acc_n + n0
            self.windows += 1
        self._restart_sums()
        self._block_t0 = self._t_scale = self._t_ref = t

    def _restart_sums(self) -> None:
        """Empty the current window's sums (its frame fit starts afresh)."""
        self._zbuf.clear()
        self._xbuf.clear()
        self._wbuf.clear()
        self._S0 = 0.0
        self._Sx[:] = 0.0
        self._Sy[:] = 0.0
        self._B[:] = 0.0
        self._S2[:] = 0.0
        self._Sxx = 0.0
        self._Szz[:] = 0.0
        self._Sxz[:] = 0.0
        self._Sh = [0.0, 0.0]

    def _frame_break(self, t: float) -> None:
        """G broke at ``t`` (an IMU gap: the rotation over it is unknown): the current window closes
        there (its evidence, self-consistent up to the break, joins the accumulated curve as a finished
        window's would, judged for a delay change if it spanned half a window), the next starts with a frame
        fit of its own, and no update whose IMU span reaches back before ``t`` enters. With ``memory`` 0 (no
        accumulated evidence) the window is dropped."""
        if self._block_t0 is not None and self.p["memory"] > 0.0:
            # judged for a delay change when it spanned half a window (gaps more often than a window
            # would otherwise never let a change be seen)
            self._close_window(t, judge=t - self._block_t0 >= 0.5 * self.p["window"])
        else:
            self._settle()
            self._restart_sums()
            self._block_t0 = None
        self._t_break = t
        self._q_wg = None                  # G broke: its attitude against the world is learnt afresh
        self._wg_ref = None
        self._att_pending = None
        self._qg_hist.clear()
        self.breaks += 1

    def heading_spread(self) -> float:
        """Circular standard deviation of the body's heading in G over the current window (rad; inf
        before any update or for headings spread evenly)."""
        self._settle()
        r = math.hypot(self._Sh[0], self._Sh[1]) / self._S0 if self._S0 > 0.0 else 0.0
        return math.sqrt(-2.0 * math.log(r)) if 1e-12 < r <= 1.0 else (0.0 if r > 1.0 else math.inf)

    def cost(self, prior: bool = True) -> np.ndarray:
        """Residual variance per candidate delay (m^2/s^4) left by the fit of :attr:`p` ``model`` (with the
        heading prior where it applies, ``prior``)."""
        self._settle()
        return self._cost_affine(prior) if self._affine else self._cost_rotation()

    def _cost_affine(self, use_prior: bool = True) -> np.ndarray:
        """Least squares ``x = A y + B tau y + c`` per candidate: residual variance
        ``(Sxx - tr(Sxz Szz^-1 Sxz^T)) / S0``. A ridge of 1e-9 of each regressor's mean square keeps
        ``Szz`` invertible when the motion does not span every regressor (hover: y constant)."""
        S0 = max(self._S0, 1e-12)
        Szz, Sxz = self._Szz, self._Sxz
        if Szz.shape[-1] > 7 and not self.heading_spread() >= self.p["heading_spread_min"]:
            Szz, Sxz = Szz[:, :7, :7], Sxz[:, :, :7]
        d = np.einsum("ijj->ij", Szz)
        ridge = 1e-9 * np.maximum(d, 1e-12)
        A = Szz + ridge[:, :, None] * np.eye(Szz.shape[-1])[None]
        nz = A.shape[-1]
        prior = self._heading_prior(nz) if use_prior else None
        rhs = np.transpose(Sxz, (0, 2, 1))
        if prior is not None:
            gcols = np.transpose(prior[1], (1, 0, 2)).reshape(nz, 4)      # (regressor, prior * column)
            rhs = np.concatenate((rhs, np.broadcast_to(gcols, (A.shape[0], nz, 4))), axis=2)
        try:
            Wx = np.linalg.solve(A, rhs)      # (n, 7 or 9, 3[+4])
        except np.linalg.LinAlgError:
            return np.full(self.grid.size, max(self._Sxx / S0, 0.0))
        W = Wx[:, :, 0:3]
        fit = np.einsum("ikj,ijk->i", Sxz, W)
        J = (self._Sxx - fit) / S0
        J = np.where(np.isfinite(J), np.maximum(J, 0.0), max(self._Sxx / S0, 0.0))
        if prior is not None:
            J = self._with_heading_prior(J, W, Wx[:, :, 3:7], prior, S0)
        return J

    def _heading_prior(self, nz: int):
        """(M_WG, G, centres, sigmas) of the heading prior, or None where it does not apply: ``heading_prior_std``
        0, no attitude estimate within the last second, or the vehicle turning (``heading_prior_max_rate``).
        The fit's rotation about the world vertical at the newest update is
        ``eps_A = (row_1(A) . m_0 - row_0(A) . m_1) / 2`` (m_i: row i of the prior's M_WG), and its drift per unit
        of tau the same of B; G holds their gradients in the two horizontal rows' regressor coefficients."""
        if not self._prior_on or self._q_wg is None or self._t_last is None:
            return None
        if not (self._t_last - self._t_wg <= 1.0) or not abs(self._yaw_rate_lp) < self.p["heading_prior_max_rate"]:
            return None
        M = np.asarray(dcm_from_quat(self._q_wg), dtype=float)
        Gm = np.zeros((2, nz, 2))            # (prior, regressor, column of W)
        Gm[0, 0:3, 0] = -0.5 * M[1]
        Gm[0, 0:3, 1] = 0.5 * M[0]
        Gm[1, 3:6, 0] = -0.5 * M[1]
        Gm[1, 3:6, 1] = 0.5 * M[0]
        # the low-passed q_WG trails a drifting heading by _HEADING_LP_S: the map's rotation at the newest
        # update lies ahead of it by the drift over that lag and over the time since the attitude
        rate = self._drift_rate()
        c = np.array([rate * (self._t_last - self._t_wg + _HEADING_LP_S), rate * self.p["window"]])
        sig = np.array([self.p["heading_prior_std"], self.p["heading_drift_std"]])
        return M, Gm, c, sig

    def _with_heading_prior(self, J, W, SinvG, prior, S0: float):
        """The residual curve with the heading priors: penalties ``((eps_k - c_k) / sigma_k)^2`` times the residual
        variance leave ``r^T (Lam^-1 + G^T H^-1 G)^-1 r`` more sum of squares per candidate (r: the free fit's
        eps minus the centres; H: the normal matrix of the two horizontal rows; a rank-two update)."""
        M, Gm, c, sig = prior
        sig2 = max(float(np.min(J)), 1e-18)                       # residual variance per sample
        lam_inv = (sig * sig) / sig2                              # (2,)
        # eps_k of the free fit: sum over regressors and columns of G[k] * W
        eps = np.einsum("kzc,nzc->nk", Gm, W[:, :, 0:2])
        r = eps - c[None, :]
        # G^T H^-1 G: SinvG (n, nz, 2 priors * 2 columns) = A^-1 [G_k[:, col]]
        Sg = SinvG.reshape(SinvG.shape[0], SinvG.shape[1], 2, 2)     # (n, nz, prior, column)
        GHG = np.einsum("kzc,nzlc->nkl", Gm, Sg)
        Mx = GHG + np.diag(lam_inv)[None]
        try:
            sol = np.linalg.solve(Mx, r[:, :, None])[:, :, 0]
        except np.linalg.LinAlgError:
            return J
        dJ = np.einsum("nk,nk->n", r, sol) / S0
        return J + np.where(np.isfinite(dJ) & (dJ > 0.0), dJ, 0.0)

    def _cost_rotation(self) -> np.ndarray:
        """Residual variance per candidate delay after the best constant rotation between the gyro frame
        and the world and the best constant offset (Wahba's problem by SVD; m^2/s^4)."""
        S0 = max(self._S0, 1e-12)
        mx = self._Sx / S0
        my = self._Sy / S0
        # centred second moments: sum |x - mx|^2 + |y - my|^2 and the cross-covariance
        ss = self._S2 / S0 - float(mx @ mx) - np.einsum("ij,ij->i", my, my)
        C = self._B / S0 - mx[None, :, None] * my[:, None, :]
        try:
            sv = np.linalg.svd(C, compute_uv=False)
        except np.linalg.LinAlgError:
            return np.maximum(ss, 0.0)
        # a proper rotation: the smallest singular value counts negative where det C < 0
        # (det C = det U det S det V^T with det S >= 0, so its sign is that of det U det V^T)
        a = C.reshape(-1, 9)
        det = (a[:, 0] * (a[:, 4] * a[:, 8] - a[:, 5] * a[:, 7]) - a[:, 1] * (a[:, 3] * a[:, 8] - a[:, 5] * a[:, 6])
               + a[:, 2] * (a[:, 3] * a[:, 7] - a[:, 4] * a[:, 6]))
        sv[:, 2] *= np.where(det < 0.0, -1.0, 1.0)
        return np.maximum(ss - 2.0 * sv.sum(axis=1), 0.0)

    def _minimum(self, J: np.ndarray, n_eff: float) -> tuple:
        """(delay, std) of a residual-variance curve ``J`` over ``n_eff`` samples: the grid minimum refined
        by a parabola through its neighbours, std ``sqrt(J_min / (n_eff c))`` with ``c`` the curvature
        (inf where the curve has none)."""
        k = int(np.argmin(J))
        res = float(self.grid[1] - self.grid[0]) if self.grid.size > 1 else 1.0
        d = float(self.grid[k])
        c = 0.0
        if J.size >= 3:
            # the parabola through the minimum and its neighbours; at an end of the grid (a stream stamped
            # at capture: the true delay is 0) through the three end points, its vertex clamped below
            kk = min(max(k, 1), J.size - 2)
            jm, j0, jp = float(J[kk - 1]), float(J[kk]), float(J[kk + 1])
            curv = jm - 2.0 * j0 + jp                 # = 2 c res^2 for J = J0 + c (d - d*)^2
            if curv > 0.0:
                d = float(self.grid[kk]) + res * 0.5 * (jm - jp) / curv
                c = curv / (2.0 * res * res)
        std = math.sqrt(max(float(J[k]), 1e-30) / (n_eff * c)) if c > 0.0 and n_eff > 1.0 else math.inf
        return min(max(d, 0.0), self.d_max), std

    def _solve(self, t: float) -> None:
        J = self.cost()
        n_eff = self._S0
        acc_n = self._acc_n
        if acc_n > 0.0:
            # the finished windows' evidence plus the current window's once it holds min_samples (a younger
            # window's curve is an over-fitted sliver)
            if n_eff >= self.p["min_samples"]:
                J = (self._acc_ssr + J * n_eff) / (acc_n + n_eff)
                n_eff = acc_n + n_eff
            else:
                J = self._acc_ssr / acc_n
                n_eff = acc_n
        self.estimate, self.std = self._minimum(J, n_eff)
        if self.observable:
            self.observable = self.std < 2.0 * self.p["std_use"]
        else:
            self.observable = self.std < self.p["std_use"] and n_eff >= self.p["min_samples"]
        self._test_configured(t)

    def _test_configured(self, t: float) -> None:
        """Latch :attr:`differs` once the observable estimate has disagreed with the configured delay (by
        more than ``keep_sigma`` standard deviations and ``keep_min``) without interruption for
        ``keep_hold`` up to ``t``: a young fit's estimate swings by more than its standard deviation says
        for a fraction of a second."""
        if self.differs:
            return
        if self.observable and abs(self.estimate - self.configured) > max(self.p["keep_min"],
                                                                      self.p["keep_sigma"] * self.std):
            if self._t_differs is None:
                self._t_differs = t
            self.differs = t - self._t_differs >= self.p["keep_hold"]
        else:
            self._t_differs = None

    @property
    def applied(self) -> bool:
        """The estimate is fused: observable (:attr:`observable`), the configured delay rejected by the evidence
        (:attr:`differs`) and ``apply`` set."""
        return self.observable and self.differs and self.p["apply"]

    @property
    def delay(self) -> float:
        """The delay to fuse with: the estimate while :attr:`applied`, else the configured value (s)."""
        return self.estimate if self.applied else self.configured

    def status(self) -> dict:
        return {"vision_delay_s": self.delay, "vision_delay_estimate_s": self.estimate,
                "vision_delay_std_s": self.std if math.isfinite(self.std) else -1.0,
                "vision_delay_in_use": self.applied, "vision_delay_observable": self.observable,
                "vision_delay_differs": self.differs, "vision_delay_configured_s": self.configured,
                "vision_delay_updates": self.updates, "vision_delay_rejected": self.rejected,
                "vision_delay_windows": self.windows, "vision_delay_changes": self.changes,
                "vision_delay_breaks": self.breaks}
