"""A position design + its attitude law + the rate loop, wired for one design, and a closed-loop driver on an
ideal plant or the simulator: the design-comparison tests (thesis §6.4) use it. A flight stack is the flight
core (``quad_control.inner_loop`` / ``outer_loop``), not this."""
from __future__ import annotations

import numpy as np

from quad_common.types import NavState
from quad_common.vehicle import VehicleParams

from . import attitude_law_for, make_position_controller


class DesignStack:
    """Position design + (attitude law) + b2 rate loop with L1 and allocation, wired for one design.

    ``step(nav, ref, dt, omega=None)`` runs the position loop on ``nav`` and the rate loop on the
    gyro rates ``omega`` (default ``nav.omega``) and returns the rotor-speed command (4,).
    ``l1`` False switches the L1 augmentation off (the thesis's design comparisons use the baseline).
    """

    def __init__(self, design: str, vehicle: VehicleParams, params: dict | None = None, gains=None,
                 attitude_law: str = "gravity_a", attitude_params: dict | None = None, rate_params: dict | None = None,
                 l1: bool = False, heading_params: dict | None = None):
        from ..gains import design_b2
        from ..rate_rd1 import RateController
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
