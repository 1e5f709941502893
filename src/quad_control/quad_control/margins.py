"""Linearised loop models of design b2 and their stability margins (crossover, phase, gain, delay).

Each loop is modelled as it is flown (quad_control.rate_rd1, l1_rate, position_rd3; the
in-process flight core runs every level at the IMU rate), around hover, per axis, and broken at
the plant input (the actuator-side signal the controller computes). The frequency response of
every element is exact: continuous elements through ``scipy.signal.freqs``, the sampled controller
elements exactly as coded through ``scipy.signal.freqz`` at ``z = exp(j w T)``, the zero-order hold
``(1 - exp(-j w T)) / (j w T)`` and pure delays ``exp(-j w tau)`` (no Padé approximation).
Aliasing is neglected (valid well below the Nyquist frequency, where every crossover lies).

Rate loop (RD1, thesis eqs. (6.22)-(6.24), with L1 §7.2 eqs. (7.4)-(7.8)), per body axis:

* plant ``P = ZOH(T) e^{-s d} / (1 + tau_m s) / s`` (commanded angular acceleration -> rate;
  the NDI inversion (5.7) is exact for the nominal inertia, the thrust lag of ``F ~ n^2`` with a
  first-order rotor-speed lag is the same first-order lag), then the gyro low-pass ``F_g``;
* baseline ``u_b = B_f omega_d - K_omega omega_m`` (reference filter (6.22) discretised exactly
  as in rate_rd1);
* L1: with the piecewise-constant adaptation law (7.7) the predictor error obeys exactly
  ``e[k+1] = omega_m[k] - omega_m[k+1] + phi u_l[k]`` (``phi = (e^{K_sp T} - 1)/K_sp``,
  ``u_l`` the achieved acceleration through the predictor's motor-lag model), so
  ``sigma_hat = Gamma ((z^-1 - 1) omega_m + phi z^-1 M_d u)`` and ``u_a = -C(z) sigma_hat``.
  Where the plant matches the predictor model, ``sigma_hat = 0``: L1 changes the loop only by
  the unmodelled elements (sample hold, computation delay, gyro filter);
* loop ``L = P F_g (K_omega + C Gamma_w) / (1 + C Gamma_u M_d)``.

Vertical loop (RD3 z, eqs. (6.19)-(6.21), dynamic extension §6.1.2, acceleration feedback
§8.1.2.2), broken at the commanded acceleration ``a_c = -T_cmd / m``:

* plant ``a = ZOH(T_p) e^{-s d_p} ZOH(T) e^{-s d} / (1 + tau_m s) a_c``;
* controller ``a_c = I(z) j``, ``I(z) = T_p / (1 - z^-1)`` (the dynamic extension),
  ``j = -(K2 a_fb + K1 v_hat + K0 r_hat)``;
* ``a_fb`` per ``fz_source``: ``measured`` ``F_acc F_lpf a`` (accelerometer low-pass + the RD3
  2nd-order low-pass), ``model`` ``a_c``, ``complementary`` ``M_d a_c + F_lpf (F_acc a - M_d a_c)``;
* ``v_hat, r_hat`` from the delayed-vision observer (§4.2.2, §8.1.1, eqs. (8.4)-(8.6), replay
  of the delayed residual): exact for a perfect accelerometer; with an accelerometer low-pass the
  acceleration error ``eps = (F_acc - 1) a`` enters through the observer's error dynamics,
  delayed by the vision delay and re-propagated over it.

Horizontal loop (RD3 x), broken at the jerk ``j_x``: the inversion (6.20) at hover gives
``q_d = -(m / T) j_x``, the closed rate loop ``R`` realises it, the attitude integrates it and
``a_x = -g theta``, so ``a = ZOH(T_p) e^{-s d_p} R / s j``; ``a_fb = a`` (the attitude part of
``M_WB f + g`` is not low-passed, body drag neglected: it only adds damping),
``L = G (K2 + K1 / s + K0 / s^2)``. b2 has no separate attitude loop: the attitude is inside this
loop (the gravity-vector loop of the chapter 5 designs is not modelled here).

Margins: gain crossovers where ``|L| = 1`` (phase margin ``180 + arg L``, the smallest over all
crossovers), phase crossovers where ``arg L = -180 (mod 360)`` (gain margin ``|20 log10 |L||``,
the smallest: for the type-3 position loops the low-frequency crossing is a gain-*reduction*
margin), delay margin ``PM / w_c`` (smallest over the crossovers).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np
from scipy import signal

MIN_PHASE_MARGIN_DEG = 45.0
MIN_GAIN_MARGIN_DB = 6.0


@dataclass(frozen=True)
class LoopElements:
    """Every element of the loops besides the gains (SI units).

    Defaults: what the in-process flight core flies on the simulator with default parameters
    (1 kHz, ideal IMU, RD3 accelerometer low-pass 60 rad/s / 0.7 (§8.1.2.2) in the complementary f_z
    feedback, L1 on, VICON observer) plus one sample of computation delay (IMU sample -> rotor command of a
    flight computer); :func:`loop_elements` builds them from the parameter blocks.
    """
    tau_motor: float = 0.03          # s, first-order rotor-speed lag (controller model = plant)
    sample_time: float = 0.001       # s, rate loop period T
    compute_delay: float = 0.001     # s, IMU sample -> rotor command, besides the hold
    position_sample_time: float = 0.001   # s, position loop period T_p
    position_delay: float = 0.0      # s, estimate -> inner command (e.g. the topic hop of the ROS stack)
    gyro_lpf_hz: float = 0.0         # Hz, gyro first-order bandwidth (0 = none)
    gyro_delay: float = 0.0          # s, latency of the gyro sample the rate loop uses
    accel_sensor_lpf_hz: float = 0.0  # Hz, accelerometer first-order bandwidth (0 = none)
    accel_lpf_omega: float = 60.0    # rad/s, RD3 accelerometer 2nd-order low-pass (designs.base.COMMON_PARAMS)
    accel_lpf_zeta: float = 0.7
    fz_source: str = "complementary"  # measured | model | complementary (designs.base.COMMON_PARAMS)
    l1_enabled: bool = True
    l1_actuator_model: bool = True
    dist_rate_gain: float = 1.0      # b2 disturbance-rate feed-forward gain (quad_control.disturbance_rate; on by default)
    dist_lpf_omega: float = 60.0     # rad/s, its residual low-pass
    dist_lpf_zeta: float = 0.7
    vision_delay: float = 0.040      # s, observer profile delay
    observer_gains: tuple = (14.8, 109.4, 100.0)   # k1, k2, k3 of (8.6) (VICON profile, sampled design)

    def with_(self, **kw) -> "LoopElements":
        return replace(self, **kw)


@dataclass
class Margins:
    """Margins of one loop; ``None`` figures mean: no such crossing below the Nyquist frequency."""
    loop: str
    crossover_rad_s: float | None
    phase_margin_deg: float | None
    gain_margin_db: float | None
    delay_margin_s: float | None
    phase_crossover_rad_s: float | None = None
    detail: dict = field(default_factory=dict)

    @property
    def pm(self) -> float:
        return math.inf if self.phase_margin_deg is None else self.phase_margin_deg

    @property
    def gm(self) -> float:
        return math.inf if self.gain_margin_db is None else self.gain_margin_db

    def ok(self, pm_min: float = MIN_PHASE_MARGIN_DEG, gm_min: float = MIN_GAIN_MARGIN_DB) -> bool:
        return self.pm >= pm_min and self.gm >= gm_min

    def as_dict(self) -> dict:
        r = (lambda x, n: None if x is None else round(float(x), n))
        return {"crossover_rad_s": r(self.crossover_rad_s, 3), "phase_margin_deg": r(self.phase_margin_deg, 2),
                "gain_margin_db": r(self.gain_margin_db, 2), "delay_margin_ms": r(
                    None if self.delay_margin_s is None else 1e3 * self.delay_margin_s, 2)}


# ---------------------------------------------------------------------------- elements

def frequency_grid(el: LoopElements, n: int = 3000) -> np.ndarray:
    """Log grid from 0.01 rad/s to 0.95 x the Nyquist frequency of the slowest sampled level."""
    t = max(el.sample_time, el.position_sample_time)
    return np.logspace(-2.0, math.log10(0.95 * math.pi / t), n)


def _cont(w, num, den):
    return signal.freqs(num, den, worN=w)[1]


def _disc(w, T, num, den):
    """Response of a discrete element given in powers of z^-1 (freqz convention)."""
    return signal.freqz(num, den, worN=w * T)[1]


def _zoh(w, T):
    x = w * T
    return np.where(x > 1e-9, (1.0 - np.exp(-1j * x)) / (1j * np.maximum(x, 1e-300)), 1.0 + 0j)


def _delay(w, tau):
    return np.exp(-1j * w * tau)


def _lag_hz(w, f_hz):
    if f_hz <= 0.0:
        return np.ones_like(w, dtype=complex)
    wc = 2.0 * math.pi * f_hz
    return _cont(w, [wc], [1.0, wc])


def _first_order_disc(w, T, a):
    """``y[k] = y[k-1] + a (x[k] - y[k-1])`` (exact discretisation of a first-order lag)."""
    return _disc(w, T, [a], [1.0, -(1.0 - a)])


def actuator(w, el: LoopElements):
    """Commanded angular / vertical acceleration -> achieved: hold, computation delay, motor lag."""
    return _zoh(w, el.sample_time) * _delay(w, el.compute_delay) * _cont(w, [1.0], [el.tau_motor, 1.0])


def _position_hold(w, el: LoopElements):
    if el.position_sample_time > el.sample_time * 1.0001:
        h = _zoh(w, el.position_sample_time)
    else:
        h = np.ones_like(w, dtype=complex)
    return h * _delay(w, el.position_delay)


# ---------------------------------------------------------------------------- rate loop (RD1 + L1)

def _l1_terms(w, el: LoopElements, ksp: float, omega_c: float):
    """(Gamma_w, Gamma_u M_d, C) of the discrete L1 law (module docstring)."""
    T = el.sample_time
    e = math.exp(ksp * T)
    gamma = ksp * e / (1.0 - e)                    # (7.7), ~ -1/T; 1 - e > 0 for ksp < 0
    phi = (e - 1.0) / ksp
    zi = np.exp(-1j * w * T)
    g_w = gamma * (zi - 1.0)
    if el.l1_actuator_model:
        md = _first_order_disc(w, T, 1.0 - math.exp(-T / el.tau_motor))
    else:
        md = np.ones_like(w, dtype=complex)
    g_u = gamma * phi * zi * md
    c = _first_order_disc(w, T, 1.0 - math.exp(-omega_c * T))
    return g_w, g_u, c


def rate_loop(w, el: LoopElements, k_omega: float, k_f: float, ksp: float, omega_c: float):
    """(L, R): loop transfer at the actuator input and closed loop omega / omega_d."""
    T = el.sample_time
    p = actuator(w, el) / (1j * w)                 # true rate per commanded angular acceleration
    fg = _lag_hz(w, el.gyro_lpf_hz) * _delay(w, el.gyro_delay)
    if el.l1_enabled:
        g_w, g_u, c = _l1_terms(w, el, ksp, omega_c)
    else:
        g_w = g_u = c = np.zeros_like(w, dtype=complex)
    den = 1.0 + c * g_u
    L = p * fg * (k_omega + c * g_w) / den
    af = 1.0 - math.exp(-k_f * T)
    wf = _first_order_disc(w, T, af)
    bf = ((1.0 - np.exp(-1j * w * T)) / T + k_omega) * wf
    R = p * bf / den / (1.0 + L)
    return L, R


# ---------------------------------------------------------------------------- observer

def observer_error(w, el: LoopElements):
    """(E_r, E_v): estimate error per acceleration-input error ``eps`` of the replay observer (8.6)."""
    k1, k2, k3 = (float(k) for k in el.observer_gains)
    tau = el.vision_delay
    s = 1j * w
    # x_d = (sI - A)^-1 B e^{-s tau} eps, A = [[-k1,1,0],[-k2,0,1],[-k3,0,0]], B = [0,1,0]
    # characteristic polynomial s^3 + k1 s^2 + k2 s + k3; adj(sI - A) B column:
    det = s ** 3 + k1 * s ** 2 + k2 * s + k3
    xr = s / det                      # r component
    xv = (s * s + k1 * s) / det       # v component
    xb = -k3 / det                    # b component
    ed = np.exp(-s * tau)
    sr, sv, sb = xr * ed, xv * ed, xb * ed
    # propagation over the delay with the stored (erroneous) input
    i_v = np.where(np.abs(s * tau) > 1e-6, (1.0 - ed) / s, tau)
    i_r = np.where(np.abs(s * tau) > 1e-4, (1.0 - ed * (1.0 + s * tau)) / (s * s), 0.5 * tau * tau)
    er = sr + tau * sv + 0.5 * tau * tau * sb + i_r
    ev = sv + tau * sb + i_v
    return er, ev


# ---------------------------------------------------------------------------- position loops

def _pd3(k):
    return k[0], k[1], k[2]


def vertical_loop(w, el: LoopElements, k0: float, k1: float, k2: float):
    """Loop transfer of the RD3 z channel broken at the commanded acceleration ``-T_cmd / m``."""
    Tp = max(el.position_sample_time, el.sample_time)
    s = 1j * w
    pz = _position_hold(w, el) * actuator(w, el)
    integ = _disc(w, Tp, [Tp], [1.0, -1.0])
    fa = _lag_hz(w, el.accel_sensor_lpf_hz)
    wn, z = el.accel_lpf_omega, el.accel_lpf_zeta
    flpf = _cont(w, [wn * wn], [1.0, 2.0 * z * wn, wn * wn])
    if el.fz_source == "model":
        alpha, beta = 0.0, 1.0
    elif el.fz_source == "complementary":
        md = _first_order_disc(w, el.sample_time, 1.0 - math.exp(-el.sample_time / el.tau_motor))
        alpha, beta = flpf * fa, md * (1.0 - flpf)
    else:
        alpha, beta = flpf * fa, 0.0
    er, ev = observer_error(w, el)
    eps = fa - 1.0
    vf = 1.0 / s + ev * eps
    rf = 1.0 / (s * s) + er * eps
    # disturbance-rate feed-forward: j -= kappa s F_d (F_acc a - M_d a_c) (the residual's rate; its plant part
    # closes through the loop, its model part is the controller's own signal)
    kd = el.dist_rate_gain
    if kd > 0.0:
        wd, zd = el.dist_lpf_omega, el.dist_lpf_zeta
        sfd = kd * s * _cont(w, [wd * wd], [1.0, 2.0 * zd * wd, wd * wd])
        md_d = _first_order_disc(w, el.sample_time, 1.0 - math.exp(-el.sample_time / el.tau_motor))
        return pz * integ * (k2 * alpha + sfd * fa + k1 * vf + k0 * rf) / (1.0 + integ * (k2 * beta - sfd * md_d))
    return pz * integ * (k2 * alpha + k1 * vf + k0 * rf) / (1.0 + integ * k2 * beta)


def horizontal_loop(w, el: LoopElements, k0: float, k1: float, k2: float, rate_closed):
    """Loop transfer of the RD3 x channel broken at the jerk command."""
    s = 1j * w
    g = _position_hold(w, el) * rate_closed / s
    return g * (k2 + k1 / s + k0 / (s * s))


# ---------------------------------------------------------------------------- margins

def margins_from_response(w, L, loop: str = "") -> Margins:
    """Crossovers and margins of a loop frequency response ``L(jw)`` on an increasing grid ``w``."""
    mag = np.abs(L)
    ph = np.unwrap(np.angle(L))
    # anchor the unwrapped phase: at the lowest frequency it lies in (-360, 0] for these loops
    ph = ph - 2.0 * math.pi * math.ceil(ph[0] / (2.0 * math.pi) - 1e-12)
    lm = np.log(np.maximum(mag, 1e-300))
    lw = np.log(w)
    pms, wcs, dms = [], [], []
    idx = np.nonzero(np.sign(lm[:-1]) != np.sign(lm[1:]))[0]
    for i in idx:
        f = lm[i] / (lm[i] - lm[i + 1])          # lm[i] != lm[i+1] (sign change)
        wc = math.exp(lw[i] + f * (lw[i + 1] - lw[i]))
        phc = ph[i] + f * (ph[i + 1] - ph[i])
        pm = math.degrees(phc) + 180.0
        pms.append(pm)
        wcs.append(wc)
        dms.append(math.radians(pm) / wc if pm > 0.0 else 0.0)
    gms, wpcs = [], []
    q = (ph + math.pi) / (2.0 * math.pi)         # crosses an integer where arg L = -180 (mod 360)
    fl = np.floor(q)
    jdx = np.nonzero(fl[:-1] != fl[1:])[0]
    for i in jdx:
        target = max(fl[i], fl[i + 1])
        dq = q[i + 1] - q[i]
        f = (target - q[i]) / dq if dq != 0.0 else 0.0
        lmc = lm[i] + f * (lm[i + 1] - lm[i])
        gms.append(abs(20.0 * lmc / math.log(10.0)))
        wpcs.append(math.exp(lw[i] + f * (lw[i + 1] - lw[i])))
    if pms:
        k = int(np.argmin(pms))
        pm, wc = pms[k], wcs[k]
        dm = min(dms)
    else:
        pm = wc = dm = None
    if gms:
        k = int(np.argmin(gms))
        gm, wpc = gms[k], wpcs[k]
    else:
        gm = wpc = None
    return Margins(loop, wc, pm, gm, dm, wpc, {"crossovers": wcs, "phase_margins": pms,
                                              "gain_margins_db": gms, "phase_crossovers": wpcs})


def b2_margins(gains, el: LoopElements, w: np.ndarray | None = None) -> dict:
    """Margins of every loop of design b2 for :class:`quad_control.gains.B2Gains` ``gains``.

    Returns ``{"rate_xy": Margins, "rate_z": ..., "horizontal": ..., "vertical": ...}``.
    """
    w = frequency_grid(el) if w is None else w
    ksp = gains.l1_ksp
    L_xy, R_xy = rate_loop(w, el, gains.K_omega[0], gains.K_f[0], ksp[0], gains.l1_omega_c)
    L_z, _ = rate_loop(w, el, gains.K_omega[2], gains.K_f[2], ksp[2], gains.l1_omega_c)
    Lh = horizontal_loop(w, el, gains.K0[0], gains.K1[0], gains.K2[0], R_xy)
    Lv = vertical_loop(w, el, gains.K0[2], gains.K1[2], gains.K2[2])
    return {"rate_xy": margins_from_response(w, L_xy, "rate_xy"),
            "rate_z": margins_from_response(w, L_z, "rate_z"),
            "horizontal": margins_from_response(w, Lh, "horizontal"),
            "vertical": margins_from_response(w, Lv, "vertical")}


def loop_elements(tau_motor: float, position_params: dict | None = None, l1_params: dict | None = None,
                  profile: str | None = "vicon", **kw) -> LoopElements:
    """:class:`LoopElements` from the stack's parameter blocks (the same names as config/*.yaml).

    ``position_params``: position_rd3 (``accel_lpf_omega``, ``accel_lpf_zeta``, ``fz_source``);
    ``l1_params``: l1_rate (``enabled``, ``actuator_model``, ``sample_time``: the rate loop's period);
    ``profile``: the observer profile (its delay and gains); further keyword arguments override fields.
    The latencies and the sensor bandwidths are the ``gains`` block's
    (:func:`quad_control.gains.margin_elements`).
    """
    from .position_rd3 import POSITION_PARAMS   # late: position_rd3 imports gains, gains imports this
    from .l1_rate import L1_PARAMS
    from quad_common.params import validate
    pp = validate(POSITION_PARAMS, position_params or {}, allow_unknown=True)
    lp = validate(L1_PARAMS, l1_params or {}, allow_unknown=True)
    kd = float(pp["disturbance_rate_gain"]) if pp["accel_feedback"] else 0.0
    f = {"tau_motor": float(tau_motor), "accel_lpf_omega": float(pp["accel_lpf_omega"]),
         "dist_rate_gain": kd, "dist_lpf_omega": float(pp["disturbance_lpf_omega"]),
         "dist_lpf_zeta": float(pp["disturbance_lpf_zeta"]),
         "accel_lpf_zeta": float(pp["accel_lpf_zeta"]), "fz_source": pp["fz_source"],
         "l1_enabled": bool(lp["enabled"]), "l1_actuator_model": bool(lp["actuator_model"]),
         "sample_time": float(lp["sample_time"])}
    if profile:
        f.update(_observer_profile(profile))
    f.update(kw)
    return LoopElements(**f)


@lru_cache(maxsize=8)
def _observer_profile(profile: str) -> dict:
    """Vision delay and sampled observer gains of an observer profile (a Riccati solution: computed once)."""
    try:
        from quad_estimation.observer_gains import PROFILES, profile_sampled_gains
        return {"vision_delay": float(PROFILES[profile]["delay_s"]),
                "observer_gains": tuple(float(k) for k in profile_sampled_gains(profile))}
    except (ImportError, KeyError):
        return {}
