"""Design registry and the pieces every alternative position design shares (thesis ch. 5, 6).

Registry (a node selects a design with one parameter, no node code duplicated):

* :func:`make_position_controller` ``(design, vehicle, params=None, gains=None, heading_params=None)``
  for ``'b2'`` (default, :class:`position_rd3.PositionControllerRD3`), ``'b1g'`` / ``'b1e'``
  (RD2 + RD2 with the gravity vector / Euler angles, §6.1.1), ``'a'`` (non-cascaded RD4, §6.1.3),
  ``'g1'``, ``'g2'`` (Backstepping with command filter, §6.2.1-6.2.2), ``'h'`` (CFB, §6.2.3).
* :func:`make_attitude_law` ``(name, params=None)`` for the inner-loop attitude laws used by the
  MODE_GRAVITY / MODE_ATTITUDE commands: ``'gravity_a'`` (default), ``'gravity_c'``,
  ``'gravity_c0'`` (c without the modification term), ``'gravity_d'`` (ch. 5 designs) and
  ``'euler'`` (§5.2). :func:`attitude_law_for` picks the one a position design needs.
* :data:`POSITION_DESIGNS`, :data:`INNER_MODE` (command mode of each design).

Common interface of every position controller (the one of the b2 core)::

    ctrl = make_position_controller("g1", vehicle, params)
    ctrl.reset(f_b=None, thrust=None)        # also accepts a NavState as first argument
    cmd = ctrl.step(nav, ref, dt)            # -> InnerCommand (owned by ctrl, updated in place)
    cmd = ctrl.update(ref, nav, dt)          # same, argument order of the helper briefs
    ctrl.status()                            # dict of diagnostics

Shared helpers (used by b1g, a, g1, g2, h; the b2 core has the same processing inline):

* :class:`AccelConditioner` - §8.1.2.2 accelerometer conditioning: 2nd-order low pass
  (20 rad/s, zeta 0.7 [A]), ``|f_x|, |f_y| <= 7 m/s^2``, optional scaling (thesis: 50 %), ``f_z``
  filtered or from the thrust model (SPEC §8 item 31). Parameter names and defaults are the b2
  core's (``position_rd3.POSITION_SPECS``), so one YAML block configures every design.
* :func:`limit_accel` - the nonlinear limit block of §6.3.2.3: f2^-1 (6.112), ``T`` clipped on
  body z, ``|g_xy| <= g sin(tilt_max)``, back with f2 (6.113).
* :class:`LimitSet` - the limits of the b2 core (speed, tilt, thrust, rates, thrust rate).

Closed-loop assembly (tests, benchmarks, and the pattern a node follows):

* :class:`DesignStack` ``(design, vehicle, params=None, gains=None, attitude_law='gravity_a', ...)``:
  position design + its attitude law (if any) + the b2 rate loop (``rate_rd1.RateController``,
  L1 off unless ``l1=True``) + allocation; ``step(nav, ref, dt) -> n`` (rotor speeds).
* :func:`closed_loop` ``(stack, plant, reference, t_end, dt)`` drives an ``ideal_model.IdealQuad``
  or a ``quad_sim.simulator.Simulator`` (IMU gyro/accelerometer in the loop) and returns a
  :class:`ClosedLoopLog`.
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.filters import SecondOrderLowPass
from quad_common.params import ParamSpec
from quad_common.rotations import G0
from quad_reference.flatness import accel_to_thrust_gravity_f, thrust_gravity_to_accel_f
from quad_common.types import MODE_ANG_ACCEL, MODE_ATTITUDE, MODE_GRAVITY, MODE_RATES, NavState
from quad_common.vehicle import VehicleParams

from .position_rd3 import POSITION_SPECS

# parameters shared with the b2 core: same names, defaults, ranges and descriptions
_SHARED = ("rate_limit_dps", "thrust_rate_limit", "speed_limit", "tilt_max_deg", "thrust_min", "thrust_max",
           "accel_feedback", "accel_lpf_omega", "accel_lpf_zeta", "accel_xy_limit", "accel_xy_scale", "fz_source")
COMMON_SPECS = [s for s in POSITION_SPECS if s.name in _SHARED]


def spec_subset(names) -> list:
    """The shared b2 specs with the given names (in that order)."""
    by = {s.name: s for s in COMMON_SPECS}
    return [by[n] for n in names]


def pos_omega_spec(axis: str, what: str) -> ParamSpec:
    return ParamSpec(f"omega_{axis}", 0.0, f"{what} position error-dynamics bandwidth {axis} (rad/s); "
                     f"0 = the b2 gains' pos_omega_{axis} (same bandwidth for every design)", 0.0, 20.0)


def b2_bandwidth(gains, axis: int) -> float:
    """The b2 position bandwidth ``w`` of an axis: ``K0 = w^3`` for every pole set of gains.pole_placement."""
    return float(gains.K0[axis]) ** (1.0 / 3.0)


class LimitSet:
    """Limits of the b2 core from a validated parameter dict (SPEC §3.7, §4.4.2)."""

    def __init__(self, p: dict, vehicle: VehicleParams):
        self.rate = math.radians(p["rate_limit_dps"])
        self.thrust_rate = p["thrust_rate_limit"]
        self.speed = p["speed_limit"]
        self.gxy = G0 * math.sin(math.radians(p["tilt_max_deg"]))
        self.t_min = float(p["thrust_min"] or vehicle.thrust_min)
        self.t_max = float(p["thrust_max"] or vehicle.thrust_max)
        if not self.t_min < self.t_max:
            raise ValueError(f"thrust_min {self.t_min} must be below thrust_max {self.t_max}")

    def clamp_t(self, t: float) -> float:
        return self.t_min if t < self.t_min else self.t_max if t > self.t_max else t

    def clamp_rate(self, x: float) -> float:
        lim = self.rate
        return lim if x > lim else -lim if x < -lim else x


class AccelConditioner:
    """Accelerometer x-y conditioning of §8.1.2.2 and the acceleration feedback a = M_WB f + g_W."""

    def __init__(self, p: dict):
        self.enabled = p["accel_feedback"]
        self.xy_limit = p["accel_xy_limit"]
        self.xy_scale = p["accel_xy_scale"]
        self.fz_model = p["fz_source"] == "model"
        self.lpf = SecondOrderLowPass(p["accel_lpf_omega"], p["accel_lpf_zeta"], 3)
        self.f = [0.0, 0.0, -G0]

    def reset(self, f_b=None) -> None:
        f0 = np.array([0.0, 0.0, -G0]) if f_b is None else np.asarray(f_b, dtype=float)
        self.lpf.reset(f0)
        self.f = [float(x) for x in f0]

    def step(self, f_b, thrust_model: float, mass: float, dt: float):
        """Conditioned (f_x, f_y, f_z) from the measured specific force (B) for this step."""
        if not self.enabled:
            out = (0.0, 0.0, -thrust_model / mass)
        else:
            ff = self.lpf.step(f_b if isinstance(f_b, np.ndarray) else np.asarray(f_b, dtype=float), dt).tolist()
            lim = self.xy_limit
            fx = lim if ff[0] > lim else -lim if ff[0] < -lim else ff[0]
            fy = lim if ff[1] > lim else -lim if ff[1] < -lim else ff[1]
            fz = -thrust_model / mass if self.fz_model else ff[2]
            out = (fx * self.xy_scale, fy * self.xy_scale, fz)
        self.f = list(out)
        return out


def accel_world(mwb, fx, fy, fz, g=G0):
    """a = M_WB f_B + g_W (4.50) with ``mwb`` = M_WB flat row-major."""
    w0, w1, w2, w3, w4, w5, w6, w7, w8 = mwb
    return (w0 * fx + w1 * fy + w2 * fz, w3 * fx + w4 * fy + w5 * fz, w6 * fx + w7 * fy + w8 * fz + g)


def limit_accel(ad, mbw, mwb, fx, fy, g_z, mass, lim: LimitSet):
    """Nonlinear limit of the desired acceleration (§6.3.2.3): returns (a_d, g_xd, g_yd, T_d, saturated)."""
    gxd, gyd, t_d = accel_to_thrust_gravity_f(ad[0], ad[1], ad[2], mbw, fx, fy, g_z, mass)
    sat = False
    if t_d < lim.t_min:
        t_d = lim.t_min; sat = True
    elif t_d > lim.t_max:
        t_d = lim.t_max; sat = True
    gn = math.sqrt(gxd * gxd + gyd * gyd)
    if gn > lim.gxy:
        k = lim.gxy / gn
        gxd *= k; gyd *= k; sat = True
    if sat:
        ad = thrust_gravity_to_accel_f(gxd, gyd, t_d, fx, fy, g_z, mwb, mass)
    return ad, gxd, gyd, t_d, sat


def read_inputs(nav: NavState, ref):
    """Flatten nav/ref to Python floats; returns None if anything is non-finite or q is degenerate."""
    try:
        vals = (nav.r.tolist(), nav.v.tolist(), nav.q.tolist(), nav.omega.tolist(), nav.f_b.tolist(),
                ref.r.tolist(), ref.v.tolist(), ref.a.tolist(), ref.j.tolist(), ref.s.tolist())
    except AttributeError:
        vals = tuple([float(x) for x in a] for a in (nav.r, nav.v, nav.q, nav.omega, nav.f_b,
                                                       ref.r, ref.v, ref.a, ref.j, ref.s))
    yaw = (float(ref.yaw), float(ref.yaw_rate), float(ref.yaw_acc))
    for a in vals:
        for x in a:
            if not math.isfinite(x):
                return None
    for x in yaw:
        if not math.isfinite(x):
            return None
    q = vals[2]
    if not (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]) > 0.25:
        return None
    return vals + (yaw,)


def transpose9(m):
    w0, w1, w2, w3, w4, w5, w6, w7, w8 = m
    return (w0, w3, w6, w1, w4, w7, w2, w5, w8)


def reset_args(f_b=None, thrust=None):
    """Accept ``reset(f_b, thrust)`` (b2 core) or ``reset(nav, thrust)`` (helper briefs)."""
    if f_b is not None and hasattr(f_b, "f_b"):
        f_b = f_b.f_b
    return f_b, thrust


# ---------------------------------------------------------------------------------------------
# registry
# ---------------------------------------------------------------------------------------------
POSITION_DESIGNS = ("b2", "b1g", "b1e", "a", "g1", "g2", "h")
INNER_MODE = {"b2": MODE_RATES, "b1g": MODE_GRAVITY, "b1e": MODE_ATTITUDE, "a": MODE_ANG_ACCEL,
              "g1": MODE_ANG_ACCEL, "g2": MODE_ANG_ACCEL, "h": MODE_ANG_ACCEL}
ATTITUDE_LAWS = ("gravity_a", "gravity_c", "gravity_c0", "gravity_d", "euler")


_SPECS_OF = {"b2": ("position_rd3", "POSITION_SPECS"), "b1g": ("position_b1", "POSITION_B1_SPECS"),
             "b1e": ("position_b1", "POSITION_B1_SPECS"), "a": ("position_rd4", "POSITION_RD4_SPECS"),
             "g1": ("backstepping_g1", "BACKSTEPPING_G1_SPECS"), "g2": ("backstepping_g2", "BACKSTEPPING_SPECS"),
             "h": ("cfb_h", "CFB_H_SPECS")}


def position_specs(design: str) -> list:
    """Parameter specs of a position design (the ``position.*`` block)."""
    import importlib
    if design not in _SPECS_OF:
        raise ValueError(f"unknown position design {design!r}; known: {list(POSITION_DESIGNS)}")
    mod, name = _SPECS_OF[design]
    m = importlib.import_module(f"quad_control.{mod}")
    return list(getattr(m, name, None) or getattr(m, "BACKSTEPPING_SPECS"))


def make_position_controller(design: str, vehicle: VehicleParams, params: dict | None = None, gains=None,
                             heading_params: dict | None = None):
    """Position controller of ``design`` (see :data:`POSITION_DESIGNS`) with the common interface."""
    if design == "b2":
        from .position_rd3 import PositionControllerRD3 as cls
    elif design == "b1g":
        from .position_b1 import PositionB1Gravity as cls
    elif design == "b1e":
        from .position_b1 import PositionB1Euler as cls
    elif design == "a":
        from .position_rd4 import PositionRD4 as cls
    elif design == "g1":
        from .backstepping_g1 import BacksteppingG1 as cls
    elif design == "g2":
        from .backstepping_g2 import BacksteppingG2 as cls
    elif design == "h":
        from .cfb_h import CommandFilteredBacksteppingH as cls
    else:
        raise ValueError(f"unknown position design {design!r}; known: {list(POSITION_DESIGNS)}")
    ctrl = cls(vehicle, params, gains=gains, heading_params=heading_params)
    if not hasattr(ctrl, "update"):
        ctrl.update = lambda ref, nav, dt: ctrl.step(nav, ref, dt)
    return ctrl


def make_attitude_law(name: str = "gravity_a", params: dict | None = None):
    """Inner-loop attitude law object with ``angular_accel(cmd, q, omega, dt)`` and ``reset(q, omega)``."""
    if name == "euler":
        from .attitude_euler import EulerNDI
        return EulerNDI(params)
    if name.startswith("gravity_"):
        from .attitude_gravity import make_gravity_attitude_law
        return make_gravity_attitude_law(name[len("gravity_"):], params)
    raise ValueError(f"unknown attitude law {name!r}; known: {list(ATTITUDE_LAWS)}")


def attitude_law_for(design: str, gravity_law: str = "gravity_a", params: dict | None = None):
    """The attitude law a position design's inner loop needs (None for rate / angular-acceleration modes)."""
    mode = INNER_MODE.get(design)
    if mode is None:
        raise ValueError(f"unknown position design {design!r}; known: {list(POSITION_DESIGNS)}")
    if mode == MODE_GRAVITY:
        return make_attitude_law(gravity_law, params)
    if mode == MODE_ATTITUDE:
        return make_attitude_law("euler", params)
    return None


