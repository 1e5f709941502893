"""What every position design shares (thesis ch. 6): the base class :class:`PositionDesign`, the input
conditioning, the limits and the command packing, written once.

* :class:`PositionDesign` - parameters (its ``PARAMS``), vehicle, b2 gains, limits, accelerometer
  conditioning, heading controller and the owned :class:`InnerCommand`; ``reset``, ``step``,
  ``update``, ``status``. ``step`` checks and flattens the inputs (a non-finite or degenerate input is
  refused, counted in ``rejected``, and the previous command is returned with a zero thrust rate),
  computes ``M_WB``, ``M_BW``, ``g_z`` and the conditioned specific force, and calls the design's
  :meth:`PositionDesign.law` with a :class:`DesignInputs`. A design file holds only ``law`` (and its
  own state in ``setup`` / ``reset_law``).
* :class:`AccelConditioner` - §8.1.2.2 accelerometer conditioning: 2nd-order low pass (60 rad/s by default,
  the thesis's 20 rad/s selectable; zeta 0.7), ``|f_x|, |f_y| <= 7 m/s^2``, optional scaling (thesis option:
  50 %); ``f_z`` from the filtered accelerometer (``measured``), the thrust model ``-T/m`` (``model``), or the
  model through a first-order motor lag plus the low-passed model error (``complementary``, default: the
  choice that keeps the vertical loop's margins, quad_control.margins); with ``drag_compensation`` the
  vehicle's linear body drag ``f_D = -(D/m) M_BW v`` (eq. 4.50 with linear drag) is added back unfiltered
  and only the residual is filtered.
* :func:`limit_accel` - the nonlinear limit of §6.3.2.3: f2^-1 (6.112), ``T`` clipped on body z,
  ``|g_xy| <= g sin(tilt_max)``, back with f2 (6.113).
* :class:`LimitSet` - speed, tilt, thrust, rate and thrust-rate limits.
* command packing: :meth:`PositionDesign.pack_rates`, ``pack_ang_accel``, ``pack_gravity``,
  ``pack_attitude`` (the four inner-loop modes of ``quad_common.types``).
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.filters import SecondOrderLowPass
from quad_common.finite_check import rows_finite
from quad_common.imu_lever_arm import IMU_LEVER_ARM_PARAMS, ImuLeverArm
from quad_common.params import ParamSpec, validate
from quad_common.rotations import G0, dcm_from_quat
from quad_common.types import MODE_ANG_ACCEL, MODE_ATTITUDE, MODE_GRAVITY, MODE_RATES, InnerCommand, NavState, \
    RefState
from quad_common.vehicle import VehicleParams
from quad_reference.flatness import accel_to_thrust_gravity_f, thrust_gravity_to_accel_f

from ..gains import BANDWIDTH_MIN, B2Gains, design_b2
from ..heading import HeadingController

#: parameters every design shares (same names, defaults and ranges for every design, so one YAML block
#: configures any of them)
COMMON_PARAMS = [
    ParamSpec("rate_limit_dps", 300.0, "limit on p_d, q_d (deg/s); well below the 400 deg/s gyro range", 10.0, 1000.0),
    ParamSpec("thrust_rate_limit", 200.0, "limit on T_dot_d (N/s)", 1.0, 1e4),
    ParamSpec("speed_limit", 10.0, "limit on |v_d| (m/s), thesis 10-15 m/s", 0.1, 50.0),
    ParamSpec("tilt_max_deg", 65.0, "limit on the commanded tilt: |g_xy,d| <= g sin(tilt_max)", 5.0, 89.0),
    ParamSpec("thrust_min", 0.0, "T_min (N); 0 = vehicle's", 0.0, 100.0),
    ParamSpec("thrust_max", 0.0, "T_max (N); 0 = vehicle's", 0.0, 800.0),
    ParamSpec("accel_feedback", True, "use the accelerometer in the acceleration feedback (else model only, f_xy = 0)"),
    ParamSpec("accel_lpf_omega", 60.0, "accelerometer 2nd-order low-pass natural frequency (rad/s), §8.1.2.2 (the "
              "thesis's 20 rad/s leaves the vertical loop of the automatic gains below 45 deg of phase margin with "
              "fz_source = measured; quad_control.margins)", 1.0, 1000.0),
    ParamSpec("accel_lpf_zeta", 0.7, "accelerometer low-pass damping", 0.1, 2.0),
    ParamSpec("accel_xy_limit", 7.0, "saturation of the f_x, f_y feedback (m/s^2), §8.1.2.2", 0.0, 50.0),
    ParamSpec("accel_xy_scale", 1.0, "scaling of the f_x, f_y feedback (thesis option: 0.5)", 0.0, 1.0),
    ParamSpec("fz_source", "complementary", "f_z in the acceleration feedback: filtered accelerometer (measured, "
              "§8.1.2.2), -T/m of the thrust model (model), or the model through the motor lag plus the low-passed "
              "model error (complementary: the low-pass lag leaves the thrust channel, which keeps the vertical "
              "loop's phase margin)", choices=("measured", "model", "complementary")),
] + IMU_LEVER_ARM_PARAMS

#: unexplained upward specific force (m/s^2) taken as the ground carrying the vehicle: the IMU offset fit
#: pauses (the landing gear's reaction correlates with the rotation); half the weight, as
#: quad_control.disturbance_rate's default contact threshold
GROUND_SUPPORT = 5.0

_DT_QUANTUM = 1e-4     # the low pass re-discretises when dt changes: a jittering dt is quantised to 0.1 ms


def spec_subset(names) -> list:
    """The shared specs with the given names (in that order)."""
    by = {s.name: s for s in COMMON_PARAMS}
    return [by[n] for n in names]


def pos_omega_spec(axis: str, what: str) -> ParamSpec:
    return ParamSpec(f"omega_{axis}", 0.0, f"{what} position error-dynamics bandwidth {axis} (rad/s); "
                     f"0 = the b2 gains' pos_omega_{axis} (same bandwidth for every design)", 0.0, 20.0)




def design_bandwidth(value: float, gains, axis: int, name: str) -> float:
    """A design's error-dynamics bandwidth: ``value``, or the b2 one for 0; a positive value below
    :data:`BANDWIDTH_MIN` is refused (ValueError naming the parameter): its pole-placement gains underflow
    and the cascade ratios would divide by zero."""
    w = value or b2_bandwidth(gains, axis)
    if not w >= BANDWIDTH_MIN:
        raise ValueError(f"{name} = {value!r} rad/s is below the smallest usable bandwidth {BANDWIDTH_MIN} rad/s")
    return w


def b2_bandwidth(gains, axis: int) -> float:
    """The b2 position bandwidth ``w`` of an axis: ``K0 = w^3`` for every pole set of gains.pole_placement."""
    return float(gains.K0[axis]) ** (1.0 / 3.0)


class LimitSet:
    """Speed, tilt, thrust, rate and thrust-rate limits from a validated parameter dict (§6.3.2.3)."""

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
    """Accelerometer conditioning of §8.1.2.2 (see the module doc); ``fd`` is the drag specific force
    ``f_D`` (B) of the last step (zeros without drag compensation)."""

    def __init__(self, p: dict, vehicle: VehicleParams):
        self.enabled = p["accel_feedback"]
        self.xy_limit = p["accel_xy_limit"]
        self.xy_scale = p["accel_xy_scale"]
        self.fz_model = p["fz_source"] == "model"
        self.fz_comp = p["fz_source"] == "complementary"
        self.lpf = SecondOrderLowPass(p["accel_lpf_omega"], p["accel_lpf_zeta"], 3)
        self.mass = float(vehicle.mass)
        self.tau_motor = float(vehicle.tau_motor)
        self.hover_thrust = float(vehicle.hover_thrust)
        dl = [float(x) / self.mass for x in vehicle.drag_linear]
        self.drag = tuple(dl) if p.get("drag_compensation", False) and any(dl) else None   # D/m (1/s) per body axis
        self.fd = (0.0, 0.0, 0.0)
        self.f = (0.0, 0.0, -G0)
        self.t_act = self.hover_thrust       # first-order motor-lag model of the thrust (complementary)
        self._lag_dt = -1.0
        self._lag_a = 0.0
        self._f0 = None                      # reset value, shifted by -f_D at the first step (drag)
        self._buf = np.zeros(3)

    def reset(self, f_b=None, thrust: float | None = None) -> None:
        f0 = np.array([0.0, 0.0, -G0]) if f_b is None else np.array(f_b, dtype=float)
        if not (f0.shape == (3,) and np.all(np.isfinite(f0))):
            f0 = np.array([0.0, 0.0, -G0])
        self.f = tuple(f0.tolist())
        self.t_act = self.hover_thrust if thrust is None else float(thrust)
        if self.fz_comp:
            f0[2] += self.t_act / self.mass
        self.lpf.reset(f0)
        self._f0 = f0 if self.drag is not None else None   # the drag residual needs v: first step

    def step(self, f_b, thrust_model: float, dt: float, v_b=None):
        """Conditioned (f_x, f_y, f_z) (B) from the measured specific force ``f_b`` (B array) for this step;
        ``thrust_model``: the design's thrust (N); ``v_b``: the body velocity (:func:`body_from_world`) for the
        drag model."""
        m = self.mass
        drag = self.drag
        if drag is not None and v_b is not None:
            fd0 = -drag[0] * v_b[0]
            fd1 = -drag[1] * v_b[1]
            fd2 = -drag[2] * v_b[2]
            if self._f0 is not None:
                f0 = self._f0
                self.lpf.reset((f0[0] - fd0, f0[1] - fd1, f0[2] - fd2))
                self._f0 = None
        else:
            fd0 = fd1 = fd2 = 0.0
        self.fd = (fd0, fd1, fd2)
        # first-order motor-lag model of the thrust (complementary f_z; b2's disturbance-rate estimate)
        if dt != self._lag_dt:
            self._lag_dt = dt
            self._lag_a = 1.0 - math.exp(-dt / self.tau_motor)
        self.t_act += self._lag_a * (thrust_model - self.t_act)
        if not self.enabled:
            out = (fd0, fd1, -thrust_model / m + fd2)
        else:
            if self.fz_comp or drag is not None:
                u = self._buf
                u[0] = f_b[0] - fd0; u[1] = f_b[1] - fd1; u[2] = f_b[2] - fd2
                if self.fz_comp:
                    u[2] += self.t_act / m
            else:
                u = f_b
            ff = self.lpf.step(u, max(_DT_QUANTUM, round(dt / _DT_QUANTUM) * _DT_QUANTUM)).tolist()
            lim = self.xy_limit
            fx = lim if ff[0] > lim else -lim if ff[0] < -lim else ff[0]
            fy = lim if ff[1] > lim else -lim if ff[1] < -lim else ff[1]
            if self.fz_comp:
                fz = -self.t_act / m + fd2 + ff[2]
            elif self.fz_model:
                fz = -thrust_model / m + fd2
            else:
                fz = fd2 + ff[2]
            out = (fd0 + fx * self.xy_scale, fd1 + fy * self.xy_scale, fz)
        self.f = out
        return out


def body_from_world(mwb, x, y, z) -> tuple:
    """``M_BW v = M_WB^T v`` of a world vector with ``mwb`` = M_WB flat row-major."""
    w0, w1, w2, w3, w4, w5, w6, w7, w8 = mwb
    return (w0 * x + w3 * y + w6 * z, w1 * x + w4 * y + w7 * z, w2 * x + w5 * y + w8 * z)


def accel_world(mwb, fx, fy, fz, g=G0):
    """a = M_WB f_B + g_W (4.50) with ``mwb`` = M_WB flat row-major."""
    w0, w1, w2, w3, w4, w5, w6, w7, w8 = mwb
    return (w0 * fx + w1 * fy + w2 * fz, w3 * fx + w4 * fy + w5 * fz, w6 * fx + w7 * fy + w8 * fz + g)


def limit_accel(ad, mbw, mwb, fx, fy, g_z, mass, lim: LimitSet):
    """Nonlinear limit of the desired acceleration (§6.3.2.3): returns (a_d, g_xd, g_yd, T_d, saturated).

    Thrust is clipped on body z only and the tilt through ``|g_xy|`` (never a proportional scaling of a_d,
    which would reduce thrust and attitude together)."""
    gxd, gyd, t_d = accel_to_thrust_gravity_f(ad[0], ad[1], ad[2], mbw, fx, fy, g_z, mass)
    sat = False
    if t_d < lim.t_min:
        t_d = lim.t_min; sat = True
    elif t_d > lim.t_max:
        t_d = lim.t_max; sat = True
    gn = math.sqrt(gxd * gxd + gyd * gyd)
    if gn > lim.gxy:
        k = lim.gxy / gn          # gn > gxy > 0: no division by zero
        gxd *= k; gyd *= k; sat = True
    if sat:
        ad = thrust_gravity_to_accel_f(gxd, gyd, t_d, fx, fy, g_z, mwb, mass)
    return ad, gxd, gyd, t_d, sat


def read_inputs(nav: NavState, ref: RefState):
    """Flatten nav/ref to Python floats; returns None if anything is non-finite or q is degenerate."""
    try:
        vals = (nav.r.tolist(), nav.v.tolist(), nav.q.tolist(), nav.omega.tolist(), nav.f_b.tolist(),
                ref.r.tolist(), ref.v.tolist(), ref.a.tolist(), ref.j.tolist(), ref.s.tolist())
    except AttributeError:
        vals = tuple([float(x) for x in a] for a in (nav.r, nav.v, nav.q, nav.omega, nav.f_b,
                                                       ref.r, ref.v, ref.a, ref.j, ref.s))
    yaw = (float(ref.yaw), float(ref.yaw_rate), float(ref.yaw_acc))
    for a in vals:
        if len(a) != (4 if a is vals[2] else 3):
            return None
    if not rows_finite(vals + (yaw,)):
        return None
    q = vals[2]
    if not (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]) > 0.25:
        return None
    return vals + (yaw,)


def transpose9(m):
    w0, w1, w2, w3, w4, w5, w6, w7, w8 = m
    return (w0, w3, w6, w1, w4, w7, w2, w5, w8)


def reset_args(f_b=None, thrust=None):
    """Accept ``reset(f_b, thrust)`` or ``reset(nav, thrust)``."""
    if f_b is not None and hasattr(f_b, "f_b"):
        f_b = f_b.f_b
    return f_b, thrust


class DesignInputs:
    """One step's checked inputs (Python floats): estimate ``r, v, q, w`` (body rates), reference
    ``rr, vr, ar, jr, sr``, heading reference ``yaw_r, yaw_rate_r, yaw_acc_r``, the rotation ``mwb`` /
    ``mbw`` (flat row-major), ``g_z = g (M_WB)_33``, the conditioned specific force ``f = (f_x, f_y, f_z)``
    (None for a design without acceleration feedback) and ``a`` = M_WB f + g_W (4.50)."""

    __slots__ = ("r", "v", "q", "w", "rr", "vr", "ar", "jr", "sr", "yaw_r", "yaw_rate_r", "yaw_acc_r", "mwb",
                 "mbw", "g_z", "f", "a", "ref", "nav", "f_meas")


class PositionDesign:
    """Base of every position design (see the module doc).

    Subclasses set ``NAME``, ``MODE`` (the inner-loop command mode), ``PARAMS`` (COMMON_PARAMS + their own),
    ``USES_ACCEL`` (acceleration feedback through :class:`AccelConditioner`), implement
    ``law(x: DesignInputs, dt) -> InnerCommand`` and keep their thrust model in ``self.thrust`` (N).
    """

    NAME = ""
    MODE = MODE_RATES
    PARAMS: list = COMMON_PARAMS
    USES_ACCEL = True

    def __init__(self, vehicle: VehicleParams, params: dict | None = None, gains: B2Gains | None = None,
                 heading: HeadingController | None = None, heading_params: dict | None = None):
        p = self.params = validate(self.PARAMS, params or {}, allow_unknown=True)
        self.vehicle = vehicle
        self.mass = float(vehicle.mass)
        g = self.gains = gains if gains is not None else design_b2({}, vehicle.tau_motor)
        self.lim = LimitSet(p, vehicle)
        self.acc = AccelConditioner(p, vehicle)
        # the accelerometer moved to the centre of gravity (quad_common.imu_lever_arm): both the acceleration
        # feedback and b2's disturbance-rate estimate read the corrected sample
        self.lever = ImuLeverArm(p) if self.USES_ACCEL else None
        self._f_cg = np.zeros(3)
        self._f_obs = np.zeros(3)
        self._lever_u = [0.0] * 6
        self.heading = heading if heading is not None else HeadingController(
            heading_params, k_p=g.yaw_kp, k_i=g.yaw_ki, k_psi=g.heading_k_psi)
        self.thrust = self.lim.clamp_t(vehicle.hover_thrust)
        self.cmd = InnerCommand(mode=self.MODE, thrust=self.thrust)
        self.rejected = 0
        self.yaw_freeze = False   # set by the caller when the allocation saturates yaw (heading anti-windup)
        self._x = DesignInputs()
        self._initialised = False
        self.setup(p)

    # ------------------------------------------------------------------ design hooks
    def setup(self, p: dict) -> None:
        """Design-specific gains and state from the validated parameters."""

    def reset_law(self) -> None:
        """Design-specific reset (after the thrust model, filter and heading were reset)."""

    def law(self, x: DesignInputs, dt: float) -> InnerCommand:  # pragma: no cover - interface
        raise NotImplementedError

    def law_status(self) -> dict:
        return {}

    # ------------------------------------------------------------------ common interface
    def reset(self, f_b=None, thrust: float | None = None) -> None:
        """Thrust model at ``thrust`` (clamped; None: the thrust the accelerometer measures, ``-m f_z`` of ``f_b``,
        which is the hover thrust at rest and the current one after an in-air restart; hover without ``f_b``),
        accelerometer filter at ``f_b``, heading."""
        f_b, thrust = reset_args(f_b, thrust)
        if thrust is None and f_b is not None:
            try:
                fz = float(f_b[2])
            except (TypeError, ValueError, IndexError):
                fz = math.nan
            thrust = -self.mass * fz if math.isfinite(fz) else None
        t = self.vehicle.hover_thrust if thrust is None or not math.isfinite(thrust) else float(thrust)
        self.thrust = self.lim.clamp_t(t)
        self.cmd.thrust = self.thrust
        self.acc.reset(f_b, self.thrust)
        if self.lever is not None:
            self.lever.restart()        # a vehicle property: the fit is kept over arming and in-air restarts
        self.heading.reset()
        self.reset_law()
        self._initialised = True

    def update(self, ref: RefState, nav: NavState, dt: float) -> InnerCommand:
        return self.step(nav, ref, dt)

    def step(self, nav: NavState, ref: RefState, dt: float) -> InnerCommand:
        """One step -> the (in-place updated) inner command. A non-finite or degenerate input (or
        ``dt <= 0``) is refused (``rejected``) and the previous command is returned with a zero thrust rate."""
        vals = read_inputs(nav, ref)
        if vals is None or not (dt > 0.0 and math.isfinite(dt)):
            self.rejected += 1
            self.cmd.thrust_rate = 0.0
            return self.cmd
        if not self._initialised:
            self.reset(nav.f_b)
        x = self._x
        r, v, q, w, fb, x.rr, x.vr, x.ar, x.jr, x.sr, (x.yaw_r, x.yaw_rate_r, x.yaw_acc_r) = vals
        x.r, x.v, x.q, x.w = r, v, q, w
        mwb = x.mwb = tuple(dcm_from_quat(q).ravel().tolist())
        x.mbw = transpose9(mwb)
        x.g_z = G0 * mwb[8]
        x.ref, x.nav = ref, nav
        if self.USES_ACCEL:
            # the accelerometer's sample: f_b, or f_imu where f_b is the observer's acceleration (position_loop)
            f_imu = getattr(nav, "f_imu", None)
            meas = fb if f_imu is None else f_imu
            lever = self.lever
            f_cg = self._f_cg
            # the body velocity, once per step: the drag model's and the IMU offset fit's
            v_b = body_from_world(mwb, v[0], v[1], v[2]) if (lever.learning or self.acc.drag is not None) else None
            if lever.active:
                fz = float(meas[2])
                # the fit's nuisances (forces at G that change with the manoeuvre, hence with the angular
                # acceleration): the drag, along the body velocity, on each axis; the motor-lag thrust on z
                u = self._lever_u
                if v_b is not None:
                    u[0], u[1], u[2] = v_b
                u[5] = self.acc.t_act / self.mass
                f_cg[0], f_cg[1], f_cg[2] = lever.step(meas, w, nav.t,
                                                       learn=fz + self.thrust / self.mass > -GROUND_SUPPORT, u=u)
                f_src = f_cg
                if f_imu is not None:
                    # the observer's acceleration is of the estimate's point and follows the accelerometer's at
                    # high frequency: the same rotational terms come off it (fb: checked finite by read_inputs)
                    c0, c1, c2 = lever.correction
                    f_src = self._f_obs
                    f_src[0] = fb[0] - c0; f_src[1] = fb[1] - c1; f_src[2] = fb[2] - c2
            else:
                # no estimate and no configured offset: nothing to remove (no per-sample work on the hot path)
                f_cg[0], f_cg[1], f_cg[2] = meas[0], meas[1], meas[2]
                f_src = f_cg if f_imu is None else (nav.f_b if type(nav.f_b) is np.ndarray else np.asarray(fb))
            x.f_meas = f_cg
            f = x.f = self.acc.step(f_src, self.thrust, dt, v_b)
            x.a = accel_world(mwb, f[0], f[1], f[2])
        else:
            x.f = x.a = x.f_meas = None
        cmd = self.law(x, dt)
        cmd.t = float(nav.t)
        return cmd

    def status(self) -> dict:
        d = {"thrust": self.thrust, "rejected": self.rejected, "design": self.NAME}
        if self.lever is not None:
            d.update(self.lever.status())
        d.update(self.law_status())
        return d

    # ------------------------------------------------------------------ command packing
    def pack_rates(self, p_d: float, q_d: float, r_d: float, pdot: float, qdot: float, rdot: float, thrust: float,
                   thrust_rate: float) -> InnerCommand:
        """MODE_RATES: body rates + feed-forward + thrust + thrust rate (design b2)."""
        cmd = self.cmd
        cmd.mode = MODE_RATES
        r = cmd.rates
        r[0] = p_d; r[1] = q_d; r[2] = r_d
        rd = cmd.rates_dot
        rd[0] = pdot; rd[1] = qdot; rd[2] = rdot
        cmd.thrust = thrust
        cmd.thrust_rate = thrust_rate
        return cmd

    def pack_ang_accel(self, acc, rates, thrust: float, thrust_rate: float) -> InnerCommand:
        """MODE_ANG_ACCEL: angular acceleration + (reported) rates + thrust (designs a, g1, g2, h)."""
        cmd = self.cmd
        cmd.mode = MODE_ANG_ACCEL
        a = cmd.ang_accel
        a[0] = acc[0]; a[1] = acc[1]; a[2] = acc[2]
        r = cmd.rates
        r[0] = rates[0]; r[1] = rates[1]; r[2] = rates[2]
        cmd.rates_dot[:] = 0.0
        cmd.thrust = thrust
        cmd.thrust_rate = thrust_rate
        return cmd

    def pack_gravity(self, g_x: float, g_y: float, thrust: float, r_d: float, r_dot_ff: float) -> InnerCommand:
        """MODE_GRAVITY: gravity-vector components + thrust + yaw rate (design b1g)."""
        cmd = self.cmd
        cmd.mode = MODE_GRAVITY
        cmd.g_xy[0] = g_x; cmd.g_xy[1] = g_y
        cmd.g_xy_dot[:] = 0.0
        cmd.g_xy_ddot[:] = 0.0
        cmd.thrust = thrust
        cmd.thrust_rate = 0.0
        cmd.yaw_rate = r_d
        cmd.rates[:] = 0.0
        cmd.rates[2] = r_d
        cmd.rates_dot[:] = 0.0
        cmd.rates_dot[2] = r_dot_ff
        return cmd

    def pack_attitude(self, q_d, thrust: float, yaw_rate: float) -> InnerCommand:
        """MODE_ATTITUDE: attitude quaternion + thrust + yaw rate (design b1e)."""
        cmd = self.cmd
        cmd.mode = MODE_ATTITUDE
        cmd.q[:] = q_d
        cmd.thrust = thrust
        cmd.thrust_rate = 0.0
        cmd.yaw_rate = yaw_rate
        cmd.rates[:] = 0.0
        cmd.rates_dot[:] = 0.0
        return cmd
