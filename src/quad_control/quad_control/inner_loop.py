"""The inner loop of the flight core: safety supervisor + RD1 rate loop + L1 + allocation + gyro bias
(thesis §6.1.2 eqs. 6.22-6.24, §7.2, §5.1), ROS-free. What the ``rate_controller`` node runs, and what an
in-process flight stack runs once per IMU sample.

Data flow of one IMU sample (:meth:`InnerLoop.step`)::

    ImuSample -> finite? -> gyro - learnt bias -> supervisor.feed_imu -> stamp increasing? -> dt clamp
              -> supervisor.update (state machine) -> supervisor.select_command (outer loop's command,
                 the fallback hover / descent command, or none)
              -> RateController.step (RD1 + L1 + inertial decoupling 5.7 + allocation 5.1-5.4)
              -> supervisor.gate -> InnerOutput.n (4 values in [0, 1], never NaN)

Inputs between samples: :meth:`feed_command` (the position loop's :class:`InnerCommand`),
:meth:`feed_estimate` (the navigation estimate: freshness, the fallback's attitude and velocity, the
position std for arming), :meth:`feed_attitude` (the AHRS attitude, needed only by the attitude-law
modes of designs b1g / b1e). The gyro bias is learnt as ``raw - corrected`` at the same stamp, the
corrected rates coming from the attitude estimate (``feed_attitude``) when the design reads it, else from
the navigation estimate.

Parameters (nested dict, the same names as the node's parameters in ``config/*.yaml``)::

    {"design": "b2", "attitude_law": "gravity_a", "l1_enabled": True, "dt_max": 0.02,
     "gains": {...}, "rate": {...}, "l1": {...}, "allocation": {...}, "supervisor": {...}}

validated against :data:`INNER_LOOP_PARAMS` and :data:`INNER_LOOP_BLOCKS`. The supervisor block starts
from :data:`SUPERVISOR_DEFAULTS` (this loop needs only the IMU and the command; the estimate is
optional unless ``supervisor.require_estimate`` is given).
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.params import ParamError, ParamSpec, validate
from quad_common.types import MODE_ANG_ACCEL, MODE_ATTITUDE, MODE_GRAVITY, MODE_RATES, ImuSample, InnerCommand, \
    NavState
from quad_common.vehicle import VehicleParams

from .allocation import ALLOCATION_PARAMS
from .core_params import nest_params, rebuild_block
from .designs import ATTITUDE_LAWS, POSITION_DESIGNS, attitude_law_for
from .gains import GAINS_PARAMS, flight_gains
from .l1_rate import L1_BLOCK_PARAMS
from .rate_rd1 import RATE_PARAMS, RateController
from .supervisor import ARMED, DESCENT, DISARMED, FALLBACK_HOVER, STATE_NAMES, SUPERVISOR_PARAMS, Supervisor

INNER_LOOP_PARAMS = [
    ParamSpec("design", "b2", "position design whose inner loop runs here (selects the attitude law)",
              choices=POSITION_DESIGNS, read_only=True),
    ParamSpec("attitude_law", "gravity_a", "ch. 5 attitude law for the gravity-vector mode", choices=ATTITUDE_LAWS,
              read_only=True),
    ParamSpec("l1_enabled", True, "L1 adaptive augmentation of the rate loop (switchable at run time)"),
    ParamSpec("dt_max", 0.02, "IMU gaps longer than this are clamped (s)", 0.001, 1.0),
]

#: parameter blocks of the inner loop: {prefix: specs}, declared by the node as ``prefix.name``
INNER_LOOP_BLOCKS = {"gains": GAINS_PARAMS, "rate": RATE_PARAMS, "l1": L1_BLOCK_PARAMS, "allocation": ALLOCATION_PARAMS,
                     "supervisor": SUPERVISOR_PARAMS}

#: the fallback here needs only the IMU and the inner command; the estimate is optional
SUPERVISOR_DEFAULTS = {"require_estimate": False}

#: supervisor states in which the vehicle is in the air (a restarted loop resumes in the fallback hover)
FLYING_STATES = (ARMED, FALLBACK_HOVER, DESCENT)

_MODES = (MODE_RATES, MODE_GRAVITY, MODE_ATTITUDE, MODE_ANG_ACCEL)
_BIAS_GAIN = 0.05        # low-pass gain of the gyro-bias learning per estimate
_BIAS_MAX = 0.2          # |raw - corrected| above this (rad/s) is not a bias (a stamp mismatch): ignored
_RAW_KEEP = 64           # raw gyro samples kept for the bias matching
_DT_FIRST = 0.001        # dt of the first sample (s)
_DT_MIN = 1e-5           # dt guard: a step never integrates over less than this (s)
_ZERO4 = np.zeros(4)


class InnerOutput:
    """Result of one :meth:`InnerLoop.step` (one object per loop, updated in place).

    ``n``: 4 normalised rotor speeds in [0, 1], never NaN; ``state``: supervisor state
    (``supervisor.STATE_NAMES``); ``armed``: the rotors are commanded (state not DISARMED, or a
    rejected sample held while flying); ``following``: the outer loop's commands are flown (ARMED);
    ``state_changed`` / ``reason``: a state change happened in this step and why; ``rejected``: list of
    ``(input, reason)`` refused in this step; ``thrust`` (N) / ``moments`` (N m, FRD): the rate loop's
    demand; ``t``: the sample's time.
    """

    __slots__ = ("n", "state", "armed", "following", "state_changed", "reason", "rejected", "thrust", "moments",
                 "t")

    def __init__(self):
        self.n = np.zeros(4)
        self.state = DISARMED
        self.armed = False
        self.following = False
        self.state_changed = False
        self.reason = ""
        self.rejected: list = []
        self.thrust = 0.0
        self.moments = [0.0, 0.0, 0.0]
        self.t = 0.0


def split_params(params: dict | None) -> tuple[dict, dict]:
    """Validate the nested inner-loop parameters: returns (top-level cfg, {block: validated dict}).

    Top-level keys that are not :data:`INNER_LOOP_PARAMS` (the node's own, e.g. ``status_rate``) are
    ignored; block keys are checked strictly. The supervisor block is the given keys on top of
    :data:`SUPERVISOR_DEFAULTS`."""
    top, given = nest_params(params, INNER_LOOP_BLOCKS)
    cfg = validate(INNER_LOOP_PARAMS, top, allow_unknown=True)
    blocks = {}
    for name, specs in INNER_LOOP_BLOCKS.items():
        g = dict(given.get(name, {}))
        if name == "supervisor":
            g = {**SUPERVISOR_DEFAULTS, **g}
        blocks[name] = validate(specs, g)
    return cfg, blocks


class InnerLoop:
    """Supervisor + RD1 rate loop + L1 + allocation + gyro-bias handling (see the module doc).

    Raises :class:`ParamError` for a parameter set that is refused (out of range, broken time-scale
    separation); after construction no call raises for finite or non-finite input.
    """

    def __init__(self, vehicle: VehicleParams, params: dict | None = None):
        self.vehicle = vehicle
        cfg, blocks = split_params(params)
        self.cfg, self.blocks = cfg, blocks
        self.design = cfg["design"]
        try:
            self.attitude_law = attitude_law_for(self.design, cfg["attitude_law"])
            self._build()
            self.sup = Supervisor(vehicle, blocks["supervisor"])
        except ParamError:
            raise
        except ValueError as e:
            raise ParamError(str(e)) from e
        #: the design's inner mode reads the AHRS attitude (feed_attitude), else the estimate's
        self.uses_attitude = self.attitude_law is not None
        self.dt_max = float(cfg["dt_max"])
        self.out = InnerOutput()
        self.gyro_bias = np.zeros(3)
        self._cmd_buf = (InnerCommand(), InnerCommand())   # double buffer: the supervisor holds a copy
        self._cmd_k = 0
        self._cmd_new = False
        self.reset()

    def _build(self) -> None:
        b = self.blocks
        # the flight core's one gain design (gains.flight_gains): margin-checked on this loop's elements (the l1
        # block; the position blocks the position loop holds at their shipped defaults)
        g, el = flight_gains(b["gains"], self.vehicle.tau_motor, l1_params=b["l1"])
        ctrl = RateController(self.vehicle, b["rate"], gains=g, attitude_law=self.attitude_law,
                              l1_params=b["l1"], allocation_params=b["allocation"])
        ctrl.l1.set_enabled(bool(self.cfg["l1_enabled"]))
        self.gains, self.loop_elements, self.ctrl = g, el, ctrl

    # ------------------------------------------------------------------ life cycle
    def reset(self, t: float | None = None) -> None:
        """Back to the start: disarmed, no inputs, no learnt bias, fresh filters (``t``: time of the reset)."""
        self.sup = Supervisor(self.vehicle, self.blocks["supervisor"])
        self.ctrl.reset(None, self.vehicle.thrust_min)
        self.nav = NavState()
        self.have_att = False
        self.t_prev: float | None = None if t is None else float(t)
        self._raw: dict = {}
        self.gyro_bias[:] = 0.0
        self.last_n = np.zeros(4)
        self._last_state = None
        self._resume_thrust: float | None = None
        self._resume_pending = False
        self.rejected = 0
        self.refused_commands = 0
        self.faults = 0
        self.last_fault = ""
        self.last_refusal = ""
        self._cmd_new = False
        self.out.rejected.clear()

    def set_l1_enabled(self, on: bool) -> None:
        self.cfg["l1_enabled"] = bool(on)
        self.ctrl.l1.set_enabled(bool(on))

    def set_param(self, block: str, name: str, value) -> None:
        """Change one block parameter (``rate``, ``l1``, ``allocation``, ``gains``) while disarmed; raises
        ValueError (flying, or the set is refused: range, time-scale separation) and keeps the old loop."""
        if block == "supervisor":
            return
        if block not in self.blocks:
            raise ValueError(f"unknown inner-loop parameter block {block!r}")
        if self.sup.flying:
            raise ValueError("rate-loop parameters can only be changed while disarmed")
        rebuild_block(self, INNER_LOOP_BLOCKS[block], block, name, value)

    # ------------------------------------------------------------------ inputs
    def feed_command(self, cmd: InnerCommand, t: float) -> bool:
        """The position loop's command, valid at ``t`` (its estimate's stamp). The command is copied.
        False (counted, ``last_refusal`` says why) for an unknown mode, a mode this design's inner loop
        cannot fly (attitude-law modes without an attitude law) or non-finite fields."""
        mode = cmd.mode
        if mode not in _MODES:
            return self._refuse("unknown mode")
        if mode in (MODE_GRAVITY, MODE_ATTITUDE) and self.attitude_law is None:
            return self._refuse("mode needs an attitude law (set design)")
        k = self._cmd_k
        c = self._cmd_buf[k]
        c.mode = mode
        c.rates[:] = cmd.rates
        c.rates_dot[:] = cmd.rates_dot
        c.thrust = float(cmd.thrust)
        c.thrust_rate = float(cmd.thrust_rate)
        c.g_xy[:] = cmd.g_xy
        c.g_xy_dot[:] = cmd.g_xy_dot
        c.g_xy_ddot[:] = cmd.g_xy_ddot
        c.q[:] = cmd.q
        c.ang_accel[:] = cmd.ang_accel
        c.yaw_rate = float(cmd.yaw_rate)
        c.t = float(t)
        if not self.sup.feed_command(c, t):
            return self._refuse("non-finite")
        # the supervisor holds c now; the next command fills the other buffer, so a refused one never
        # alters the held command; the rate loop takes the new one over at the next step
        self._cmd_k = 1 - k
        self._cmd_new = True
        return True

    def _refuse(self, why: str) -> bool:
        self.refused_commands += 1
        self.last_refusal = why
        return False

    def feed_attitude(self, t: float, q, gyro_corrected) -> None:
        """The AHRS attitude q_WB at ``t`` and its bias-corrected rates (learns the gyro bias)."""
        qa = np.asarray(q, dtype=float)
        if qa.shape != (4,) or not np.all(np.isfinite(qa)) or not float(qa @ qa) > 0.25:
            self.rejected += 1
            return
        self.nav.q[:] = qa
        self.have_att = True
        self._learn_bias(float(t), gyro_corrected)

    def feed_estimate(self, nav: NavState, t: float, pos_std: float | None = None) -> bool:
        """The navigation estimate at ``t`` (position std, m, largest axis, when it has one)."""
        own = self.nav
        own.r[:] = nav.r
        own.v[:] = nav.v
        if not self.have_att:
            own.q[:] = nav.q
        if not self.uses_attitude:
            self._learn_bias(float(t), nav.omega)
        own.t = float(t)
        return self.sup.feed_estimate(own, float(t), pos_std)

    def _learn_bias(self, t: float, w_corrected) -> None:
        """The estimator's bias-corrected rates: raw - corrected at the same stamp is its gyro bias."""
        raw = self._raw.get(t)
        if raw is None:
            return
        try:
            wx, wy, wz = (float(x) for x in w_corrected)
        except (TypeError, ValueError):
            return
        bx, by, bz = raw[0] - wx, raw[1] - wy, raw[2] - wz
        if abs(bx) < _BIAS_MAX and abs(by) < _BIAS_MAX and abs(bz) < _BIAS_MAX:     # (False for NaN)
            gb = self.gyro_bias
            gb[0] += _BIAS_GAIN * (bx - gb[0])
            gb[1] += _BIAS_GAIN * (by - gb[1])
            gb[2] += _BIAS_GAIN * (bz - gb[2])

    # ------------------------------------------------------------------ arming
    def arm(self, t: float | None = None) -> tuple[bool, str]:
        """Explicit arming (refused while a required input is stale): (ok, reason)."""
        t = self._t(t)
        ok = self.sup.arm(t)
        if ok:
            self.ctrl.reset(self.nav.omega, self.vehicle.thrust_min)
        return ok, self.sup.reason

    def disarm(self, t: float | None = None) -> None:
        """Always accepted: rotors stop at once."""
        self.sup.disarm(self._t(t))

    def resume_in_flight(self, t: float | None = None, thrust: float | None = None) -> None:
        """In-air restart (this loop replaces one that died while flying): start in the fallback hover from
        ``thrust`` (N, hover if unknown). ``t`` None: at the next IMU sample (its stamp and rates)."""
        self._resume_thrust = thrust if thrust is not None and math.isfinite(thrust) else None
        if t is None:
            self._resume_pending = True
            return
        self._do_resume(float(t), self.nav.omega)

    def _do_resume(self, t: float, gyro) -> None:
        thrust = self._resume_thrust
        self.sup.resume_in_flight(t, thrust)
        self.ctrl.reset(gyro, thrust if thrust is not None else self.vehicle.hover_thrust)
        self._resume_pending = False

    def _t(self, t):
        if t is not None and math.isfinite(t):
            return float(t)
        return self.t_prev if self.t_prev is not None else 0.0

    # ------------------------------------------------------------------ the step
    def step(self, imu: ImuSample) -> InnerOutput:
        """One control step on a raw IMU sample -> :class:`InnerOutput` (updated in place)."""
        out = self.out
        rej = out.rejected
        if rej:
            rej.clear()
        out.state_changed = False
        sup = self.sup
        t = imu.t
        g = imu.gyro
        a = imu.accel
        try:
            gl = g.tolist() if type(g) is np.ndarray else [float(x) for x in g]
            al = a.tolist() if type(a) is np.ndarray else [float(x) for x in a]
            t = float(t)
            ok = len(gl) == 3 and len(al) == 3 and math.isfinite(t) and all(map(math.isfinite, gl)) \
                and all(map(math.isfinite, al))
        except (TypeError, ValueError):
            ok = False
        if not ok:
            rej.append(("imu", "non-finite"))
            self.rejected += 1
            return self._held(t)
        raw = self._raw
        raw[t] = gl
        if len(raw) > _RAW_KEEP:
            raw.pop(next(iter(raw)))
        gb = self.gyro_bias
        gyro = np.array((gl[0] - gb[0], gl[1] - gb[1], gl[2] - gb[2]))
        sup.feed_imu(gyro, a, t)
        tp = self.t_prev
        if tp is not None and not t > tp:
            rej.append(("imu", "stamp not increasing"))
            self.rejected += 1
            return self._held(t)
        # dt from the stamps, clamped, and rounded to 1 us: stamp jitter in the last bits would otherwise
        # re-discretise the rate filter and L1 (exp() per axis) on every sample
        dt = _DT_FIRST if tp is None else round(min(max(t - tp, _DT_MIN), self.dt_max), 6)
        self.t_prev = t
        self.nav.omega[:] = gyro
        if self._resume_pending:
            self._do_resume(t, gyro)
        state = sup.update(t, dt)
        cmd = sup.select_command(t, dt)
        ctrl = self.ctrl
        try:
            if cmd is not None:
                if cmd is not ctrl.cmd or (self._cmd_new and cmd is sup.cmd):
                    self._cmd_new = False
                    if not ctrl.set_command(cmd):
                        rej.append(("inner_cmd", "refused by the rate loop"))
                n = sup.gate(ctrl.step(gyro, dt, q=self.nav.q).n)
            else:
                ctrl.reset(gyro, self.vehicle.thrust_min)
                n = sup.gate(_ZERO4)
        except (ArithmeticError, ValueError) as e:
            # last line of defence (the cores guard their divisions; a fault here is a defect, counted):
            # hold the last output while flying
            self.faults += 1
            self.last_fault = f"{type(e).__name__}: {e}"
            rej.append(("rate_loop", self.last_fault))
            return self._held(t)
        out.n = n
        self.last_n[:] = n
        out.state = state
        out.armed = state != DISARMED
        out.following = state == ARMED
        out.thrust = ctrl.thrust
        out.moments = ctrl.moments
        out.t = t
        if state != self._last_state:
            out.state_changed = self._last_state is not None
            self._last_state = state
            out.reason = sup.reason
        return out

    def _held(self, t) -> InnerOutput:
        """A rejected sample: hold the last command while flying (never cut the motors), else stop."""
        out = self.out
        flying = self.sup.flying
        out.n = self.last_n if flying else np.zeros(4)
        out.armed = flying
        out.state = self.sup.state
        out.following = self.sup.following
        out.thrust = self.ctrl.thrust
        out.moments = self.ctrl.moments
        out.t = t if isinstance(t, float) and math.isfinite(t) else out.t
        return out

    # ------------------------------------------------------------------ reporting
    @property
    def state(self) -> int:
        return self.sup.state

    @property
    def flying(self) -> bool:
        return self.sup.flying

    @property
    def following(self) -> bool:
        return self.sup.following

    def status(self) -> dict:
        """Diagnostics: supervisor state and reason, the rate loop's status (saturations, L1), counters."""
        d = self.ctrl.status()
        sup = self.sup
        d["rate_loop_rejected"] = int(d["rejected"])
        d.update({"state": int(sup.state), "state_name": STATE_NAMES[sup.state], "reason": sup.reason,
                  "armed": sup.state != DISARMED, "following": sup.following, "flying": sup.flying,
                  "stale_events": sup.stale_events, "inputs_unreliable": sup.unreliable,
                  "rejected": int(d["rejected"]) + self.rejected + self.refused_commands,
                  "refused_commands": self.refused_commands, "faults": self.faults, "gyro_bias": self.gyro_bias.copy(),
                  "design": self.design, "t": self.t_prev, "thrust": float(self.ctrl.thrust)})
        return d