class DesignStack:
    """Position design + (attitude law) + b2 rate loop with L1 and allocation, wired for one design.

    ``step(nav, ref, dt, omega=None)`` runs the position loop on ``nav`` and the rate loop on the
    gyro rates ``omega`` (default ``nav.omega``) and returns the rotor-speed command (4,).
    ``l1`` False switches the L1 augmentation off (the thesis's design comparisons use the baseline).
    """

    def __init__(self, design: str, vehicle: VehicleParams, params: dict | None = None, gains=None,
                 attitude_law: str = "gravity_a", attitude_params: dict | None = None, rate_params: dict | None = None,
                 l1: bool = False, heading_params: dict | None = None):
        from .gains import design_b2
        from .rate_rd1 import RateController
        self.design = design
        self.gains = gains if gains is not None else design_b2({}, vehicle.tau_motor)
        self.position = make_position_controller(design, vehicle, params, gains=self.gains,
                                                  heading_params=heading_params)
        self.attitude = attitude_law_for(design, attitude_law, attitude_params)
        self.rate = RateController(vehicle, rate_params, gains=self.gains, attitude_law=self.attitude)
        self.rate.l1.set_enabled(bool(l1))
        self.cmd = None

    def reset(self, nav: NavState, thrust: float | None = None) -> None:
        self.position.reset(nav.f_b, thrust)
        self.rate.reset(nav.omega, thrust)
        if self.attitude is not None:
            self.attitude.reset(nav.q, nav.omega)

    def step(self, nav: NavState, ref, dt: float, omega=None, q=None):
        self.cmd = cmd = self.position.step(nav, ref, dt)
        self.rate.set_command(cmd)
        res = self.rate.step(nav.omega if omega is None else omega, dt, q=nav.q if q is None else q)
        return res.n


