"""Gain design for the default flight controller (design b2: RD3 position + RD1 rate + L1).

Every gain of the b2 cores derives from a few bandwidth and damping parameters
(thesis §6.1.2, §3.1.2.1, eq. (3.12); thesis §2.2.2, §3.1.2.1, §6.1.2):

* Position loop (RD3 NDI, eq. 6.21): the linearised plant is a chain of three integrators per
  axis, so the error dynamics ``e''' + K2 e'' + K1 e' + K0 e = 0`` are placed by pole placement
  (thesis §6.1.2 [A]): all three poles at ``-omega_p`` gives ``K2 = 3 w, K1 = 3 w^2, K0 = w^3``
  (:func:`pole_placement`). ``pos_zeta != 1`` places the poles at ``-w`` and
  ``w (-zeta +- j sqrt(1 - zeta^2))`` (one real pole plus a damped pair).
  The cascaded limited form (like 6.109) uses the ratios ``K0/K1``, ``K1/K2`` and ``K2``
  (:func:`cascade_ratios`); it is algebraically identical to (6.21).
* Rate loop (RD1 NDI, eqs. 6.22-6.24): first-order error dynamics with bandwidth ``K_omega``
  (3.6); the reference filter (6.22) has bandwidth ``K_f`` (``K_f = K_omega`` reduces to 6.24).
* Heading (6.28 / 5.13): PI yaw rate with ``k_p = K_omega,z`` and ``k_I`` (see heading.py).
* L1 (7.4, 7.7, 7.8): predictor gain ``K_sp`` (Hurwitz, diagonal) and the first-order filter
  bandwidth ``omega_c`` of C(s).

Automatic bandwidths (:func:`auto_bandwidths`): ``rate_omega_xy``, ``pos_omega_xy`` and
``pos_omega_z`` default to 0, which derives them from the vehicle's motor time constant with the
time-scale separation below, so that a vehicle with a faster motor (rotorpy's 5 ms Hummingbird)
gets its own gains while the thesis vehicle's ~30 ms motor gives exactly the flight-tested set
(30 rad/s rate loop, position poles at 3 rad/s).

Time-scale separation (TSS, §3.1.2.1, thesis ch. 3 / R-03): an inner loop must be 3-5 times
faster than the loop around it. :func:`check_time_scale_separation` raises ``ValueError`` with
a clear message when a parameter set violates:

1. rate loop vs position loop: ``K_omega(x, y) >= tss_min_ratio * K2`` (the fastest position
   sub-loop is the acceleration level, bandwidth ``K2``, which the rates realise);
2. motor vs rate loop: ``1 / tau_motor >= motor_tss_min_ratio * K_omega``. The thesis's own
   flight tuning (attitude ``omega_0 = 15``, i.e. a rate-level gain ``2 zeta omega_0 = 30`` rad/s,
   thesis §5.3) on a motor of about 25-35 rad/s bandwidth sits at a ratio near 1, so the default
   minimum here is 1.0 (the 3x rule of §3.1.2.1 is not met by the thesis either);
3. L1 filter vs rate loop and motor: ``min(K_omega(x, y), 1/tau_motor) >= l1_tss_min_ratio * omega_c``
   (C(s) must pass only what the actuators can follow, §7.2; the slow yaw loop is not a bound:
   the adaptive term may act faster than the yaw baseline);
4. reference filter: ``K_f >= K_omega / 10`` (a much slower rate reference filter would be an
   extra slow loop hidden between the position and the rate loop).

Stability margins (:mod:`quad_control.margins`): the time-scale rules above look at the motor only;
every loop also holds the sample hold, the computation delay, the gyro and accelerometer
low-passes, the RD3 accelerometer filter (§8.1.2.2), the observer and L1's filter C(s). The
automatic design therefore takes the time-scale candidate as an upper bound and lowers it
(bisection) until the loop keeps at least ``margin_phase_min_deg`` of phase margin and
``margin_gain_min_db`` of gain margin, in the order the loops nest: the L1 filter bandwidth
(``l1_omega_c = 0``: the largest ``omega_c <= K_omega / 3``), the rate bandwidth, then the
horizontal and the vertical position bandwidths around the automatic rate loop. An explicitly set
bandwidth is checked, not changed: a loop below the margins raises ``ParamError`` naming the loop
and the figures (``margin_enforce = false`` reports instead of refusing, for experiments).

What flies: :func:`flight_gains`, the one design both controller loops (and nodes) call with the
elements of the loop they run (:func:`quad_control.margins.loop_elements` from the position and L1
blocks, the gains block's latencies and sensor bandwidths). Without elements, :func:`design_b2` gives
the time-scale candidates unchecked (for analysis and for the cores' stand-alone defaults).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

from quad_common.params import ParamError, ParamSpec, validate

from . import margins as _mg

#: smallest error-dynamics bandwidth (rad/s) a gain set accepts; a positive ``pos_omega_*`` / ``rate_omega_xy``
#: below it is refused (0 stays automatic): 0.05 rad/s is a 20 s error time constant, slower than any flight
#: use; below it the loop's crossover leaves the margin model's frequency grid (from 0.01 rad/s) and the
#: pole-placement coefficients ``w^3``, ``w^4`` head for underflow (a zero ``K0`` would divide the cascade
#: ratios by zero). The other position designs share it (designs.base).
BANDWIDTH_MIN = 0.05

GAINS_PARAMS = [
    ParamSpec("pos_omega_xy", 0.0, "RD3 position error-dynamics bandwidth x-y: poles at -omega (rad/s), 0 or at "
              "least 0.05; 0 = automatic: at most K_omega,xy / (3 tss_design_ratio), lowered until the horizontal "
              "loop keeps its margins (3 rad/s for the Hummingbird)", 0.0, 20.0),
    ParamSpec("pos_omega_z", 0.0, "RD3 position error-dynamics bandwidth z (rad/s), 0 or at least 0.05; 0 = "
              "automatic: at most min(pos_omega_xy, 1 / (3 tss_design_ratio tau_motor)), lowered until the "
              "vertical loop keeps its margins", 0.0, 20.0),
    ParamSpec("pos_z_candidate", "motor", "upper bound of the automatic pos_omega_z: 'motor' = 1 / (3 "
              "tss_design_ratio tau_motor) (K2_z is realised by the thrust directly), 'xy' = also at most the "
              "automatic pos_omega_xy (equal bandwidths: the flight-tested set of the thesis vehicle, §6.1.2); the "
              "margins lower either", choices=("motor", "xy")),
    ParamSpec("pos_zeta", 1.0, "damping of the complex pole pair of the RD3 error dynamics (1 = triple real pole)", 0.3, 1.0),
    ParamSpec("rate_omega_xy", 0.0, "RD1 rate-loop bandwidth K_omega for p, q (rad/s), eq. 6.23, 0 or at least "
              "0.05; 0 = automatic: at most max(rate_omega_xy_tested, 1 / (tss_design_ratio tau_motor)), lowered "
              "until the rate loop keeps its margins (30 rad/s for the Hummingbird)", 0.0, 200.0),
    ParamSpec("rate_omega_xy_tested", 30.0, "the flight-tested rate-loop bandwidth (thesis: attitude omega_0 = 15, "
              "2 zeta omega_0 = 30 rad/s, thesis §5.3), the automatic design's lower bound (rad/s)", 1.0, 200.0),
    ParamSpec("tss_design_ratio", 10.0 / 3.0, "time-scale ratio of the automatic design: motor / rate loop and "
              "rate loop / K2 (thesis §3.1.2.1: 3-5)", 3.0, 5.0),
    ParamSpec("rate_omega_z", 8.0, "RD1 rate-loop bandwidth K_omega for r (rad/s); also the PI yaw-rate k_p", 0.5, 100.0),
    ParamSpec("rate_filter_omega_xy", 0.0, "rate reference filter K_f for p, q (rad/s), eq. 6.22; 0 = equal to K_omega (6.24)", 0.0, 500.0),
    ParamSpec("rate_filter_omega_z", 0.0, "rate reference filter K_f for r (rad/s); 0 = equal to K_omega", 0.0, 500.0),
    ParamSpec("yaw_ki", 2.0, "PI yaw-rate integral gain k_I (rad/s^2 per rad), eq. 6.28", 0.0, 100.0),
    ParamSpec("heading_k_psi", 2.0, "NDI/PD heading gain k_Psi (1/s), eqs. 6.30/6.31", 0.0, 50.0),
    ParamSpec("l1_ksp", [-20.0, -20.0, -10.0], "L1 state-predictor gain K_sp (diagonal, negative, 1/s), eq. 7.4, the "
              "one the rate loop flies (authoritative: it enters the rate loop's margin model)", -1000.0, -0.01),
    ParamSpec("l1_omega_c", 0.0, "L1 low-pass C(s) = w/(s+w) bandwidth (rad/s), eq. 7.8, the one the rate loop "
              "flies (authoritative: the l1 block has no bandwidth, since this one is designed and margin-checked "
              "together with K_omega); 0 = automatic: the largest omega_c <= min(l1_omega_c_max, K_omega,xy / 3) "
              "that keeps the rate loop's margins", 0.0, 200.0),
    ParamSpec("l1_omega_c_max", 10.0, "upper bound of the automatic L1 filter bandwidth (rad/s)", 0.1, 200.0),
    ParamSpec("margin_phase_min_deg", _mg.MIN_PHASE_MARGIN_DEG, "minimum phase margin of every loop (deg)", 0.0, 89.0),
    ParamSpec("margin_gain_min_db", _mg.MIN_GAIN_MARGIN_DB, "minimum gain margin of every loop (dB)", 0.0, 40.0),
    ParamSpec("margin_enforce", True, "refuse (ParamError) a parameter set whose loops miss the margins; "
              "false: design and report only"),
    ParamSpec("loop_delay", 0.001, "latency IMU sample -> rotor command besides the sample hold (s), in the "
              "margin model (one 1 kHz sample)", 0.0, 0.1),
    ParamSpec("position_delay", 0.001, "latency estimate -> inner-loop command of the position loops (s), in the "
              "margin model: half the position loop's period for its sample hold (1 ms at its 500 Hz) plus any "
              "transport delay (the ROS stack's topic hop is 1-2 IMU samples)", 0.0, 0.1),
    ParamSpec("gyro_bandwidth_hz", 0.0, "first-order bandwidth of the gyro the rate loop reads (Hz), in the margin "
              "model; 0 = none (an IMU's digital low-pass belongs here)", 0.0, 1000.0),
    ParamSpec("accel_bandwidth_hz", 0.0, "first-order bandwidth of the accelerometer the acceleration feedback reads "
              "(Hz), in the margin model; 0 = none", 0.0, 1000.0),
    ParamSpec("tss_min_ratio", 3.0, "minimum ratio rate-loop bandwidth / position acceleration-level gain K2", 1.0, 20.0),
    ParamSpec("motor_tss_min_ratio", 1.0, "minimum ratio motor bandwidth 1/tau_motor / rate-loop bandwidth", 0.1, 20.0),
    ParamSpec("l1_tss_min_ratio", 1.5, "minimum ratio rate-loop bandwidth / L1 filter bandwidth", 0.5, 20.0),
]


def pole_placement(omega: float, order: int, zeta: float = 1.0) -> list:
    """Coefficients ``[k0, k1, ..., k_{n-1}]`` of the monic polynomial with the chosen poles.

    ``zeta == 1``: all ``order`` poles at ``-omega``, i.e. ``(s + omega)^n`` (6.106/6.111 for
    n = 4; thesis §6.1.2 [A] ``K2 = 3w, K1 = 3w^2, K0 = w^3`` for n = 3).
    ``zeta < 1``: pairs of poles ``w(-zeta +- j sqrt(1-zeta^2))`` (``s^2 + 2 zeta w s + w^2``),
    plus one real pole at ``-w`` for odd ``order``.
    The closed loop of ``x^(n) = v`` with ``v = -sum k_i x^(i)`` then has exactly these poles.
    """
    if not omega > 0.0 or not math.isfinite(omega):
        raise ValueError(f"pole_placement: omega must be a positive finite number, got {omega!r}")
    if order < 1:
        raise ValueError(f"pole_placement: order must be >= 1, got {order!r}")
    if not 0.0 < zeta <= 1.0:
        raise ValueError(f"pole_placement: zeta must be in (0, 1], got {zeta!r}")
    poly = [1.0]                      # highest power first
    factors = []
    n = order
    if zeta >= 1.0:
        factors = [[1.0, omega]] * n
    else:
        for _ in range(n // 2):
            factors.append([1.0, 2.0 * zeta * omega, omega * omega])
        if n % 2:
            factors.append([1.0, omega])
    for f in factors:
        out = [0.0] * (len(poly) + len(f) - 1)
        for i, a in enumerate(poly):
            for j, b in enumerate(f):
                out[i + j] += a * b
        poly = out
    # poly = [1, c_{n-1}, ..., c_0]; return [c_0, ..., c_{n-1}]
    return [poly[n - i] for i in range(n)]


def cascade_ratios(k: list) -> list:
    """Cascade gains of the limited form (6.104/6.109) from the coefficients ``[k0..k_{n-1}]``.

    For n = 3 (RD3, eq. 6.21): ``v_d = v_r + (k0/k1)(r_r - r)``, ``a_d = a_r + (k1/k2)(v_d - v)``,
    ``j_d = j_r + k2 (a_d - a)``, which expands to ``j_r + k2 e_a + k1 e_v + k0 e_r`` exactly.
    Returns ``[k0/k1, k1/k2, ..., k_{n-1}]``.
    """
    n = len(k)
    if not all(x > 0.0 and math.isfinite(x) for x in k):
        # guard of the divisions below: the coefficients of a stable pole placement are positive; zero (an
        # underflowed w^n) or negative ones have no cascade form
        raise ValueError(f"cascade_ratios: every coefficient must be positive and finite, got {list(k)!r}")
    out = [k[i] / k[i + 1] for i in range(n - 1)]
    out.append(k[n - 1])
    return out


@dataclass(frozen=True)
class B2Gains:
    """All gains of design b2 (per axis where it matters)."""
    K0: tuple          # position (x, y, z), eq. 6.21
    K1: tuple          # velocity
    K2: tuple          # acceleration
    cascade_rv: tuple  # K0/K1 per axis (1/s): v_d = v_r + cascade_rv (r_r - r)
    cascade_va: tuple  # K1/K2 per axis (1/s): a_d = a_r + cascade_va (v_d - v)
    cascade_aj: tuple  # K2 per axis (1/s):   j_d = j_r + cascade_aj (a_d - a)
    K_omega: tuple     # rate loop (p, q, r), eq. 6.23
    K_f: tuple         # rate reference filter (p, q, r), eq. 6.22
    yaw_kp: float      # PI yaw rate (6.28): k_p (= K_omega,z)
    yaw_ki: float      # k_I
    heading_k_psi: float
    l1_ksp: tuple      # K_sp diagonal (negative), eq. 7.4
    l1_omega_c: float  # C(s) bandwidth, eq. 7.8


def check_time_scale_separation(g: B2Gains, tau_motor: float, tss_min_ratio: float = 3.0,
                                motor_tss_min_ratio: float = 1.0, l1_tss_min_ratio: float = 1.5) -> None:
    """Raise ``ValueError`` (clear message) if the gains violate the time-scale separation rules."""
    k2_xy = max(g.K2[0], g.K2[1])
    kw_xy = min(g.K_omega[0], g.K_omega[1])
    if kw_xy < tss_min_ratio * k2_xy:
        raise ValueError(
            f"time-scale separation violated: rate-loop bandwidth K_omega = {kw_xy:.3g} rad/s must be at least "
            f"{tss_min_ratio:g} x the position acceleration-level gain K2 = {k2_xy:.3g} rad/s "
            f"(thesis §3.1.2.1: inner loop 3-5 times faster); lower pos_omega_xy or raise rate_omega_xy")
    k2_z = g.K2[2]
    # the z axis is realised by the thrust (motor) directly: compare with the motor
    w_motor = 1.0 / tau_motor
    if w_motor < tss_min_ratio * k2_z:
        raise ValueError(
            f"time-scale separation violated: motor bandwidth 1/tau_motor = {w_motor:.3g} rad/s must be at least "
            f"{tss_min_ratio:g} x the vertical acceleration-level gain K2_z = {k2_z:.3g} rad/s; lower pos_omega_z")
    kw_max = max(g.K_omega)
    if w_motor < motor_tss_min_ratio * kw_max:
        raise ValueError(
            f"time-scale separation violated: motor bandwidth 1/tau_motor = {w_motor:.3g} rad/s must be at least "
            f"{motor_tss_min_ratio:g} x the rate-loop bandwidth K_omega = {kw_max:.3g} rad/s; lower rate_omega_*")
    if min(kw_xy, w_motor) < l1_tss_min_ratio * g.l1_omega_c:
        raise ValueError(
            f"time-scale separation violated: L1 filter bandwidth omega_c = {g.l1_omega_c:.3g} rad/s must be at most "
            f"1/{l1_tss_min_ratio:g} of the roll/pitch rate-loop bandwidth {kw_xy:.3g} rad/s and of the motor bandwidth "
            f"{w_motor:.3g} rad/s (thesis §7.2: C(s) passes only what the actuators can follow); lower l1_omega_c")
    for i, (kf, kw) in enumerate(zip(g.K_f, g.K_omega)):
        if kf < 0.1 * kw:
            raise ValueError(
                f"rate reference filter K_f[{i}] = {kf:.3g} rad/s is below K_omega/10 = {0.1 * kw:.3g} rad/s: "
                f"it would add a slow hidden loop between the position and the rate loop")


def _pos_gains(w: float, zeta: float):
    k = pole_placement(w, 3, zeta)
    return k, cascade_ratios(k)


def _assemble(p: dict, w_rate: float, w_xy: float, w_z: float, omega_c: float) -> B2Gains:
    (kxy, cxy), (kz, cz) = _pos_gains(w_xy, p["pos_zeta"]), _pos_gains(w_z, p["pos_zeta"])
    kw = (w_rate, w_rate, p["rate_omega_z"])
    kf = (p["rate_filter_omega_xy"] or kw[0], p["rate_filter_omega_xy"] or kw[1], p["rate_filter_omega_z"] or kw[2])
    return B2Gains(
        K0=(kxy[0], kxy[0], kz[0]), K1=(kxy[1], kxy[1], kz[1]), K2=(kxy[2], kxy[2], kz[2]),
        cascade_rv=(cxy[0], cxy[0], cz[0]), cascade_va=(cxy[1], cxy[1], cz[1]), cascade_aj=(cxy[2], cxy[2], cz[2]),
        K_omega=kw, K_f=kf, yaw_kp=kw[2], yaw_ki=p["yaw_ki"], heading_k_psi=p["heading_k_psi"],
        l1_ksp=tuple(p["l1_ksp"]), l1_omega_c=omega_c)


@lru_cache(maxsize=64)
def _default_elements(tau_motor: float) -> "_mg.LoopElements":
    return _mg.loop_elements(tau_motor)


def margin_elements(p: dict, tau_motor: float, elements: "_mg.LoopElements | None" = None) -> "_mg.LoopElements":
    """The loop elements of the margin model for validated gain parameters ``p``: ``elements`` (or the
    stack's defaults, :func:`quad_control.margins.loop_elements`) with this motor and what the gains block
    describes (``loop_delay``, ``position_delay``, ``gyro_bandwidth_hz``, ``accel_bandwidth_hz``)."""
    el = elements if elements is not None else _default_elements(float(tau_motor))
    return el.with_(tau_motor=float(tau_motor), compute_delay=float(p["loop_delay"]),
                    position_delay=float(p["position_delay"]), gyro_lpf_hz=float(p["gyro_bandwidth_hz"]),
                    accel_sensor_lpf_hz=float(p["accel_bandwidth_hz"]))


def _largest(ok, hi: float, lo_frac: float = 0.1, iters: int = 9):
    """Largest x in [lo_frac hi, hi] with ok(x) (bisection in log x, ok assumed monotone), else None."""
    if ok(hi):
        return hi
    lo = hi * lo_frac
    if not ok(lo):
        return None
    for _ in range(iters):
        mid = math.sqrt(lo * hi)
        if ok(mid):
            lo = mid
        else:
            hi = mid
    return lo


class _Design:
    """The margin-constrained automatic design of one parameter set (see the module docstring)."""

    def __init__(self, p: dict, tau_motor: float, el):
        self.p, self.el = p, el
        self.w = _mg.frequency_grid(el, 600)
        self.pm_min, self.gm_min = p["margin_phase_min_deg"], p["margin_gain_min_db"]

    def _ok(self, L) -> bool:
        return _mg.margins_from_response(self.w, L).ok(self.pm_min, self.gm_min)

    def rate_ok(self, kw: float, wc: float) -> bool:
        p, ksp = self.p, self.p["l1_ksp"]
        kf = p["rate_filter_omega_xy"] or kw
        L, _ = _mg.rate_loop(self.w, self.el, kw, kf, ksp[0], wc)
        if not self._ok(L):
            return False
        kz = p["rate_omega_z"]
        L, _ = _mg.rate_loop(self.w, self.el, kz, p["rate_filter_omega_z"] or kz, ksp[2], wc)
        return self._ok(L)

    _WC_LO = 0.2     # the automatic L1 filter bandwidth is searched in [0.2, 1] x its upper bound

    def _wc_hi(self, kw: float) -> float:
        return min(self.p["l1_omega_c_max"], kw / 3.0)

    def omega_c(self, kw: float):
        """The L1 filter bandwidth for rate bandwidth kw: explicit, or the largest meeting the margins."""
        p = self.p
        if p["l1_omega_c"]:
            return p["l1_omega_c"]
        return _largest(lambda wc: self.rate_ok(kw, wc), self._wc_hi(kw), self._WC_LO, 7)

    def rate(self, candidate: float):
        """(K_omega, omega_c) with the largest K_omega <= candidate whose rate loops keep the margins."""
        p = self.p
        if p["l1_omega_c"]:
            ok = (lambda kw: self.rate_ok(kw, p["l1_omega_c"]))
        else:
            # some omega_c in the search range keeps the margins iff its lowest one does (a slower C(s)
            # costs less phase, the monotonicity _largest assumes): one evaluation per rate candidate
            ok = (lambda kw: self.rate_ok(kw, self._WC_LO * self._wc_hi(kw)))
        kw = _largest(ok, candidate, 0.25, 8)
        return (kw, self.omega_c(kw)) if kw is not None else (None, None)

    def horizontal(self, candidate: float, kw: float, wc: float):
        p = self.p
        _, R = _mg.rate_loop(self.w, self.el, kw, p["rate_filter_omega_xy"] or kw, p["l1_ksp"][0], wc)
        return _largest(lambda wx: self._ok(_mg.horizontal_loop(self.w, self.el, *_pos_gains(wx, p["pos_zeta"])[0],
                                                                 rate_closed=R)), candidate, 0.1, 8)

    def vertical(self, candidate: float):
        p = self.p
        return _largest(lambda wz: self._ok(_mg.vertical_loop(self.w, self.el, *_pos_gains(wz, p["pos_zeta"])[0])),
                        candidate, 0.1, 8)


def _key(p: dict) -> tuple:
    return tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in p.items()))


@lru_cache(maxsize=256)
def _auto_design_cached(pkey: tuple, tau_motor: float, el) -> tuple:
    p = dict(pkey)
    d = _Design(p, tau_motor, el)
    rho = p["tss_design_ratio"]
    w_motor = 1.0 / tau_motor
    # time-scale candidates (upper bounds), then the margins
    rate_cand = _rate_candidate(p, w_motor)
    w_rate_auto, wc_auto = d.rate(rate_cand)
    if w_rate_auto is None:
        return (None, None, None, None, f"rate loop: no bandwidth in [{0.25 * rate_cand:.3g}, {rate_cand:.3g}] rad/s "
                                          f"keeps {d.pm_min:g} deg / {d.gm_min:g} dB")
    w_rate = p["rate_omega_xy"] or w_rate_auto
    wc = d.omega_c(w_rate) if p["rate_omega_xy"] else wc_auto
    if wc is None:
        return (w_rate, None, None, None, f"rate loop: no L1 filter bandwidth keeps {d.pm_min:g} deg / "
                                          f"{d.gm_min:g} dB at K_omega = {w_rate:.3g} rad/s")
    # position bandwidths from the *automatic* rate loop only (vehicle-only, see auto_bandwidths): the position
    # and the rate controller node design the same position gains even when one of them sets the rate loop
    # explicitly; an explicit rate loop is then checked against them (check_margins), not designed around
    xy_cand = w_rate_auto / (3.0 * rho)
    w_xy = p["pos_omega_xy"] or d.horizontal(xy_cand, w_rate_auto, wc_auto)
    if w_xy is None:
        return (w_rate, None, None, wc, f"horizontal loop: no bandwidth in [{0.1 * xy_cand:.3g}, {xy_cand:.3g}] rad/s "
                                        f"keeps {d.pm_min:g} deg / {d.gm_min:g} dB")
    z_cand = _z_candidate(p, xy_cand, w_motor)
    w_z = p["pos_omega_z"] or d.vertical(z_cand)
    if w_z is None:
        return (w_rate, w_xy, None, wc, f"vertical loop: no bandwidth in [{0.1 * z_cand:.3g}, {z_cand:.3g}] rad/s "
                                        f"keeps {d.pm_min:g} deg / {d.gm_min:g} dB")
    return (w_rate, w_xy, w_z, wc, "")


def auto_design(p: dict, tau_motor: float, elements=None) -> tuple:
    """``(K_omega,xy, omega_pos,xy, omega_pos,z, omega_c)`` of a validated parameter dict: explicit entries
    as given, 0 entries designed (time-scale candidate, lowered until the margins hold); raises
    ``ParamError`` when no automatic value keeps the margins (the message names the loop)."""
    el = margin_elements(p, tau_motor, elements)
    w_rate, w_xy, w_z, wc, why = _auto_design_cached(_key(p), float(tau_motor), el)
    if why:
        raise ParamError(f"automatic gain design: {why} (motor {1e3 * tau_motor:.3g} ms, accelerometer low-pass "
                         f"{el.accel_lpf_omega:g} rad/s, delay {1e3 * el.compute_delay:.3g} ms); set the bandwidths "
                         f"explicitly, lower margin_phase_min_deg / margin_gain_min_db, or shorten the loop's lags")
    return w_rate, w_xy, w_z, wc


def auto_bandwidths(p: dict, tau_motor: float, elements=None) -> tuple:
    """``(K_omega,xy, omega_pos,xy, omega_pos,z)`` of a validated parameter dict; a 0 entry is designed
    from the motor time constant by the time-scale separation of §3.1.2.1 (ratio ``rho`` =
    ``tss_design_ratio``, 10/3 by default, inside the thesis's 3-5), then lowered until its loop
    keeps the margins (:func:`auto_design`, module docstring):

    * rate loop candidate ``K_omega,xy = max(K_tested, 1 / (rho tau_motor))`` (at most
      ``1 / (motor_tss_min_ratio tau_motor)``);
    * position ``K2 = K_omega,xy / rho``, i.e. triple poles at ``omega_xy = K_omega,xy / (3 rho)``;
    * vertical ``omega_z = min(omega_xy, 1 / (3 rho tau_motor))``: K2_z is realised by the
      thrust (motor) directly, so it keeps the same ratio to the motor.

    The automatic values depend on the vehicle only (the *automatic* rate bandwidth, not an
    explicitly set one, sizes the position candidates): the position and the rate controller nodes
    each design the gains from the shared vehicle model, so an explicit ``rate_omega_xy`` in one
    node is still checked against the position gains the other node uses.
    """
    if elements is None:
        return tss_bandwidths(p, tau_motor)[:3]
    return auto_design(p, tau_motor, elements)[:3]


@lru_cache(maxsize=64)
def _b2_margins_cached(g: B2Gains, el) -> dict:
    """:func:`quad_control.margins.b2_margins` on the checking grid (a loop rebuilt with the same gains and
    elements, e.g. a flight core per simulated flight, reuses it; callers must not mutate the result)."""
    return _mg.b2_margins(g, el, _mg.frequency_grid(el, 1200))


def check_margins(g: B2Gains, p: dict, tau_motor: float, elements=None) -> dict:
    """Margins of every loop of ``g`` (:func:`quad_control.margins.b2_margins`); raises ``ParamError``
    naming the loop and the figures when one misses the minimum and ``margin_enforce`` is set."""
    el = margin_elements(p, tau_motor, elements)
    m = _b2_margins_cached(g, el)
    pm_min, gm_min = p["margin_phase_min_deg"], p["margin_gain_min_db"]
    bad = [(k, v) for k, v in m.items() if not v.ok(pm_min, gm_min)]
    if bad and p["margin_enforce"]:
        txt = "; ".join(
            f"{k.replace('_', ' ')} loop: phase margin {v.pm:.1f} deg, gain margin {v.gm:.1f} dB "
            f"(crossover {v.crossover_rad_s or 0.0:.3g} rad/s, delay margin {1e3 * (v.delay_margin_s or 0.0):.3g} ms)"
            for k, v in bad)
        raise ParamError(f"stability margins below {pm_min:g} deg / {gm_min:g} dB: {txt}; lower the bandwidth of that "
                         f"loop (rate_omega_*, pos_omega_xy, pos_omega_z, l1_omega_c) or use 0 (automatic)")
    return m


def tss_bandwidths(p: dict, tau_motor: float) -> tuple:
    """``(K_omega,xy, omega_pos,xy, omega_pos,z, omega_c)`` by the time-scale separation alone (no loop
    model): the candidates of :func:`auto_design` (the rate loop's capped by the motor, so a slow motor
    gets a slower rate loop, not a refusal), ``omega_c = l1_omega_c`` or the automatic design's upper bound
    ``min(l1_omega_c_max, K_omega,xy / 3)``."""
    rho = p["tss_design_ratio"]
    w_motor = 1.0 / tau_motor
    w_rate_auto = _rate_candidate(p, w_motor)
    w_xy_auto = w_rate_auto / (3.0 * rho)
    w_rate = p["rate_omega_xy"] or w_rate_auto
    return (w_rate, p["pos_omega_xy"] or w_xy_auto, p["pos_omega_z"] or _z_candidate(p, w_xy_auto, w_motor),
            p["l1_omega_c"] or min(p["l1_omega_c_max"], w_rate / 3.0))


def _rate_candidate(p: dict, w_motor: float) -> float:
    """Time-scale candidate (upper bound) of the automatic rate-loop bandwidth: the flight-tested one or
    ``w_motor / tss_design_ratio``, whichever is larger, but at most ``w_motor / motor_tss_min_ratio``."""
    return min(max(p["rate_omega_xy_tested"], w_motor / p["tss_design_ratio"]), w_motor / p["motor_tss_min_ratio"])


def _z_candidate(p: dict, xy_cand: float, w_motor: float) -> float:
    """Time-scale candidate of the automatic vertical bandwidth (``pos_z_candidate``)."""
    motor = w_motor / (3.0 * p["tss_design_ratio"])
    return min(xy_cand, motor) if p["pos_z_candidate"] == "xy" else motor


def flight_gains(params: dict | None, tau_motor: float, position_params: dict | None = None,
                 l1_params: dict | None = None) -> tuple:
    """``(B2Gains, LoopElements)``: the gains the flight core flies and the loop model they were designed
    and margin-checked on. The one gain design of the position loop (``quad_control.position_loop``) and
    the inner loop (``quad_control.inner_loop``), hence of the ``position_controller`` and
    ``rate_controller`` nodes and of every in-process stack.

    ``params``: the ``gains`` block (:data:`GAINS_PARAMS`); ``position_params``: the position design's
    block (its accelerometer low-pass and ``fz_source``, §8.1.2.2); ``l1_params``: the ``l1`` block
    (``enabled``, ``actuator_model``, ``sample_time`` = the rate loop's period). A block the caller does not
    hold (the rate controller has no position block, the position controller no l1 block) is taken at its
    defaults, which are the shipped configuration; the latencies (the position loop's hold among them,
    ``position_delay``) are the ``gains`` block's, which both nodes hold: both derive the same automatic
    gains from the same ``gains`` block.
    The position-loop model is design b2's (RD3, §6.1.2); the other designs take their bandwidths from
    these gains. Raises ``ParamError`` (``ValueError``) like :func:`design_b2`.
    """
    el = _mg.loop_elements(tau_motor, position_params, l1_params)
    return design_b2(params, tau_motor, el), el


def design_b2(params: dict | None = None, tau_motor: float = 0.03, elements=None) -> B2Gains:
    """Derive every b2 gain from :data:`GAINS_PARAMS` parameters, check time-scale separation and margins.

    ``tau_motor`` is the controller model's motor time constant (``VehicleParams.tau_motor``);
    ``elements`` (:class:`quad_control.margins.LoopElements`, e.g. from
    :func:`quad_control.margins.loop_elements` with the position, L1 and sensor parameters the
    stack flies) describes the filters and delays of the loops: with it the automatic bandwidths
    are the margin-constrained design (:func:`auto_design`) and every loop is checked
    (:func:`check_margins`); without it (``None``: the caller did not describe its loop) the
    bandwidths are the time-scale candidates (:func:`tss_bandwidths`) and no margin is checked.
    Raises ``ValueError`` (``ParamError`` for out-of-range values and for loops without margin).
    """
    p = validate(GAINS_PARAMS, params or {}, allow_unknown=True)
    if not tau_motor > 0.0 or not math.isfinite(tau_motor):
        raise ValueError(f"tau_motor must be > 0, got {tau_motor!r}")
    for name in ("rate_omega_xy", "pos_omega_xy", "pos_omega_z"):
        if 0.0 < p[name] < BANDWIDTH_MIN:
            raise ParamError(f"parameter '{name}' = {p[name]!r} rad/s is below the smallest usable bandwidth "
                             f"{BANDWIDTH_MIN} rad/s (a {1.0 / BANDWIDTH_MIN:g} s error time constant); "
                             f"0 = automatic")
    if elements is None:
        w_rate, w_xy, w_z, wc = tss_bandwidths(p, tau_motor)
    else:
        w_rate, w_xy, w_z, wc = auto_design(p, tau_motor, elements)
    g = _assemble(p, w_rate, w_xy, w_z, wc)
    check_time_scale_separation(g, tau_motor, p["tss_min_ratio"], p["motor_tss_min_ratio"], p["l1_tss_min_ratio"])
    if elements is not None:
        check_margins(g, p, tau_motor, elements)
    return g
