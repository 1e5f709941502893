"""Trajectory sources for the reference model and their pre-flight limit check (thesis §6.3.2.2, §6.4).

Every source has ``duration`` (s) and ``sample(t, out=None) -> RefState`` (position, velocity,
acceleration, jerk, snap in W = NED, heading and its rate/acceleration). Two kinds:

* position *commands* (``is_command = True``): :class:`StepCommand` and :class:`Command3211`
  (the 3-2-1-1 position input of Figs. 6.18-6.21). Their derivatives are zero: they are meant to
  be smoothed by :class:`~quad_reference.ReferenceModel4` through ``set_goal``.
* smooth *trajectories* (``is_command = False``): :class:`HarmonicTrajectory` with the
  :func:`circle`, :func:`figure_eight` and :func:`lissajous` factories, and
  :class:`~quad_reference.min_snap.MinSnapTrajectory` through waypoints. They are fed to the
  model with ``set_trajectory_sample`` (v and a feed-forward, Fig. 6.13, plus jerk and snap), see :func:`feed`.

:func:`check_limits` samples a source and returns every violated limit (linear per-axis
limits, speed, capture volume and - with the vehicle mass - thrust, tilt, body rates, angular
accelerations and thrust derivatives through the f2^-1..f4^-1 conversions of eqs. 6.112-6.118).
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.rotations import G0, wrap_pi
from quad_reference.flatness import attitude_from_reference_accel_f, jerk_to_rates_f, snap_to_angacc_f
from quad_common.types import RefState


def _fill(out: RefState | None, t, r, v, a, j, s, yaw, yaw_rate, yaw_acc) -> RefState:
    o = out if out is not None else RefState()
    o.r[:] = r
    o.v[:] = v
    o.a[:] = a
    o.j[:] = j
    o.s[:] = s
    o.yaw, o.yaw_rate, o.yaw_acc, o.t = float(yaw), float(yaw_rate), float(yaw_acc), float(t)
    return o


class Trajectory:
    """Base class: ``duration``, ``is_command``, ``sample(t, out=None)``."""
    duration: float = 0.0
    is_command: bool = False

    def sample(self, t: float, out: RefState | None = None) -> RefState:  # pragma: no cover - interface
        raise NotImplementedError


def feed(model, traj: Trajectory, t: float, out: RefState | None = None) -> RefState:
    """Pass the sample at t to a :class:`ReferenceModel4`: ``set_goal`` for commands, else feed-forward."""
    smp = traj.sample(t, out)
    if traj.is_command:
        model.set_goal(smp.r, smp.yaw)
    else:
        model.set_trajectory_sample(smp.r, smp.v, smp.a, smp.yaw, smp.yaw_rate, j_c=smp.j, s_c=smp.s)
    return smp


# ------------------------------------------------------------------------------------------
# position commands
# ------------------------------------------------------------------------------------------
class StepCommand(Trajectory):
    """Position (and heading) step from ``r0`` to ``r1`` at ``t_step`` (Fig. 6.12: 20 m at 1 s)."""
    is_command = True

    def __init__(self, r0, r1, t_step: float = 1.0, yaw0: float = 0.0, yaw1: float | None = None,
                 duration: float | None = None):
        self.r0 = np.asarray(r0, dtype=float).copy()
        self.r1 = np.asarray(r1, dtype=float).copy()
        self.t_step = float(t_step)
        self.yaw0 = float(yaw0)
        self.yaw1 = self.yaw0 if yaw1 is None else float(yaw1)
        self.duration = float(duration) if duration is not None else self.t_step + 10.0

    def sample(self, t, out=None):
        after = t >= self.t_step
        z = (0.0, 0.0, 0.0)
        return _fill(out, t, self.r1 if after else self.r0, z, z, z, z, self.yaw1 if after else self.yaw0, 0.0, 0.0)


class Command3211(Trajectory):
    """3-2-1-1 position input (Figs. 6.18-6.21): offsets +A, -A, +A, -A along ``direction``
    lasting 3, 2, 1, 1 time units ``t_unit`` from ``t0``, then back to ``r0``. [A]: amplitude and
    unit are not given by the thesis (its velocity peaks are 8 m/s)."""
    is_command = True

    def __init__(self, r0, direction=(1.0, 0.0, 0.0), amplitude: float = 5.0, t_unit: float = 2.0,
                 t0: float = 1.0, yaw: float = 0.0, settle: float = 8.0):
        self.r0 = np.asarray(r0, dtype=float).copy()
        d = np.asarray(direction, dtype=float)
        nd = float(np.linalg.norm(d))
        if not nd > 0.0:
            raise ValueError("Command3211: direction must be non-zero")
        self.d = d / nd
        self.amplitude, self.t_unit, self.t0, self.yaw = float(amplitude), float(t_unit), float(t0), float(yaw)
        self.edges = [self.t0 + self.t_unit * k for k in (0, 3, 5, 6, 7)]
        self.duration = self.edges[-1] + float(settle)

    def offset(self, t: float) -> float:
        e = self.edges
        for k, sign in enumerate((1.0, -1.0, 1.0, -1.0)):
            if e[k] <= t < e[k + 1]:
                return sign * self.amplitude
        return 0.0

    def sample(self, t, out=None):
        z = (0.0, 0.0, 0.0)
        return _fill(out, t, self.r0 + self.offset(t) * self.d, z, z, z, z, self.yaw, 0.0, 0.0)


# ------------------------------------------------------------------------------------------
# smooth periodic trajectories
# ------------------------------------------------------------------------------------------
def _sigma(u: float):
    """Septic smoothstep and its first three derivatives (C3 ramp of the phase rate)."""
    u2 = u * u
    u3 = u2 * u
    s = u3 * u * (35.0 - 84.0 * u + 70.0 * u2 - 20.0 * u3)
    s1 = 140.0 * u3 - 420.0 * u3 * u + 420.0 * u3 * u2 - 140.0 * u3 * u3
    s2 = 420.0 * u2 - 1680.0 * u3 + 2100.0 * u3 * u - 840.0 * u3 * u2
    s3 = 840.0 * u - 5040.0 * u2 + 8400.0 * u3 - 4200.0 * u3 * u
    return s, s1, s2, s3


def _sigma_int(u: float) -> float:
    return u ** 5 * (7.0 - 14.0 * u + 10.0 * u * u - 2.5 * u ** 3)


class HarmonicTrajectory(Trajectory):
    """``r_i(t) = c_i + A_i sin(k_i theta(t) + phi_i)`` with a smoothly ramped phase theta(t).

    The phase rate ramps from 0 to ``omega`` over ``t_ramp`` (septic smoothstep, so r is C4 and
    the snap is continuous), runs at ``omega`` and ramps back to 0 before ``duration``: the
    trajectory starts and ends at rest. Heading: ``yaw0`` (+ theta if ``yaw_follow``).
    """

    def __init__(self, center, amplitude, multiplier, phase, omega: float, duration: float,
                 t_ramp: float = 2.0, yaw0: float = 0.0, yaw_follow: bool = False, t0: float = 0.0):
        self.c = np.asarray(center, dtype=float).copy()
        self.A = np.asarray(amplitude, dtype=float).copy()
        self.k = np.asarray(multiplier, dtype=float).copy()
        self.phi = np.asarray(phase, dtype=float).copy()
        self.omega = float(omega)
        self.t_ramp = float(t_ramp)
        self.t0 = float(t0)
        self.duration = float(duration)
        if not self.t_ramp > 0.0 or self.duration < 2.0 * self.t_ramp:
            raise ValueError("HarmonicTrajectory: need t_ramp > 0 and duration >= 2 t_ramp")
        self.yaw0, self.yaw_follow = float(yaw0), bool(yaw_follow)

    def phase(self, t: float):
        """theta and its first four time derivatives."""
        w, tr, d = self.omega, self.t_ramp, self.duration
        tau = t - self.t0
        if tau <= 0.0:
            return 0.0, 0.0, 0.0, 0.0, 0.0
        if tau >= d:
            return w * (d - tr), 0.0, 0.0, 0.0, 0.0
        if tau < tr:
            u = tau / tr
            s, s1, s2, s3 = _sigma(u)
            return w * tr * _sigma_int(u), w * s, w * s1 / tr, w * s2 / tr ** 2, w * s3 / tr ** 3
        if tau <= d - tr:
            return w * (0.5 * tr + (tau - tr)), w, 0.0, 0.0, 0.0
        u = (tau - (d - tr)) / tr
        s, s1, s2, s3 = _sigma(1.0 - u)
        th = w * (0.5 * tr + (d - 2.0 * tr)) + w * tr * (0.5 - _sigma_int(1.0 - u))
        return th, w * s, -w * s1 / tr, w * s2 / tr ** 2, -w * s3 / tr ** 3

    def sample(self, t, out=None):
        th, t1, t2, t3, t4 = self.phase(t)
        k = self.k
        arg = k * th + self.phi
        sn, cs = np.sin(arg), np.cos(arg)
        # derivatives of sin(k theta + phi) by the chain rule (Faa di Bruno up to 4th order)
        u1, u2, u3, u4 = k * t1, k * t2, k * t3, k * t4
        d1 = cs * u1
        d2 = -sn * u1 ** 2 + cs * u2
        d3 = -cs * u1 ** 3 - 3.0 * sn * u1 * u2 + cs * u3
        d4 = sn * u1 ** 4 - 6.0 * cs * u1 ** 2 * u2 - sn * (3.0 * u2 ** 2 + 4.0 * u1 * u3) + cs * u4
        A = self.A
        yaw, yr, ya = self.yaw0, 0.0, 0.0
        if self.yaw_follow:
            yaw, yr, ya = wrap_pi(self.yaw0 + th), t1, t2
        return _fill(out, t, self.c + A * sn, A * d1, A * d2, A * d3, A * d4, yaw, yr, ya)


def circle(center, radius: float, speed: float, laps: float = 1.0, t_ramp: float = 2.0, clockwise: bool = True,
           yaw0: float = 0.0, yaw_follow: bool = False, t0: float = 0.0,
           start_angle: float = 0.0) -> HarmonicTrajectory:
    """Horizontal circle about ``center`` (NED) at ``speed`` m/s, starting at
    center + radius (cos a, sin a, 0) with a = ``start_angle`` (0: due north of the centre).

    ``clockwise`` seen from above (NED: x north, y east), i.e. theta grows from north to east.
    """
    if not radius > 0.0 or not speed > 0.0:
        raise ValueError("circle: radius and speed must be > 0")
    w = speed / radius
    sy = 1.0 if clockwise else -1.0
    a = float(start_angle)
    return HarmonicTrajectory(center, (radius, sy * radius, 0.0), (1.0, 1.0, 0.0),
                              (0.5 * math.pi + sy * a, sy * a, 0.0),
                              w, 2.0 * math.pi * laps / w + t_ramp, t_ramp, yaw0, yaw_follow, t0)


def figure_eight(center, size_x: float, size_y: float, period: float, laps: float = 1.0, t_ramp: float = 2.0,
                 yaw0: float = 0.0, t0: float = 0.0, long_axis: str = "x") -> HarmonicTrajectory:
    """Horizontal figure-eight (lemniscate of Gerono) of extent size_x (north) x size_y (east) through
    ``center``; its lobes lie along ``long_axis`` ("x": north, "y": east), the axis swept once a period."""
    w = 2.0 * math.pi / period
    if long_axis not in ("x", "y"):
        raise ValueError("figure_eight: long_axis must be 'x' or 'y'")
    k = (1.0, 2.0, 0.0) if long_axis == "x" else (2.0, 1.0, 0.0)
    return HarmonicTrajectory(center, (0.5 * size_x, 0.5 * size_y, 0.0), k, (0.0, 0.0, 0.0),
                              w, period * laps + t_ramp, t_ramp, yaw0, False, t0)


def lissajous(center, amplitude, multiplier, phase, period: float, laps: float = 1.0, t_ramp: float = 2.0,
              yaw0: float = 0.0, t0: float = 0.0) -> HarmonicTrajectory:
    """General 3-D Lissajous curve ``c_i + A_i sin(k_i 2 pi t / period + phi_i)`` (ramped phase)."""
    w = 2.0 * math.pi / period
    return HarmonicTrajectory(center, amplitude, multiplier, phase, w, period * laps + t_ramp, t_ramp, yaw0,
                              False, t0)


# ------------------------------------------------------------------------------------------
# limit check
# ------------------------------------------------------------------------------------------
def _as3(x):
    if x is None:
        return None
    if np.isscalar(x):
        return (float(x),) * 3
    return tuple(float(c) for c in x)


def check_limits(traj: Trajectory, limits: dict, dt: float = 0.005, rtol: float = 1e-9) -> list:
    """Sample ``traj`` over [0, duration] and return the violated limits (empty list = feasible).

    ``limits`` keys (all optional; e.g. ``ReferenceModel4(...).limits``): ``v_max``, ``a_max``,
    ``j_max``, ``s_max`` (scalar or per W axis), ``speed_max``, ``capture_min``/``capture_max``;
    with ``mass``: ``thrust_min``, ``thrust_max``, ``tilt_max`` (rad), ``rate_max`` (rad/s, p and q),
    ``angacc_max`` (pdot, qdot), ``thrust_rate_max``, ``thrust_acc_max`` computed from the
    derivatives through (6.112)-(6.118). Position commands are checked for the capture volume
    only. Each violation is a dict ``{"quantity", "value", "limit", "t"}`` with the worst value.
    """
    lim = {k: v for k, v in limits.items() if v is not None}
    per_axis = {k: _as3(lim.get(k)) for k in ("v_max", "a_max", "j_max", "s_max")}
    cmin, cmax = _as3(lim.get("capture_min")), _as3(lim.get("capture_max"))
    mass = lim.get("mass")
    nonlinear = mass is not None and lim.get("nonlinear", True)
    worst: dict = {}

    def note(q, value, limit, t):
        if value > limit * (1.0 + rtol) + 1e-12:
            if q not in worst or value > worst[q]["value"]:
                worst[q] = {"quantity": q, "value": float(value), "limit": float(limit), "t": float(t)}

    n = max(2, int(math.ceil(traj.duration / dt)) + 1)
    smp = RefState()
    for i in range(n):
        t = min(i * dt, traj.duration)
        traj.sample(t, smp)
        r = smp.r
        if cmin is not None:
            for ax, c in enumerate("xyz"):
                note(f"position_{c}_low", cmin[ax] - r[ax], 0.0, t)
        if cmax is not None:
            for ax, c in enumerate("xyz"):
                note(f"position_{c}_high", r[ax] - cmax[ax], 0.0, t)
        if traj.is_command:
            continue
        for key, vec in (("v_max", smp.v), ("a_max", smp.a), ("j_max", smp.j), ("s_max", smp.s)):
            lv = per_axis[key]
            if lv is not None:
                for ax, c in enumerate("xyz"):
                    note(f"{key[0]}_{c}", abs(vec[ax]), lv[ax], t)
        if "speed_max" in lim:
            note("speed", float(np.linalg.norm(smp.v)), lim["speed_max"], t)
        if not nonlinear:
            continue
        ax_, ay_, az_ = (float(x) for x in smp.a)
        mw = attitude_from_reference_accel_f(ax_, ay_, az_, smp.yaw)
        mb = (mw[0], mw[3], mw[6], mw[1], mw[4], mw[7], mw[2], mw[5], mw[8])
        T = mass * math.sqrt(ax_ * ax_ + ay_ * ay_ + (az_ - G0) ** 2)
        p, q, Td = jerk_to_rates_f(*(float(x) for x in smp.j), mb, T, mass)
        m22 = mw[8] if mw[8] > 0.1 else 0.1
        rr = (smp.yaw_rate * (1.0 - mw[6] * mw[6]) - mw[7] * q) / m22
        pd, qd, Tdd = snap_to_angacc_f(*(float(x) for x in smp.s), mb, T, Td, p, q, rr, mass)
        if "thrust_max" in lim:
            note("thrust_high", T, lim["thrust_max"], t)
        if "thrust_min" in lim:
            note("thrust_low", lim["thrust_min"] - T, 0.0, t)
        if "tilt_max" in lim:
            note("tilt", math.acos(max(-1.0, min(1.0, mw[8]))), lim["tilt_max"], t)
        if "rate_max" in lim:
            note("rate_p", abs(p), lim["rate_max"], t)
            note("rate_q", abs(q), lim["rate_max"], t)
        if "angacc_max" in lim:
            am = _as3(lim["angacc_max"]) if not np.isscalar(lim["angacc_max"]) else (float(lim["angacc_max"]),) * 2
            note("angacc_p", abs(pd), am[0], t)
            note("angacc_q", abs(qd), am[1], t)
        if "thrust_rate_max" in lim:
            note("thrust_rate", abs(Td), lim["thrust_rate_max"], t)
        if "thrust_acc_max" in lim:
            note("thrust_acc", abs(Tdd), lim["thrust_acc_max"], t)
    return list(worst.values())