class ClosedLoopLog:
    """Time histories of one closed-loop run (numpy arrays, one row per control step)."""

    def __init__(self, n: int):
        self.t = np.zeros(n)
        self.r = np.zeros((n, 3))
        self.v = np.zeros((n, 3))
        self.r_ref = np.zeros((n, 3))
        self.v_ref = np.zeros((n, 3))
        self.omega = np.zeros((n, 3))        # true body rates
        self.gyro = np.zeros((n, 3))         # rates fed to the controller
        self.f_b = np.zeros((n, 3))          # specific force fed to the controller
        self.euler = np.zeros((n, 3))
        self.thrust = np.zeros(n)
        self.ang_accel = np.zeros((n, 3))    # omega_dot_d sent to the inertial decoupling
        self.rates_cmd = np.zeros((n, 3))
        self.g_xy_cmd = np.zeros((n, 2))
        self.bs_term = np.zeros((n, 3))
        self.xi3_term = np.zeros((n, 3))

    @property
    def pos_error(self) -> np.ndarray:
        return np.linalg.norm(self.r_ref - self.r, axis=1)


def closed_loop(stack: DesignStack, plant, reference, t_end: float, dt: float = 1e-3, sensors: bool = True,
                events=None, nav_fn=None) -> ClosedLoopLog:
    """Run ``stack`` on ``plant`` for ``t_end`` seconds at the control step ``dt`` (= the plant's step).

    ``plant``: an :class:`ideal_model.IdealQuad` or a ``quad_sim.simulator.Simulator`` (``step(n)``,
    ``state``; with ``sensors`` the gyro/accelerometer of the plant's IMU samples in ``measurements``
    feed the controller, position/velocity/attitude are the truth). ``reference(t) -> RefState``.
    ``events``: optional ``callable(t, plant)`` called before each step (disturbances).
    ``nav_fn``: optional ``callable(plant, nav)`` to fill the NavState yourself (estimators).
    """
    from quad_common.rotations import euler_from_quat
    n = int(round(t_end / dt))
    log = ClosedLoopLog(n)
    s = plant.state
    nav = NavState(r=s.r.copy(), v=s.v.copy(), q=s.q.copy(), omega=s.omega.copy(), f_b=s.f_b.copy(), t=0.0)
    stack.reset(nav)
    pos = stack.position
    for k in range(n):
        t = k * dt
        if events is not None:
            events(t, plant)
        ref = reference(t)
        n_cmd = stack.step(nav, ref, dt)
        cmd = stack.cmd
        log.t[k] = t
        log.r_ref[k] = ref.r
        log.v_ref[k] = ref.v
        log.gyro[k] = nav.omega
        log.f_b[k] = nav.f_b
        log.thrust[k] = stack.rate.thrust
        log.ang_accel[k] = stack.rate.omega_dot_d
        log.rates_cmd[k] = cmd.rates
        log.g_xy_cmd[k] = cmd.g_xy
        bt = getattr(pos, "bs_term", None)
        if bt is not None:
            log.bs_term[k] = bt
        xt = getattr(pos, "xi3_term", None)
        if xt is not None:
            log.xi3_term[k] = xt
        plant.step(n_cmd)
        s = plant.state
        log.r[k] = s.r
        log.v[k] = s.v
        log.omega[k] = s.omega
        log.euler[k] = euler_from_quat(s.q)
        if nav_fn is not None:
            nav_fn(plant, nav)
            continue
        nav.r = s.r.copy(); nav.v = s.v.copy(); nav.q = s.q.copy(); nav.t = t + dt
        got = False
        if sensors:
            for m in getattr(plant, "measurements", ()):
                if hasattr(m, "gyro") and hasattr(m, "accel"):
                    nav.omega = np.asarray(m.gyro, dtype=float).copy()
                    nav.f_b = np.asarray(m.accel, dtype=float).copy()
                    got = True
        if not got and not (sensors and hasattr(plant, "measurements")):
            nav.omega = s.omega.copy()
            nav.f_b = s.f_b.copy()
    # the reference was logged at t while the state is at t + dt: align (reference at t + dt)
    log.r_ref[:-1] = log.r_ref[1:]
    log.v_ref[:-1] = log.v_ref[1:]
    log.r_ref[-1] = reference(n * dt).r
    log.v_ref[-1] = reference(n * dt).v
    return log
