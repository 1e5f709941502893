"""The quadrotor simulator core: plant + wind + sensors + disturbances (thesis §4.1).

Pure Python (no ROS). World W = NED with the ground plane at z = 0 (down positive), body FRD,
q_WB scalar first, SI units.

    sim = Simulator(vehicle, params={"vision_profile": "webcam"}, seed=1)
    sim.reset(r=(0, 0, 0), yaw=0.0, landed=True)
    for _ in range(1000):
        sim.step(n_cmd)             # normalised rotor-speed commands in [0, 1] (non-finite -> ValueError)
        for m in sim.measurements:  # sensor records delivered during this step
            ...
    sim.state.r, sim.state.v, sim.state.q, sim.state.omega, sim.state.acc, sim.state.f_b, sim.state.n

Physics: :mod:`quad_sim.dynamics` (eq. 4.1, 4.4, 4.38, 4.39, ground contact); wind:
:mod:`quad_sim.wind`; sensors: :mod:`quad_sim.sensors` (Tables 8.1/8.2, §8.2). Every assumption
is a parameter of :data:`SIM_PARAMS` (flat keys, validated with ``quad_common.params.validate``).

Time stepping: ``t = k dt`` after k steps. A step holds the command and the wind (zero-order
hold), integrates with RK4, then samples the sensors that are due at the new time t (their
records carry t, or t_capture/t_delivery for the delayed vision and GPS).

Not modelled (thesis §4.1 lists them; no data in the thesis, docs/thesis.md E-29): the detailed
propeller aerodynamics, BLDC/power stage and battery (thrust is F = k_n n^p behind a first-order
lag), rotor inertia (gyroscopic and spin-up reaction torques), the WGS84 gravity/Earth rotation
(flat non-rotating Earth, constant g), sensor scale-factor nonlinearity and explicit temperature
models (a bias random walk stands in). Friction is regularised, so a landed vehicle in a steady
side wind creeps at ~v_eps * F_side / (mu N) (mm/s).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quad_common.params import ParamError, validate
from quad_common.rotations import quat_from_euler, quat_mul, quat_normalize
from quad_common.types import NavState
from quad_common.vehicle import VehicleParams

from .dynamics import DYNAMICS_PARAMS, QuadDynamics
from .parameter_mismatch import perturb_vehicle
from .random_streams import (STREAM_BARO, STREAM_GPS, STREAM_IMU, STREAM_INIT, STREAM_MAG, STREAM_VISION,
                             STREAM_WIND, make_rng)
from .sensors import SENSOR_NAMES, SENSOR_PARAMS, BaroModel, GpsModel, ImuModel, MagModel, VisionModel
from .wind import WIND_PARAMS, WindModel

__all__ = ["Simulator", "SimState", "SIM_PARAMS", "perturb_vehicle"]

SIM_PARAMS = DYNAMICS_PARAMS + WIND_PARAMS + SENSOR_PARAMS

_RATE_KEYS = (("imu_enabled", "imu_rate_hz"), ("gps_enabled", "gps_rate_hz"), ("baro_enabled", "baro_rate_hz"),
              ("mag_enabled", "mag_rate_hz"), (None, "turbulence_rate_hz"))


@dataclass(slots=True)
class SimState:
    """Truth at time t (a snapshot: arrays are copies)."""
    t: float
    r: np.ndarray        # NED position of the reference point R (m)
    v: np.ndarray        # world NED velocity of R (m/s)
    q: np.ndarray        # q_WB, scalar first
    omega: np.ndarray    # FRD body rates (rad/s)
    acc: np.ndarray      # world acceleration of R (m/s^2)
    f_b: np.ndarray      # true specific force at R, FRD (m/s^2)
    n: np.ndarray        # actual normalised rotor speeds
    on_ground: bool      # a landing-gear point touches the ground
    v_b: np.ndarray      # body FRD velocity of R (m/s)
    omega_dot: np.ndarray  # body angular acceleration (rad/s^2)


class Simulator:
    """High-fidelity quadrotor simulation (thesis §4.1) with a fixed physics step ``dt``."""

    def __init__(self, vehicle: VehicleParams, params: dict | None = None, seed: int = 0):
        cfg = validate(SIM_PARAMS, dict(params or {}))
        dt = cfg["dt"]
        for en, key in _RATE_KEYS:
            if (en is None or cfg[en]) and cfg[key] * dt > 1.0 + 1e-9:
                raise ParamError(f"parameter '{key}' = {cfg[key]} Hz exceeds the physics rate 1/dt = {1.0 / dt:g} Hz")
        prof = cfg["vision_profile"]
        if prof != "none" and cfg[prof + "_rate_hz"] * dt > 1.0 + 1e-9:
            raise ParamError(f"parameter '{prof}_rate_hz' exceeds the physics rate 1/dt = {1.0 / dt:g} Hz")
        for name in ("mass", "k_n", "tau_motor"):
            val = getattr(vehicle, name)
            if not (math.isfinite(val) and val > 0.0):
                raise ValueError(f"vehicle.{name} must be finite and > 0, got {val!r}")
        if not all(math.isfinite(x) and x > 0.0 for x in vehicle.inertia):
            raise ValueError(f"vehicle.inertia must be finite and > 0, got {vehicle.inertia!r}")
        self.cfg = cfg
        self.params = cfg
        self.vehicle = vehicle
        self.dt = float(dt)
        self.seed = int(seed)
        self._dyn = QuadDynamics(vehicle, cfg)
        self._kn_nominal = tuple(self._dyn.kn)
        lim = tuple(float(x) for x in cfg["rotor_speed_limit"])
        #: per-rotor ceiling of the normalised speed command (None: the full range [0, 1])
        self._n_limit = None if all(x >= 1.0 for x in lim) else lim
        self.measurements: list = []
        self.reset()

    # ------------------------------------------------------------------ reset
    def reset(self, r=(0.0, 0.0, 0.0), yaw: float = 0.0, landed: bool = True, v=None, omega=None, q=None,
              n=None, seed: int | None = None) -> None:
        """Restart at t = 0. Everything (mass, wind, sensor errors, dropouts) returns to the parameters.

        ``landed=True``: resting level on the ground at (r_N, r_E) (r_D ignored), rotors stopped.
        ``landed=False``: at r (must be above ground) with velocity ``v`` (world NED), rates ``omega``,
        and rotor speeds ``n`` (default: hover trim). ``q`` overrides ``yaw``. ``seed`` changes the seed.
        """
        if seed is not None:
            self.seed = int(seed)
        d = self._dyn
        d.set_mass_properties(*d.nominal_mass)
        d.diverged = 0
        self._attached = None
        d.kn = list(self._kn_nominal)
        r = _finite3(r, "r")
        if q is None:
            if not math.isfinite(yaw):
                raise ValueError("yaw must be finite")
            qv = quat_from_euler(0.0, 0.0, float(yaw))
        else:
            qv = quat_normalize(np.asarray(q, dtype=float))
        s = [0.0] * 13
        s[0], s[1], s[2] = r
        s[6:10] = [float(x) for x in qv]
        if landed:
            s[2] = d.rest_height()
            d.s = s
            d.n = [0.0] * 4 if n is None else _rotor4(n)
        else:
            d.s = s
            vw = (0.0, 0.0, 0.0) if v is None else _finite3(v, "v")
            m = d.dcm()
            s[3] = m[0] * vw[0] + m[3] * vw[1] + m[6] * vw[2]
            s[4] = m[1] * vw[0] + m[4] * vw[1] + m[7] * vw[2]
            s[5] = m[2] * vw[0] + m[5] * vw[1] + m[8] * vw[2]
            if omega is not None:
                s[10:13] = _finite3(omega, "omega")
            if d.ground_enabled and d.gear_penetration() > 0.0:
                raise ValueError(f"reset(landed=False) at r_D = {r[2]} puts the landing gear below the ground "
                                 f"(rest height is {d.rest_height():.4f} m)")
            d.n = [float(x) for x in self.hover_rotor_speeds()] if n is None else _rotor4(n)
        self._k = 0
        cfg = self.cfg
        seed = self.seed
        init_rng = make_rng(seed, STREAM_INIT)
        self.wind = WindModel(cfg, make_rng(seed, STREAM_WIND))
        self._wind_val = tuple(self.wind.update(0.0, force=True))
        t0 = 0.0
        self.imu = (ImuModel(cfg, math.radians(self.vehicle.gyro_range_dps), init_rng, make_rng(seed, STREAM_IMU),
                             t0, self.dt) if cfg["imu_enabled"] else None)
        prof = cfg["vision_profile"]
        self.vision = VisionModel(cfg, prof, make_rng(seed, STREAM_VISION), t0) if prof != "none" else None
        self.gps = GpsModel(cfg, make_rng(seed, STREAM_GPS), t0) if cfg["gps_enabled"] else None
        self.baro = BaroModel(cfg, init_rng, make_rng(seed, STREAM_BARO), t0) if cfg["baro_enabled"] else None
        self.mag = MagModel(cfg, init_rng, make_rng(seed, STREAM_MAG), t0) if cfg["mag_enabled"] else None
        self.measurements = []
        self._state = None
        d.eval_k1(self._wind_val)

    # ------------------------------------------------------------------ stepping
    @property
    def t(self) -> float:
        return self._k * self.dt

    def step(self, n_cmd) -> None:
        """Advance one dt with the commanded normalised rotor speeds (clipped to [0, 1])."""
        try:
            c0, c1, c2, c3 = n_cmd
            c0 = float(c0); c1 = float(c1); c2 = float(c2); c3 = float(c3)
        except (TypeError, ValueError) as e:
            raise ValueError(f"n_cmd must be 4 numbers, got {n_cmd!r}") from e
        if not (math.isfinite(c0) and math.isfinite(c1) and math.isfinite(c2) and math.isfinite(c3)):
            raise ValueError(f"non-finite rotor command {n_cmd!r}")
        c0 = 0.0 if c0 < 0.0 else 1.0 if c0 > 1.0 else c0
        c1 = 0.0 if c1 < 0.0 else 1.0 if c1 > 1.0 else c1
        c2 = 0.0 if c2 < 0.0 else 1.0 if c2 > 1.0 else c2
        c3 = 0.0 if c3 < 0.0 else 1.0 if c3 > 1.0 else c3
        lim = self._n_limit
        if lim is not None:
            c0 = min(c0, lim[0]); c1 = min(c1, lim[1]); c2 = min(c2, lim[2]); c3 = min(c3, lim[3])
        self.measurements = meas = []
        k = self._k + 1
        t = k * self.dt
        w_now = self._wind_val
        wv = self.wind.update(t)
        self._wind_val = w_next = (wv[0], wv[1], wv[2])
        d = self._dyn
        d.step(c0, c1, c2, c3, w_now, w_next)
        self._k = k
        self._state = None
        # ---- sensors due at t
        imu = self.imu
        vis = self.vision
        gps = self.gps
        baro = self.baro
        mag = self.mag
        if imu is not None and (imu.filtered or t >= imu.next_t - 1e-9):
            s = d.s
            kk = d.k1
            e0, e1, e2, e3 = s[6], s[7], s[8], s[9]
            u, v, w, p, q, r = s[3], s[4], s[5], s[10], s[11], s[12]
            g = d.g
            n = d.n
            smp = imu.step(t, p, q, r,
                           kk[3] + q * w - r * v - g * 2.0 * (e1 * e3 - e0 * e2),
                           kk[4] + r * u - p * w - g * 2.0 * (e2 * e3 + e0 * e1),
                           kk[5] + p * v - q * u - g * (e0 * e0 - e1 * e1 - e2 * e2 + e3 * e3),
                           kk[10], kk[11], kk[12],
                           0.25 * (n[0] * n[0] + n[1] * n[1] + n[2] * n[2] + n[3] * n[3]))
            if smp is not None:
                meas.append(smp)
        if vis is not None:
            if t >= vis.next_t - 1e-9:
                vis.due(t)
                s = d.s
                kk = d.k1
                e0, e1, e2, e3 = s[6], s[7], s[8], s[9]
                yaw = math.atan2(2.0 * (e1 * e2 + e0 * e3), e0 * e0 + e1 * e1 - e2 * e2 - e3 * e3)
                vis.capture(t, s[0], s[1], s[2], yaw, math.sqrt(kk[0] * kk[0] + kk[1] * kk[1] + kk[2] * kk[2]))
            pend = vis.pending
            while pend and pend[0].t_delivery <= t + 1e-9:
                meas.append(pend.popleft())
        if gps is not None:
            if t >= gps.next_t - 1e-9:
                gps.due(t)
                s = d.s
                kk = d.k1
                gps.capture(t, s[0], s[1], s[2], kk[0], kk[1], kk[2])
            pend = gps.pending
            while pend and pend[0].t_delivery <= t + 1e-9:
                meas.append(pend.popleft())
        if baro is not None and t >= baro.next_t - 1e-9:
            baro.due(t)
            smp = baro.sample(t, d.s[2])
            if smp is not None:
                meas.append(smp)
        if mag is not None and t >= mag.next_t - 1e-9:
            mag.due(t)
            smp = mag.sample(t, d.dcm())
            if smp is not None:
                meas.append(smp)

    def advance(self, n_cmd, duration_s: float) -> list:
        """Step with a constant command for ``duration_s``; returns all measurements delivered meanwhile.
        A non-finite or negative ``duration_s`` is a ValueError."""
        if not (math.isfinite(duration_s) and duration_s >= 0.0):
            raise ValueError(f"duration_s must be finite and >= 0, got {duration_s!r}")
        out = []
        for _ in range(int(math.floor(duration_s / self.dt + 1e-9))):
            self.step(n_cmd)
            if self.measurements:
                out.extend(self.measurements)
        return out

    # ------------------------------------------------------------------ truth
    @property
    def state(self) -> SimState:
        st = self._state
        if st is None:
            st = self._state = self._snapshot()
        return st

    def _snapshot(self) -> SimState:
        d = self._dyn
        if d.k1 is None:
            d.eval_k1(self._wind_val)
        s = d.s
        k = d.k1
        m = d.dcm()
        u, v, w, p, q, r = s[3], s[4], s[5], s[10], s[11], s[12]
        ax = k[3] + q * w - r * v
        ay = k[4] + r * u - p * w
        az = k[5] + p * v - q * u
        g = d.g
        acc = np.array((m[0] * ax + m[1] * ay + m[2] * az,
                        m[3] * ax + m[4] * ay + m[5] * az,
                        m[6] * ax + m[7] * ay + m[8] * az))
        f_b = np.array((ax - g * m[6], ay - g * m[7], az - g * m[8]))
        on_ground = d.ground_enabled and d.gear_penetration() > 0.0
        return SimState(self.t, np.array(s[0:3]), np.array(k[0:3]), np.array(s[6:10]), np.array(s[10:13]),
                        acc, f_b, np.array(d.n), bool(on_ground), np.array(s[3:6]), np.array(k[10:13]))

    def nav_state(self) -> NavState:
        """The truth as a :class:`quad_common.types.NavState` (for 'ideal sensor' runs)."""
        st = self.state
        return NavState(r=st.r.copy(), v=st.v.copy(), q=st.q.copy(), omega=st.omega.copy(), f_b=st.f_b.copy(), t=st.t)

    @property
    def wind_ned(self) -> np.ndarray:
        """Current wind velocity (NED, m/s)."""
        return np.array(self._wind_val)

    def rotor_forces(self) -> np.ndarray:
        """Actual thrust of each rotor (N)."""
        return np.array(self._dyn.rotor_forces(self._dyn.n))

    def mass_properties(self):
        """(mass kg, r_RG body m, 3x3 inertia about R) of the plant now (including an attached mass)."""
        m, r, I = self._dyn.mass_properties()
        return m, np.array(r), np.array(I)

    @property
    def diverged(self) -> int:
        """Physics steps whose integration was not finite and were held (quad_sim.dynamics.QuadDynamics.step):
        a body rate or drag far beyond any vehicle's at this dt; 0 in every physical flight."""
        return self._dyn.diverged

    def hover_rotor_speeds(self) -> np.ndarray:
        """Rotor speeds for level, unaccelerated hover of the current plant (thrust = weight, and the
        rotor moments cancel the gravity moment r_RG x m g about R). Clipped to [0, 1]; a rotor without
        thrust (``set_rotor_thrust(i, 0)``) gets 1 where it would need a force, else 0."""
        d = self._dyn
        m, (rx, ry, _), _ = d.mass_properties()
        mg = m * d.g
        B = np.array(d.mix)
        F = np.linalg.solve(B, np.array([-ry * mg, rx * mg, 0.0, mg]))
        kn = np.array(d.kn)
        F = np.clip(np.divide(F, kn, out=np.where(F > 0.0, 1.0, 0.0), where=kn > 0.0), 0.0, 1.0)
        return F ** (1.0 / d.p_exp)

    # ------------------------------------------------------------------ disturbances
    def set_dropout(self, sensor: str, duration_s: float) -> None:
        """Suppress a sensor ('imu', 'vision', 'gps', 'baro', 'mag' or 'all') from now for duration_s.

        Samples that would be captured meanwhile are lost (already captured vision/GPS samples are
        still delivered). GPS re-acquires with a new error realisation (``gps_reacquire_jump``).
        A disabled sensor is accepted silently.
        """
        if not (math.isfinite(duration_s) and duration_s >= 0.0):
            raise ValueError(f"duration_s must be finite and >= 0, got {duration_s!r}")
        names = SENSOR_NAMES if sensor == "all" else (sensor,)
        for nme in names:
            if nme not in SENSOR_NAMES:
                raise ValueError(f"unknown sensor {sensor!r} (known: {list(SENSOR_NAMES)} or 'all')")
            model = getattr(self, nme)
            if model is not None:
                model.dropout_until = self.t + float(duration_s) + 1e-9

    def set_wind(self, mean=None, turbulence_sigma=None, gust=None, gust_duration_s: float | None = None) -> None:
        """Change the mean wind (NED m/s), the turbulence intensity, or start a 1-cosine gust (NED peak m/s)."""
        self.wind.set(mean=mean, turbulence_sigma=turbulence_sigma, gust=gust, gust_duration_s=gust_duration_s,
                      t=self.t)
        self._wind_val = tuple(self.wind.value)
        self._invalidate()

    def poke(self, impulse_Ns, at_b=None) -> None:
        """Apply an instantaneous impulse (N s, world NED) at the CG, or at body point ``at_b`` (m, FRD from R)
        (the lateral 'poke' of thesis §8.1.2.2)."""
        J = _finite3(impulse_Ns, "impulse_Ns")
        d = self._dyn
        m = d.dcm()
        jb = np.array([m[0] * J[0] + m[3] * J[1] + m[6] * J[2],
                       m[1] * J[0] + m[4] * J[1] + m[7] * J[2],
                       m[2] * J[0] + m[5] * J[1] + m[8] * J[2]])
        mass, rg, I = d.mass_properties()
        if at_b is None:
            dv, dw = jb / mass, np.zeros(3)
        else:
            pb = np.array(_finite3(at_b, "at_b"))
            S = _skew(np.array(rg))
            A = np.block([[mass * np.eye(3), -mass * S], [mass * S, np.array(I)]])
            x = np.linalg.solve(A, np.concatenate([jb, np.cross(pb, jb)]))
            dv, dw = x[:3], x[3:]
        s = list(d.s)
        for i in range(3):
            s[3 + i] += float(dv[i])
            s[10 + i] += float(dw[i])
        d.s = s
        self._invalidate()

    def perturb(self, position=None, attitude=None, velocity=None, rate=None) -> None:
        """Step the true state now (an initial-condition error, or a displacement the estimators must
        catch up with): ``position`` (m, NED) added to r; ``attitude`` (roll, pitch, yaw in rad) a rotation
        of the body, q_WB <- q_WB (x) q(roll, pitch, yaw) (Z-Y-X Euler angles, thesis §4.3.4); ``velocity`` (m/s, NED)
        added to the world velocity, which the attitude error leaves unchanged; ``rate`` (rad/s, FRD)
        added to the body rates. A position error that would push a landing-gear point below the
        ground is shortened in the down direction to put the lowest point on the ground."""
        d = self._dyn
        m = d.dcm()
        s = list(d.s)
        u, v, w = s[3], s[4], s[5]
        vw = [m[0] * u + m[1] * v + m[2] * w, m[3] * u + m[4] * v + m[5] * w, m[6] * u + m[7] * v + m[8] * w]
        if velocity is not None:
            dv = _finite3(velocity, "velocity")
            vw = [vw[i] + dv[i] for i in range(3)]
        if attitude is not None:
            ph, th, ps = _finite3(attitude, "attitude")
            q = quat_normalize(quat_mul(np.array(s[6:10]), quat_from_euler(ph, th, ps)))
            s[6:10] = [float(x) for x in q]
        if position is not None:
            dr = _finite3(position, "position")
            s[0] += dr[0]; s[1] += dr[1]; s[2] += dr[2]
        if rate is not None:
            dw = _finite3(rate, "rate")
            s[10] += dw[0]; s[11] += dw[1]; s[12] += dw[2]
        d.s = s
        m = d.dcm()
        s[3] = m[0] * vw[0] + m[3] * vw[1] + m[6] * vw[2]
        s[4] = m[1] * vw[0] + m[4] * vw[1] + m[7] * vw[2]
        s[5] = m[2] * vw[0] + m[5] * vw[1] + m[8] * vw[2]
        if d.ground_enabled:
            pen = d.gear_penetration()
            if pen > 0.0:
                s[2] -= pen
        self._invalidate()

    def attach_mass(self, mass_kg: float = 0.18, rotor: int = 1, below_m: float = 0.0) -> None:
        """Attach a point mass under rotor ``rotor`` (1..4) at the arm tip, ``below_m`` below the rotor plane
        (thesis §7.3: 180 g at the arm tip under a motor). Changes mass, CG and inertia about R.
        A second call replaces the first mass."""
        if not (math.isfinite(mass_kg) and mass_kg > 0.0):
            raise ValueError(f"mass_kg must be > 0, got {mass_kg!r}")
        if rotor not in (1, 2, 3, 4):
            raise ValueError(f"rotor must be 1..4, got {rotor!r}")
        if not math.isfinite(below_m):
            raise ValueError("below_m must be finite")
        d = self._dyn
        m0, r0, I0 = d.nominal_mass
        p = np.array(self.vehicle.rotor_positions[rotor - 1], dtype=float)
        p[2] += float(below_m)
        ma = float(mass_kg)
        m = m0 + ma
        rg = (m0 * np.array(r0) + ma * p) / m
        I = np.array(I0) + ma * (float(p @ p) * np.eye(3) - np.outer(p, p))
        d.set_mass_properties(m, rg, I)
        self._attached = (ma, rotor, float(below_m))
        self._invalidate()

    def set_rotor_thrust(self, rotor: int, fraction: float) -> None:
        """Rotor ``rotor`` (1..4) gives ``fraction`` (0..1) of its nominal thrust from now (a damaged
        propeller or a weak motor; 0 = rotor lost). Undone by :meth:`reset`."""
        if rotor not in (1, 2, 3, 4):
            raise ValueError(f"rotor must be 1..4, got {rotor!r}")
        if not (math.isfinite(fraction) and 0.0 <= fraction <= 1.0):
            raise ValueError(f"fraction must be in [0, 1], got {fraction!r}")
        self._dyn.kn[rotor - 1] = self._kn_nominal[rotor - 1] * float(fraction)
        self._invalidate()

    def position(self) -> tuple:
        """True NED position of R now (m), without building a :class:`SimState` (cheap, for loops)."""
        s = self._dyn.s
        return s[0], s[1], s[2]

    def release_mass(self) -> None:
        """Cut the attached mass off (back to the nominal mass properties)."""
        self._dyn.set_mass_properties(*self._dyn.nominal_mass)
        self._attached = None
        self._invalidate()

    @property
    def attached_mass(self):
        """(mass_kg, rotor, below_m) of the attached mass, or None."""
        return self._attached

    def _invalidate(self) -> None:
        self._dyn.eval_k1(self._wind_val)
        self._state = None


def _finite3(x, name: str) -> tuple:
    try:
        a, b, c = (float(y) for y in x)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name} must be a 3-vector, got {x!r}") from e
    if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)):
        raise ValueError(f"{name} must be finite, got {x!r}")
    return a, b, c


def _rotor4(n) -> list:
    try:
        v = [float(x) for x in n]
    except TypeError as e:
        raise ValueError(f"n must be 4 numbers, got {n!r}") from e
    if len(v) != 4 or not all(math.isfinite(x) for x in v):
        raise ValueError(f"n must be 4 finite numbers, got {n!r}")
    return [min(1.0, max(0.0, x)) for x in v]


def _skew(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
