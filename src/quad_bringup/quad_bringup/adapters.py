"""Adapters: the default flight controller (design b2 + L1, thesis §6.1.2 / ch. 7) behind the controller
interface of other Python quadrotor simulators (ROS-free).

:class:`FlatOutputController` has the interface of rotorpy's ``controller_template``::

    ctrl = FlatOutputController(quad_params)            # a plain vehicle parameter dict (rotorpy's keys)
    u = ctrl.update(t, state, flat_output)               # every simulation step
    u["cmd_motor_speeds"]                                # rad/s, the simulator's rotor numbering

``state``: ``x`` (m), ``v`` (m/s) in the simulator's world frame (z up, ENU), ``q`` (x, y, z, w) body
-> world, ``w`` (rad/s) body rates (body z up, FLU). ``flat_output``: ``x``, ``x_dot``, ``x_ddot``,
``x_dddot``, ``x_ddddot``, ``yaw``, ``yaw_dot`` (world ENU). Frames are converted with
``quad_common.frames`` (ENU/FLU <-> NED/FRD) and one constant body yaw: the parameter dict's rotor
arrangement (``rotor_pos``, ``rotor_directions``) is matched to the nearest of our layouts (thesis eq.
4.39, ``plus`` or ``x``) by turning the body axes a multiple of 90 deg about body z (:func:`body_map`),
so the model has the same forces and moments for the same rotor speeds (for rotorpy's Hummingbird our
body x is its +y, as in ``quad_sim.rotorpy_crosscheck``).

Inside: :class:`quad_control.truth_loop.TruthLoop`, the flight core on the given (true) state:
:class:`quad_control.outer_loop.OuterLoop` (reference generator + b2 position loop) and
:class:`quad_control.inner_loop.InnerLoop` (supervisor, RD1 rate loop + L1 + allocation) with their
default parameters (``params`` nested by node name overrides them), stepped once per call. The flat output of each call is the reference generator's trajectory sample (a live
trajectory). The controller starts as after an in-air restart at its *second* call, the first one with a measured specific force
(below): the first call holds the state's rotor speeds (else the initial thrust with zero moment). A specific force
guessed at the first call (the thrust along body z) misses the drag and the wind: on rotorpy's lissajous, which
starts at 4.5 m/s, by 2.2 m/s^2, which the acceleration feedback turned into a rotor at zero on the first sample
with the default gains and a 30 cm excursion with faster accepted ones. It starts from the thrust the vehicle has
(the state's rotor speeds when it gives them, else the flat output's ``m |a - g|``); the reference model starts on
the flat output of that call, and its state is the position design's first reference, so the design commands from
that sample on (the reference generator's own first reference comes a sample or two later, and until then the
supervisor's level-hover fallback would fly: on a banked start, a full-authority levelling kick).

What the simulator does not give is estimated from what it gives: the inner loop's accelerometer
(specific force) and the position loop's acceleration feedback are the finite difference of the given
velocity, ``f_B = M_BW ((v_k - v_{k-1}) / dt - g_W)`` (one step late; when the time does not advance, the
previous value; none at the first call, which therefore only holds the rotors): the mean acceleration over the last step, about
half a step late, exact for the rigid body (no vibration, no sensor offset). The navigation is the given true
state. The wind and the aerodynamics the vehicle model lacks (rotorpy's translational lift, quadratic drag, the
rotor drag at other than hover speeds) reach the loops only through that specific force: as the measured
residual of §8.1.2.2 and, with design b2's ``disturbance_rate_gain`` (on by default), as its rate in the inversion
(``quad_control.disturbance_rate``).
"""
from __future__ import annotations

import math

import numpy as np

from quad_common import frames as F
from quad_common.params import ParamError
from quad_common.rotations import G0, dcm_from_quat, quat_from_euler, quat_mul
from quad_common.types import ImuSample, NavState, RefState
from quad_common.vehicle import VehicleParams
from quad_control.truth_loop import TruthLoop
from quad_reference.sampled_trajectory import SampledTrajectory

_LIVE_DURATION = 1e9       # s: the live trajectory never ends (the simulator decides)
_DT_MIN = 1e-6             # s: a time step shorter than this does not difference the velocity
THRUST_TO_WEIGHT_MAX = 8.0  # the controller's thrust limit at most this times the weight (vehicle_from_params)


