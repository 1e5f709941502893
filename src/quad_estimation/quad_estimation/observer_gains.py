"""Gain design of the fixed-gain position observer (thesis §8.1.1, eq. 8.7, Table 8.2).

The thesis designs ``K = [k1 k2 k3]`` with Matlab ``kalman(sys, Q, R)``, ``Q =
diag(E[w_a w_a^T], E[w_b w_b^T])``, ``R = E[v v^T]``. docs/thesis.md D-1 [D] shows that
Table 8.2 is reproduced exactly by the *continuous* steady-state Kalman gain of the
per-axis model (states r, v, b)::

    r_dot = v,   v_dot = a + b + w_a,   b_dot = w_b,   y = r + v

with ``Q = diag(w_a^2, w_b^2)``, ``R = v^2`` (the Table's numbers are used as standard
deviations / PSD square roots, docs/thesis.md E-33):

    ========  =====  =====  =====  ===================  ====================
    profile   w_a    w_b    v      Table 8.2 K          design_gains(...)
    ========  =====  =====  =====  ===================  ====================
    VICON     0.3    0.01   0.01   [7.8 30.3 1]         [7.78 30.26 1.00]
    webcam    0.3    0.01   0.02   [5.5 15.2 0.5]       [5.51 15.18 0.50]
    ========  =====  =====  =====  ===================  ====================

**Sampled-noise design** (:func:`sampled_design`, the VICON default). Table 8.2's numbers are
design knobs that were tuned in flight (the thesis: "minor tuning of the covariance is necessary",
"in-flight tuning is absolutely necessary"); read as stated sensor values they are not the PSDs
the CARE needs: the accelerometer is a *sampled* white noise of std ``sigma_a`` per sample at the
IMU period ``T_a`` and the vision a sampled white noise of std ``sigma_v`` per sample at its
period ``T_v``. Their continuous-equivalent PSDs are ``Q_a = sigma_a^2 T_a`` and
``R = sigma_v^2 T_v`` (the bias walk ``w_b`` is already a continuous random walk), which gives
(8.7) with ``w_a = sigma_a sqrt(T_a)``, ``v = sigma_v sqrt(T_v)``. With the thesis's own values
(``sigma_a`` = Table 8.2's w_a = 0.3 m/s^2 at the 1 kHz IMU, ``w_b`` = 0.01, ``sigma_v`` = Table
8.1's accuracy at its rate):

    ========  ==========================  ==================  =====================
    profile   sigma_v, rate               Table 8.2 K         sampled_design(...)
    ========  ==========================  ==================  =====================
    VICON     1 mm, 100 Hz                [7.8 30.3 1]        [14.8 109.4 100]
    webcam    5 cm, 25 Hz                 [5.5 15.2 0.5]      [2.13 2.27 1.0]
    ========  ==========================  ==================  =====================

The webcam result is about the set the estimation bench found by a sweep on a flight ([2.1 2.2
0.2]: 26.6 mm against 44.8 mm with Table 8.2; the sampled set itself gives 25.5 mm there), i.e. the
conversion, not a new tuning, explains the difference. For VICON the sampled design trusts the millimetre camera ~3x more than
Table 8.2 (whose ``v = 0.01`` m is ten times the VICON accuracy): the observer bandwidth rises
from sqrt(k2) = 5.5 to 10.5 rad/s and the accelerometer noise that the observer integrates into
``v_hat`` (and the position loop feeds back, K1 e_v) drops accordingly.

:func:`design_gains` solves that CARE with ``scipy.linalg.solve_continuous_are``;
:func:`error_covariance` gives the steady-state error covariance of the observer with
*any* fixed gain under a sampled measurement of std ``sigma`` at period ``T_s``
(continuous-equivalent R = sigma^2 T_s), used for the observer's covariance output, and
:func:`coast_covariance` its open-loop growth during a vision dropout.
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import expm, solve_continuous_are, solve_continuous_lyapunov

# thesis Table 8.2 (design values) and Table 8.1 (rate, latency) per vision system
# w_a, w_b, v: Table 8.2 design values; sigma_a: the same w_a read as the in-flight per-sample
# accelerometer std at imu_rate_hz; sigma_m: Table 8.1 accuracy per vision sample at rate_hz;
# default_gains: the set a profile uses by default ('sampled' or 'table', see the module docstring);
# heading_std: vision heading noise (rad) of the AHRS's heading update (eq. 4.20): VICON sub-degree, a
# webcam's marker heading several times worse (the simulator's webcam 0.03 rad)
PROFILES = {
    "vicon": {"w_a": 0.3, "w_b": 0.01, "v": 0.01, "delay_s": 0.040, "rate_hz": 100.0, "sigma_m": 0.001,
              "sigma_a": 0.3, "imu_rate_hz": 1000.0, "default_gains": "sampled", "heading_std": 0.01},
    # the webcam keeps Table 8.2 by default: a re-designed set has not yet been validated in the
    # topic-level stack (config/stack.yaml)
    "webcam": {"w_a": 0.3, "w_b": 0.01, "v": 0.02, "delay_s": 0.100, "rate_hz": 25.0, "sigma_m": 0.05,
               "sigma_a": 0.3, "imu_rate_hz": 1000.0, "default_gains": "table", "heading_std": 0.03},
}
TABLE_8_2 = {"vicon": (7.8, 30.3, 1.0), "webcam": (5.5, 15.2, 0.5)}

_A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
_G = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
_H = np.array([[1.0, 0.0, 0.0]])


def design_gains(w_a: float, w_b: float, v: float, with_bias: bool = True):
    """Continuous steady-state Kalman gain (eq. 8.7) of the per-axis observer model.

    Returns ``(K, P)``: ``K = (k1, k2, k3)`` (k3 = 0 when ``with_bias`` is False) and the
    3x3 steady-state covariance P of (r, v, b) solving A P + P A^T - P H^T R^-1 H P + G Q G^T = 0.
    """
    for name, x in (("w_a", w_a), ("w_b", w_b), ("v", v)):
        if not (x > 0.0) or not np.isfinite(x):
            raise ValueError(f"design_gains: {name} must be a positive finite number, got {x!r}")
    if with_bias:
        A, G, H = _A, _G, _H
        Q = np.diag([w_a * w_a, w_b * w_b])
    else:
        A, G, H = _A[:2, :2], _G[:2, :1], _H[:, :2]
        Q = np.array([[w_a * w_a]])
    R = np.array([[v * v]])
    P = solve_continuous_are(A.T, H.T, G @ Q @ G.T, R)
    K = (P @ H.T / (v * v)).ravel()
    if not with_bias:
        K = np.array([K[0], K[1], 0.0])
        P3 = np.zeros((3, 3))
        P3[:2, :2] = P
        P = P3
    return (float(K[0]), float(K[1]), float(K[2])), P


def profile_gains(profile: str):
    """Gains of a named profile ('vicon' | 'webcam') from its Table 8.2 design values."""
    p = PROFILES[profile]
    return design_gains(p["w_a"], p["w_b"], p["v"])[0]


def sampled_psd(sigma_a: float, imu_period: float, sigma_v: float, vision_period: float):
    """Continuous-equivalent design values ``(w_a, v)`` of sampled white noises (eq. 8.7 inputs):
    ``w_a = sigma_a sqrt(T_imu)``, ``v = sigma_v sqrt(T_vision)`` (PSD = variance x sample period)."""
    for name, x in (("sigma_a", sigma_a), ("imu_period", imu_period), ("sigma_v", sigma_v),
                    ("vision_period", vision_period)):
        if not (x > 0.0) or not np.isfinite(x):
            raise ValueError(f"sampled_psd: {name} must be a positive finite number, got {x!r}")
    return sigma_a * float(np.sqrt(imu_period)), sigma_v * float(np.sqrt(vision_period))


def sampled_design(sigma_a: float, imu_period: float, w_b: float, sigma_v: float, vision_period: float,
                   with_bias: bool = True):
    """Kalman gain (8.7) for per-sample noise stds: :func:`design_gains` on :func:`sampled_psd`.

    ``sigma_a``: accelerometer noise std per sample at period ``imu_period``; ``w_b``: bias random
    walk (m/s^2/sqrt(s)); ``sigma_v``: vision position noise std per sample at ``vision_period``.
    Returns ``(K, P)`` like :func:`design_gains`.
    """
    w_a, v = sampled_psd(sigma_a, imu_period, sigma_v, vision_period)
    return design_gains(w_a, w_b, v, with_bias=with_bias)


def profile_sampled_gains(profile: str, imu_period: float | None = None, vision_period: float | None = None):
    """:func:`sampled_design` of a named profile (its sigma_a, w_b, sigma_m and rates)."""
    p = PROFILES[profile]
    return sampled_design(p["sigma_a"], imu_period or 1.0 / p["imu_rate_hz"], p["w_b"], p["sigma_m"],
                          vision_period or 1.0 / p["rate_hz"])[0]


def error_covariance(K, w_a: float, w_b: float, sigma: float, period: float) -> np.ndarray:
    """Steady-state per-axis error covariance of the observer with fixed gain K.

    The vision sample (std ``sigma`` every ``period`` s, held in between, thesis §4.2.2, §8.1.1) acts
    like a continuous measurement of PSD ``sigma^2 period``. Solves
    (A - K H) P + P (A - K H)^T + G Q G^T + K R K^T = 0.
    """
    k = np.asarray(K, dtype=float).reshape(3, 1)
    Acl = _A - k @ _H
    Qn = _G @ np.diag([w_a * w_a, w_b * w_b]) @ _G.T + (sigma * sigma * period) * (k @ k.T)
    return solve_continuous_lyapunov(Acl, -Qn)


def coast_covariance(P0: np.ndarray, T: float, w_a: float, w_b: float) -> np.ndarray:
    """Open-loop growth of the per-axis (r, v, b) covariance over T seconds without vision.

    Exact discretisation (Van Loan) of r_dot = v, v_dot = b + w_a, b_dot = w_b.
    """
    if T <= 0.0:
        return np.array(P0, dtype=float)
    Phi, Qd = van_loan(_A, _G @ np.diag([w_a * w_a, w_b * w_b]) @ _G.T, T)
    return Phi @ P0 @ Phi.T + Qd


def van_loan(A: np.ndarray, Qc: np.ndarray, T: float) -> tuple:
    """Exact discretisation (Van Loan) of ``x_dot = A x + w``, ``E[w w^T] = Qc delta``, over ``T`` (s):
    ``(Phi, Qd)`` with ``P(T) = Phi P(0) Phi^T + Qd`` (Qd symmetrised). A 3x3 A (one axis of the observer)."""
    M = np.zeros((6, 6))
    M[:3, :3] = -A
    M[:3, 3:] = Qc
    M[3:, 3:] = A.T
    E = expm(M * T)
    Phi = E[3:, 3:].T
    Qd = Phi @ E[:3, 3:]
    return Phi, 0.5 * (Qd + Qd.T)