def body_map(rotor_pos: dict, rotor_directions) -> tuple[float, str, list]:
    """(offset, layout, order) that turns the parameter dict's rotors into ours: body vectors map as
    ``v_ours = Rz(-offset) flu_to_frd(v_theirs)`` (``offset`` a multiple of 90 deg), our ``layout`` (plus / x) and
    ``order[i]`` = the dict's rotor index (0-based) that is our rotor i+1 (same position and spin).
    Raises ValueError if no layout matches (rotors not at 0/45 + k 90 deg, or spins not alternating)."""
    names = list(rotor_pos)
    if len(names) != 4 or len(list(rotor_directions)) != 4:
        raise ValueError("four rotors needed (rotor_pos, rotor_directions)")
    frd = [F.flu_to_frd(rotor_pos[k]) for k in names]
    ang = [math.atan2(p[1], p[0]) for p in frd]
    spin_down = [-float(s) for s in rotor_directions]          # spin about up -> about down
    ours = VehicleParams()
    found = []
    for layout in ("x", "plus"):
        signs = ours.replace(rotor_layout=layout).yaw_signs
        base = math.pi / 4.0 if layout == "x" else 0.0
        for k in range(4):
            off = k * math.pi / 2.0
            order = []
            for i in range(4):
                want = base + i * math.pi / 2.0
                hit = [j for j in range(4) if abs(math.remainder(ang[j] - off - want, 2 * math.pi)) < 1e-3
                       and (spin_down[j] > 0) == (signs[i] > 0)]
                if len(hit) != 1:
                    break
                order.append(hit[0])
            if len(order) == 4:
                found.append((order != [0, 1, 2, 3], off, layout, order))
    if found:     # the dict's own rotor numbering where one of the matches keeps it
        _, off, layout, order = min(found, key=lambda f: f[0])
        return off, layout, order
    raise ValueError("rotor arrangement matches neither the plus nor the x layout of eq. 4.39")


def vehicle_from_params(qp: dict) -> tuple[VehicleParams, float, list]:
    """Our vehicle model from a plain parameter dict (rotorpy's ``quad_params`` keys): (vehicle, body
    offset, rotor order) with :func:`body_map`. Thrust ``k_eta w^2`` -> ``k_n = k_eta w_max^2``, ``n = w /
    w_max``; yaw moment ``k_m w^2`` -> ``k_m / k_eta`` (m); motor lag ``tau_m``; the rotor drag ``k_d``,
    ``k_z`` taken at the hover speeds as a linear body drag and ``c_D*`` as the quadratic drag."""
    off, layout, order = body_map(qp["rotor_pos"], qp.get("rotor_directions", [1, -1, 1, -1]))
    k_eta = float(qp["k_eta"])
    if not k_eta > 0.0:
        raise ParamError("k_eta must be > 0")
    wmax = float(qp["rotor_speed_max"])
    k_n = k_eta * wmax * wmax
    # body axes: ours = Rz(-off) (their FRD) -> per-axis magnitudes permute with |M|
    M = np.abs(_rz(-off) @ F.T_BODY)
    I = np.diag([float(qp["Ixx"]), float(qp["Iyy"]), float(qp["Izz"])])
    inertia = np.diag(M @ I @ M.T).tolist()
    mass = float(qp["mass"])
    w_hover = math.sqrt(mass * G0 / (4.0 * k_eta))
    lin = M @ (np.array([qp.get("k_d", 0.0), qp.get("k_d", 0.0), qp.get("k_z", 0.0)], dtype=float) * 4.0 * w_hover)
    quad = M @ np.array([qp.get("c_Dx", 0.0), qp.get("c_Dy", 0.0), qp.get("c_Dz", 0.0)], dtype=float)
    arm = float(np.linalg.norm(np.asarray(next(iter(qp["rotor_pos"].values())), dtype=float)))
    # the controller's thrust range: the rotors' 4 k_n, at most THRUST_TO_WEIGHT_MAX x the weight (the
    # flight core's reference models keep 10 % of the range free at each end, in which a vehicle of more
    # than ~9:1 thrust-to-weight could not hover; rotorpy's Hummingbird has 10:1)
    t_max = min(4.0 * k_n, THRUST_TO_WEIGHT_MAX * mass * G0)
    vp = VehicleParams(mass=mass, inertia=inertia, cg_offset=[0.0, 0.0, 0.0], arm_length=arm, rotor_layout=layout,
                       k_n=k_n, rotor_exponent=2.0, k_m=float(qp["k_m"]) / k_eta, tau_motor=float(qp["tau_m"]),
                       omega_max=wmax, thrust_min=0.0, thrust_max=t_max, drag_linear=lin.tolist(),
                       drag_quadratic=quad.tolist())
    return vp, off, order


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class _LiveTrajectory(SampledTrajectory):
    """The reference generator's trajectory: whatever flat output the simulator gave at this call. As a
    sampled trajectory it is checked on its samples only: the start point, held (its speed is not known
    in advance; the reference model's own limits apply)."""

    def __init__(self):
        super().__init__([0.0, _LIVE_DURATION], np.zeros((2, 3)))
        self.smp = RefState()

    def start_at(self, r) -> None:
        self.r[:] = np.asarray(r, dtype=float)

    def max_speed(self) -> float:
        return 0.0

    def sample(self, t, out=None):
        return self.smp


class FlatOutputController:
    """The default flight core behind ``update(t, state, flat_output)`` (see the module doc).

    ``quad_params``: the vehicle parameter dict; ``params``: {node: nested params} over the flight core's
    defaults (e.g. ``{"position_controller": {"rate_hz": 1000}}``); ``design`` / ``l1``: the position
    design and the L1 augmentation; ``reference_model``: False feeds the flat output to the position loop
    directly (no 4th-order model; the flat output then must be smooth up to snap).
    """

    def __init__(self, quad_params: dict, params: dict | None = None, design: str = "b2", l1: bool = True,
                 reference_model: bool = True):
        self.vehicle, self.body_offset, self.order = vehicle_from_params(quad_params)
        # the position loop at its node default (500 Hz) unless params say otherwise
        self.core = TruthLoop(self.vehicle, design, l1, params=params, rate_hz=500.0)
        self.params = self.core.params
        self.outer, self.inner = self.core.outer, self.core.inner
        self.use_reference = bool(reference_model)
        # body vectors: ours = Rz(-offset) flu_to_frd(theirs); attitude: their body <- our body (in FLU
        # terms) is a turn by -offset about body up (conjugating the z turn by FLU <-> FRD flips its sense)
        self._q_off = quat_from_euler(0.0, 0.0, -self.body_offset)
        self._r_off = _rz(-self.body_offset)
        self.omega_max = float(self.vehicle.omega_max)
        self.reset()

    def reset(self) -> None:
        self.outer.reset()
        self.inner.reset()
        self.traj = _LiveTrajectory()
        self.nav = NavState()
        self._v_prev = None
        self._t_prev = None
        self._have_f = False          # a specific force measured (finite difference of two velocities)
        self._started = False
        self.last = None

    # ------------------------------------------------------------------ conversions (frames + body offset)
    def _body_in(self, v_flu) -> np.ndarray:
        """Their body vector (FLU) -> ours (FRD)."""
        return self._r_off @ F.flu_to_frd(v_flu)

    def _body_out(self, v_frd) -> np.ndarray:
        """Our body vector (FRD) -> theirs (FLU)."""
        return F.frd_to_flu(self._r_off.T @ np.asarray(v_frd, dtype=float))

    def _yaw_in(self, yaw_enu: float) -> float:
        return F.yaw_enu_to_ned(float(yaw_enu) - self.body_offset)     # our front is their x turned by -offset

    def _state_in(self, t: float, state: dict) -> NavState:
        nav = self.nav
        nav.r[:] = F.enu_to_ned(state["x"])
        nav.v[:] = F.enu_to_ned(state["v"])
        qx, qy, qz, qw = (float(c) for c in state["q"])
        nav.q[:] = F.quat_enu_flu_to_ned_frd(quat_mul(np.array((qw, qx, qy, qz)), self._q_off))
        nav.omega[:] = self._body_in(state["w"])
        # specific force from the velocity difference (module doc)
        if self._v_prev is not None and t - self._t_prev > _DT_MIN:
            a_w = (nav.v - self._v_prev) / (t - self._t_prev)
            nav.f_b[:] = dcm_from_quat(nav.q).T @ (a_w - (0.0, 0.0, G0))
            self._v_prev, self._t_prev = nav.v.copy(), t
            self._have_f = True
        elif self._v_prev is None:
            nav.f_b[:] = dcm_from_quat(nav.q).T @ np.array((0.0, 0.0, -G0))
            self._v_prev, self._t_prev = nav.v.copy(), t
        nav.t = t
        return nav

    def _flat_in(self, t: float, flat: dict) -> RefState:
        s = self.traj.smp
        for dst, key in ((s.r, "x"), (s.v, "x_dot"), (s.a, "x_ddot"), (s.j, "x_dddot"), (s.s, "x_ddddot")):
            dst[:] = F.enu_to_ned(flat.get(key, (0.0, 0.0, 0.0)))
        s.yaw = self._yaw_in(flat.get("yaw", 0.0))
        s.yaw_rate = F.yaw_enu_to_ned(float(flat.get("yaw_dot", 0.0))) - F.yaw_enu_to_ned(0.0)
        s.yaw_acc = F.yaw_enu_to_ned(float(flat.get("yaw_ddot", 0.0))) - F.yaw_enu_to_ned(0.0)
        s.t = t
        return s

    def _initial_thrust(self, state: dict, ref: RefState) -> float:
        """The thrust the vehicle has at the first call: from the state's rotor speeds when it gives them
        (rotorpy's ``rotor_speeds``, rad/s: ``k_n (omega / omega_max)^p`` per rotor), else the flat output's
        ``m |a - g_W|``; clamped to the thrust range. (A start on a turning trajectory from the hover thrust
        put the rotors at a limit for the first 0.1-0.3 s.)"""
        vp = self.vehicle
        w = state.get("rotor_speeds") if hasattr(state, "get") else None
        thrust = None
        if w is not None:
            w = np.asarray(w, dtype=float).ravel()
            if w.size == 4 and np.all(np.isfinite(w)) and self.omega_max > 0.0:
                n = np.clip(np.abs(w) / self.omega_max, 0.0, 1.0)
                thrust = float(np.sum(self._rotor_thrust(n)))
        if thrust is None:
            a = ref.a - np.array((0.0, 0.0, G0))
            thrust = vp.mass * float(np.linalg.norm(a)) if np.all(np.isfinite(a)) else vp.hover_thrust
        lo = max(float(vp.thrust_min), 0.05 * vp.hover_thrust)
        return min(max(thrust, lo), float(vp.thrust_max))

    # ------------------------------------------------------------------ the controller interface
    def update(self, t: float, state: dict, flat_output: dict) -> dict:
        """One control step: ``cmd_motor_speeds`` (rad/s, their rotor order), ``cmd_motor_thrusts`` (N),
        ``cmd_thrust`` (N), ``cmd_moment`` (N m, their body FLU), ``cmd_q`` (unchanged attitude, x y z w)."""
        t = float(t)
        nav = self._state_in(t, state)
        ref = self._flat_in(t, flat_output)
        outer = self.outer
        if not self._started:
            if not self._have_f:
                return self._hold_output(state, ref)
            self._started = True
            thrust = self._initial_thrust(state, ref)
            self.core.reset(nav, thrust, t)
            # the 4th-order model starts on the flat output (its r, v, a, j and heading): no transient when
            # the simulator starts the vehicle on a moving trajectory
            outer.reference.model.reset(ref.r, v=ref.v, a=ref.a, j=ref.j, yaw=ref.yaw, yaw_rate=ref.yaw_rate, t=t)
            self.traj.start_at(ref.r)
            ok, why = outer.set_trajectory(self.traj, t if t > 0.0 else None)
            if not ok:
                raise ValueError(f"flat output refused by the reference generator: {why}")
            if self.use_reference:
                # the generator's first reference comes a sample or two after it engages: the model's state at
                # the start is the reference of this call, so the design commands from this sample on instead
                # of the supervisor's level-hover fallback
                r0 = outer.reference.model.out
                r0.t = t
                outer.position.feed_reference(r0, t)
        out = self.core.update(nav, ImuSample(t=t, gyro=nav.omega.copy(), accel=nav.f_b.copy()),
                               None if self.use_reference else ref)
        n = out.n
        w = np.empty(4)
        for i, j in enumerate(self.order):
            w[j] = float(n[i]) * self.omega_max
        f = self._rotor_thrust(n)
        thr = np.empty(4)
        for i, j in enumerate(self.order):
            thr[j] = f[i]
        self.last = out
        return {"cmd_motor_speeds": w, "cmd_motor_thrusts": thr, "cmd_thrust": float(out.thrust),
                "cmd_moment": self._body_out(out.moments), "cmd_q": np.asarray(state["q"], dtype=float)}

    def _rotor_thrust(self, n) -> np.ndarray:
        """Thrust per rotor (N) of normalised speeds ``n``: ``k_n n^p`` (the model's rotor law)."""
        return self.vehicle.k_n * np.asarray(n, dtype=float) ** self.vehicle.rotor_exponent

    def _hold_output(self, state: dict, ref: RefState) -> dict:
        """The output before the first measured specific force: the state's rotor speeds when it gives them
        (clipped to the rotor range), else the initial thrust spread evenly with zero moment."""
        vp = self.vehicle
        w = state.get("rotor_speeds") if hasattr(state, "get") else None
        w = None if w is None else np.asarray(w, dtype=float).ravel()
        if w is None or w.size != 4 or not np.all(np.isfinite(w)):
            thrust = self._initial_thrust(state, ref)
            n = (max(thrust, 0.0) / (4.0 * vp.k_n)) ** (1.0 / vp.rotor_exponent)
            w = np.full(4, min(max(n, 0.0), 1.0) * self.omega_max)
        w = np.clip(np.abs(w), 0.0, self.omega_max)
        n = w / self.omega_max if self.omega_max > 0.0 else np.zeros(4)
        thr = self._rotor_thrust(n)
        return {"cmd_motor_speeds": w, "cmd_motor_thrusts": thr, "cmd_thrust": float(np.sum(thr)),
                "cmd_moment": np.zeros(3), "cmd_q": np.asarray(state["q"], dtype=float)}

    def status(self) -> dict:
        return {"inner": self.inner.status(), "outer": self.outer.status(), "body_offset_rad": self.body_offset,
                "rotor_order": list(self.order)}


__all__ = ["FlatOutputController", "vehicle_from_params", "body_map"]
