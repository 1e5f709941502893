"""Property-based robustness of the simulator cores (quad_sim: simulator, dynamics, sensors, wind, lockstep,
loop_monitor, parameter_mismatch): no exception and no NaN for any finite input and any parameter set the
parameter layer accepts.

Hypothesis draws vehicles that ``VehicleParams.from_dict`` accepts (mass, inertia, rotor constants and drag
over their whole ranges, log-scaled; CG offsets; both layouts; perturb_vehicle copies), simulator blocks
from the :data:`quad_sim.simulator.SIM_PARAMS` ranges (physics step 1e-5 .. 0.01 s), seeds, and scripts of
held rotor commands (inside [0, 1], outside it up to +-1e300, the hover trim, non-finite and malformed ones)
interleaved with every runtime hook of :class:`quad_sim.simulator.Simulator` (dropouts, mean wind, gusts,
turbulence, attached and released masses, rotor thrust loss, pokes, state perturbations, ``advance`` over
0 .. 1000 steps, reset landed or airborne), each hook also with arguments it documents as invalid. The
scheduler, the wind model, the sensor models and the loop monitor have their own event sequences.

A block a constructor refuses (``ParamError`` / ``ValueError`` with a message: a sensor rate above the
physics rate, ground contact too stiff for the step) is not an accepted set and is skipped; most draws are
fitted into those two constraints first. After construction: the plant state finite with a unit quaternion
and rotor speeds inside [0, max(rotor_speed_limit, speed at reset)], every sensor record finite and
well-formed (IMU inside its saturation, vision heading wrapped, barometer a real pressure), a non-finite or
malformed rotor command a ``ValueError`` that leaves the plant untouched, an invalid hook argument a
``ValueError`` naming it.

Where the fixed-step RK4 may leave its stability region (:class:`Region`: fast rotation, stiff drag,
contact modes) a script ends (counted in OUTSIDE): there the simulator holds and counts a step that
overflows or passes the body rate or speed it integrates (test_divergence_is_held_and_counted,
test_divergence_is_held_before_anything_overflows), and the known defect there is an explicit
``xfail(strict=True)`` example (``test_defect_*``). Inside it no step may diverge. The last test checks
that most examples took a step (the shares are printed with ``-s``).

No shrinking phase: a failure reports the example as drawn; the example counts bound the run time.
"""
from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, assume, given, settings
from hypothesis import strategies as st
from hypothesis.errors import StopTest

from quad_common.params import ParamError, validate
from quad_common.types import BaroSample, GpsSample, ImuSample, MagSample, VisionSample
from quad_common.vehicle import VehicleParams, inertia_about_cg, mixing_matrix
from quad_sim.lockstep import LOCKSTEP_PARAMS, LockstepScheduler, SimSink
from quad_sim.loop_monitor import LoopMonitor
from quad_sim.parameter_mismatch import perturb_vehicle
from quad_sim.random_streams import make_rng
from quad_sim.sensors import SENSOR_NAMES, SENSOR_PARAMS, BaroModel, GpsModel, ImuModel, MagModel, VisionModel
from quad_sim.simulator import SIM_PARAMS, Simulator
from quad_sim.wind import WIND_PARAMS, WindModel, turbulence_series

PHASES = (Phase.explicit, Phase.reuse, Phase.generate)
SETTINGS = settings(max_examples=200, deadline=None, phases=PHASES,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
FAST_SETTINGS = settings(max_examples=60, deadline=None, phases=PHASES,
                         suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])

#: per test: examples drawn, examples that took at least one step in the stepping loop, steps taken
REACHED: Counter = Counter()
DRAWN: Counter = Counter()
STEPS: Counter = Counter()
#: whether the running example of test_simulator_scripts_stay_finite has stepped
EXAMPLE: set = set()

SIM_SPECS = {s.name: s for s in SIM_PARAMS}
_RATE_NAMES = ("imu_rate_hz", "gps_rate_hz", "baro_rate_hz", "mag_rate_hz", "turbulence_rate_hz",
               "vicon_rate_hz", "webcam_rate_hz")
#: the RK4 stability margin the simulator demands of the contact modes (dynamics._check_contact_stability)
CONTACT_LAM_DT = 2.5


# ---------------------------------------------------------------------------------------------- strategies
def _often(draw, k: int) -> bool:
    """True but in about one draw of k (False on a middle integer: hypothesis favours the ends of a range)."""
    return draw(st.integers(0, k - 1)) != k // 2


def _logs(lo: float, hi: float, inner: int = 1):
    """Values in [lo, hi], log-uniform, each end in about one draw of ``inner + 2``."""
    logs = st.floats(math.log10(lo), math.log10(hi)).map(lambda e: min(hi, max(lo, 10.0 ** e)))
    return st.integers(0, inner + 1).flatmap(
        lambda k: logs if k < inner else st.just(float(lo) if k == inner else float(hi)))


def _log(draw, lo: float, hi: float, inner: int = 1) -> float:
    return draw(_logs(lo, hi, inner))


@st.composite
def vehicles(draw):
    """Vehicles the parameter layer accepts (VehicleParams.from_dict): every field over its range, the
    scale parameters log-uniform (the inertias at their ends in one draw of four, the drag coefficients 0 or
    log-uniform), thrust_min = 0 often, a CG offset in one draw of two. Seven draws in eight
    give principal inertias a body can have (each at most the sum of the other two), the eighth three
    independent ones (which the layer accepts). Nine offsets in ten lie along one body axis and take the
    drawn inertia as the one about the CG (about R the other two axes gain m r^2); the tenth is any offset
    with the drawn inertia about R, which the layer refuses where it leaves the inertia about the CG
    indefinite (test_cg_offset_beyond_the_inertia_is_refused)."""
    t_max = _log(draw, 0.1, 800.0)
    k_n = _log(draw, max(0.01, t_max / 4.0), 200.0)
    t_min = draw(st.one_of(st.just(0.0), st.floats(0.0, min(100.0, 0.9 * t_max))))
    mass = _log(draw, 0.05, 20.0)
    if _often(draw, 8):
        ix, iy = _log(draw, 1e-6, 5.0, 6), _log(draw, 1e-6, 5.0, 6)
        inertia = [ix, iy, min(10.0, max(1e-6, abs(ix - iy), (ix + iy) * draw(st.floats(0.0, 1.0))))]
    else:
        inertia = [_log(draw, 1e-6, 10.0, 6) for _ in range(3)]
    cg = [0.0, 0.0, 0.0]
    if draw(st.booleans()):
        if _often(draw, 10):
            # along one body axis k, the drawn inertia taken as the one about the CG: about R the other two
            # axes gain m r^2 (the offset shortened to keep them in range)
            k = draw(st.integers(0, 2))
            r = draw(st.floats(-0.5, 0.5))
            gain = mass * r * r
            room = 10.0 - max(inertia[j] for j in range(3) if j != k)
            if gain > room:
                r *= math.sqrt(max(0.0, room) / gain)
            cg[k] = r
            inertia = [i if j == k else min(10.0, i + mass * r * r) for j, i in enumerate(inertia)]
        else:
            cg = [draw(st.floats(-0.5, 0.5)) for _ in range(3)]
    vals = {"mass": mass, "thrust_max": t_max, "k_n": k_n, "thrust_min": t_min,
            "tau_motor": _log(draw, 0.001, 0.5),
            "inertia": inertia,
            "cg_offset": cg,
            "arm_length": _log(draw, 0.02, 2.0),
            "rotor_layout": draw(st.sampled_from(("plus", "x"))),
            "rotor_exponent": draw(st.one_of(st.just(1.0), st.just(2.0), st.floats(1.0, 2.0))),
            "k_m": _log(draw, 1e-4, 0.5),
            "drag_linear": [draw(st.one_of(st.just(0.0), _logs(1e-4, 10.0))) for _ in range(3)],
            "drag_quadratic": [draw(st.one_of(st.just(0.0), _logs(1e-5, 10.0))) for _ in range(3)],
            "gyro_range_dps": draw(st.floats(10.0, 5000.0))}
    try:
        return VehicleParams.from_dict(vals, prefix="")
    except ValueError:
        assume(False)


def _value(draw, spec):
    k = spec.kind
    if k is bool:
        return draw(st.booleans())
    if k is str:
        return draw(st.sampled_from(spec.choices)) if spec.choices else spec.default
    lo, hi = float(spec.lo), float(spec.hi)
    if k is int:
        return draw(st.integers(int(math.ceil(lo)), int(math.floor(min(hi, lo + 1e4)))))
    if k is list:
        return [draw(st.floats(lo, hi)) for _ in spec.default]
    if lo > 0.0 and hi / lo >= 100.0:
        return _log(draw, lo, hi)
    return draw(st.one_of(st.just(lo), st.just(hi), st.floats(lo, hi)))


@st.composite
def param_sets(draw, specs, max_size=10):
    """Some parameters of ``specs`` set to values inside their ranges (the rest default)."""
    specs = [s for s in specs if not s.read_only]
    chosen = draw(st.lists(st.sampled_from(specs), max_size=min(max_size, len(specs)), unique_by=lambda s: s.name))
    return {s.name: _value(draw, s) for s in chosen}


def _checked_contact_lambda(vp: VehicleParams, c: dict) -> float:
    """The contact eigenvalue bound dynamics.QuadDynamics._check_contact_stability computes for ``c``."""
    w, z = c["ground_omega_n"], max(c["ground_zeta"], c["ground_zeta_rebound"])
    zf = z + math.sqrt(z * z + 1.0)
    r2 = c["gear_radius"] ** 2
    rot = max(1.0, math.sqrt(vp.mass * r2 / (2.0 * min(vp.inertia[0], vp.inertia[1]))))
    fr = c["ground_mu"] * c["gravity"] / c["ground_v_eps"] * max(1.0, vp.mass * r2 / vp.inertia[2])
    return max(w * zf * rot, fr)


def _fit(draw, vals: dict, vp: VehicleParams) -> dict:
    """The drawn block moved into the two constraints the simulator checks at construction, each value at a
    drawn fraction of its bound (inside its range): the ground contact modes within RK4's stability margin
    at dt (a lower contact frequency, damping, friction, gear radius and height, a larger friction
    regularisation, at last a shorter step), and every sensor and turbulence rate at most 1/dt. Three draws
    in four first fit the contact into :func:`contact_lambda` (with the modes of a tilted vehicle and the
    rotational damping, which the simulator's check leaves out:
    test_defect_contact_check_misses_rotational_modes), every draw then into the simulator's check. Drawn
    independently of dt and the vehicle, most blocks break a constraint and are refused."""
    c = {s.name: s.default for s in SIM_PARAMS}
    c.update(vals)
    out = dict(vals)
    if c["ground_enabled"]:
        ev = np.linalg.eigvalsh(inertia_about_cg(vp.mass, vp.cg_offset, vp.inertia))
        i_min = ev[0] if ev[0] > 0.0 else min(vp.inertia)
        r_cg = float(np.linalg.norm(vp.cg_offset))
        bounds = [lambda: _checked_contact_lambda(vp, c)]
        if _often(draw, 4):
            bounds.insert(0, lambda: contact_lambda(vp, c, vp.mass, i_min, r_cg))
        for lam in bounds:
            for k, shrink in (("ground_omega_n", True), ("ground_zeta_rebound", True), ("ground_zeta", True),
                              ("ground_mu", True), ("gear_height", True), ("gear_radius", True),
                              ("ground_v_eps", False), ("dt", True)):
                if lam() * c["dt"] <= CONTACT_LAM_DT:
                    break
                f = draw(st.floats(0.1, 0.95)) * CONTACT_LAM_DT / (lam() * c["dt"])
                v = c[k] * f if shrink else c[k] / f
                out[k] = c[k] = max(SIM_SPECS[k].lo, min(SIM_SPECS[k].hi, v))
    dt = c["dt"]
    for k in _RATE_NAMES:
        if c[k] * dt > 1.0:
            out[k] = c[k] = max(SIM_SPECS[k].lo, min(SIM_SPECS[k].hi, draw(st.floats(0.05, 1.0)) / dt))
    return out


def _build(fn):
    """Construct a core; a refused parameter set (a clear ParamError / ValueError) is not an accepted set."""
    try:
        return fn()
    except (ParamError, ValueError) as e:
        assert str(e), "a refusal must carry a message"
        assume(False)


@st.composite
def sims(draw):
    """(simulator, vehicle, parameter block) for an accepted vehicle and block. One plant in five is the
    vehicle through perturb_vehicle (mass x 0.5 .. 2, each inertia by at least the mass factor, so an inertia
    about the CG stays positive, k_n, k_m, the rotor exponent 0.5 .. 3)."""
    vp = draw(vehicles())
    if not _often(draw, 5):
        fm = draw(st.floats(0.5, 2.0))
        vp = perturb_vehicle(vp, mass=fm, inertia=[fm * draw(st.floats(1.0, 2.0)) for _ in range(3)],
                             k_n=draw(st.floats(0.5, 1.5)), k_m=draw(st.floats(0.5, 2.0)),
                             p=draw(st.one_of(st.none(), st.floats(0.5, 3.0))))
    vals = draw(param_sets(SIM_PARAMS))
    if draw(st.integers(0, 1)) == 0:
        vals["dt"] = draw(st.sampled_from((1e-5, 1e-4, 0.001, 0.005, 0.01)))
    if _often(draw, 8):                      # 7 draws in 8 fitted into the construction constraints
        vals = _fit(draw, vals, vp)
    sim = _build(lambda: Simulator(vp, vals, seed=draw(st.integers(0, 2**32 - 1))))
    return sim, vp, vals


# ---------------------------------------------------------------------------------------------- stable region
#: RK4's stability region holds the left half-disc of this radius (|lambda dt| <= 2.62 at 120 deg, 2.79 on
#: the negative real axis, 2.83 on the imaginary one): a plant mode beyond it grows every step
RK4_RADIUS = 2.5


class Region:
    """Where the simulator's fixed-step RK4 may leave its stability region. Inside it no step may diverge;
    outside, a step that overflows or passes the body rate RK4 integrates is held and counted
    (test_divergence_is_held_and_counted, test_divergence_is_held_before_anything_overflows). The plant may
    leave it through

    * ``rk4``: a mode with |lambda| dt beyond RK4_RADIUS within the coming steps: the body-frame
      velocity's omega x v term and the rotational modes (|omega| times the gyroscopic ratio of the
      principal inertias about the CG), with the body drag as the real part ((D_lin + 2 D_quad |v_air|)
      times the mobility 1/m + |r_cg|^2 / I of R, where it acts), |omega| and |v_air| raised by what the
      rotor thrusts (between their speeds and the command), gravity and the CG offset can add over those
      steps;
    * ``contact``: a landing-gear point within reach of the ground while a contact mode is beyond
      RK4_RADIUS: the vertical, translational and rotational spring, damper and friction modes, the
      rotational ones with the lever arm of a tilted gear point (sqrt(gear_radius^2 + gear_height^2)) and the
      damping of the rotation itself (c arm^2 / I), for the current mass properties (the simulator's own
      check leaves the tilted ones out: test_defect_contact_check_misses_rotational_modes).

    Built per mass properties and thrust fractions; :meth:`left` is checked before every step."""

    def __init__(self, sim: Simulator, vp: VehicleParams, fractions=(1.0, 1.0, 1.0, 1.0)):
        c = sim.cfg
        m, r, inertia = sim.mass_properties()
        i_cg = inertia_about_cg(m, r, inertia)
        ev = np.linalg.eigvalsh(0.5 * (i_cg + i_cg.T))
        assert ev[0] > 0.0, f"an accepted plant whose inertia about the CG is not positive definite: {ev}"
        self.gyro = max(1.0, max(abs(ev[(i + 1) % 3] - ev[(i + 2) % 3]) / ev[i] for i in range(3)))
        # what the coming steps can add to the speed and the rates: the rotor thrusts on their way to the
        # command (all thrust along one axis, the moments about the weakest axis), gravity, the CG offset
        vp = sim.vehicle
        self.kn = np.array([vp.k_n * g * f for g, f in zip(c["rotor_gain"], fractions)])
        self.p, self.tau = vp.rotor_exponent, vp.tau_motor
        self.mix = mixing_matrix(vp)
        self.mix[2, :] *= c["rotor_moment_gain"]
        self.m, self.i_min, self.g = m, ev[0], c["gravity"]
        self.r = float(np.linalg.norm(r))
        self.mgr = m * c["gravity"] * self.r
        # the body drag acts at R: per unit force it accelerates R by 1/m along it and, through the CG offset,
        # turns the body about the CG by |r|^2 / I (the mobility of R)
        drag = c["drag_enabled"]
        mobility = 1.0 / m + self.r * self.r / ev[0]
        self.d_lin = max(vp.drag_linear) * mobility if drag else 0.0
        self.d_quad = 2.0 * max(vp.drag_quadratic) * mobility if drag else 0.0
        self.reach = math.hypot(c["gear_radius"], c["gear_height"])
        self.contact = c["ground_enabled"] and sim.dt * contact_lambda(vp, c, m, ev[0], self.r) > RK4_RADIUS

    def left(self, sim: Simulator, steps: int = 1, cmd=None) -> str | None:
        """Why the plant may leave the region within ``steps`` steps of ``cmd`` (None: any command), or may
        reach the ground then while a contact mode is outside it; None inside."""
        s = sim.state
        h = sim.dt * steps
        if cmd is None:         # any command: each rotor anywhere in [0, 1]
            f = float(self.kn.sum())
            moment = float(np.abs(self.mix[:3]).sum(axis=1) @ [1.0, 1.0, 1.0]) * float(self.kn.max())
        else:                   # the rotor lag towards the held command, sampled over the steps
            c = np.clip(np.asarray(cmd, dtype=float), 0.0, 1.0)
            e = np.exp(-np.array([0.0, 0.25, 0.5, 0.75, 1.0, 1e9]) * h / self.tau)[:, None]
            forces = self.kn * (c + (s.n - c) * e) ** self.p
            f = float(forces.sum(axis=1).max())
            moment = float(np.linalg.norm(forces @ self.mix[:3].T, axis=1).max())
        moment += self.mgr + self.r * f
        lam_r = (float(np.linalg.norm(s.omega)) + moment / self.i_min * h) * self.gyro
        speed = float(np.linalg.norm(s.v - sim.wind_ned)) + (f / self.m + self.g) * h
        lam_d = self.d_lin + self.d_quad * speed
        if sim.dt * math.hypot(lam_r, lam_d) > RK4_RADIUS:
            return "rk4"
        if self.contact and s.r[2] + self.reach + 2.0 * float(np.abs(s.v_b).sum()) * h + 1e-3 > 0.0:
            return "contact"
        return None


def contact_lambda(vp: VehicleParams, c: dict, m: float, i_min: float, r_cg: float = 0.0) -> float:
    """A bound on the fastest ground-contact mode (1/s) of four points, stiffness m0 w^2 / 4 and damping
    2 zeta m0 w / 4 each (m0 the nominal mass), friction mu N / v_eps at the static load, for a plant of mass
    m, smallest principal inertia about the CG i_min and CG offset r_cg, the lever arm that of a tilted gear
    point about the CG."""
    m0, w = vp.mass, c["ground_omega_n"]
    zeta = max(c["ground_zeta"], c["ground_zeta_rebound"])
    arm2 = (math.hypot(c["gear_radius"], c["gear_height"]) + r_cg) ** 2
    k4, c4 = m0 * w * w, 2.0 * zeta * m0 * w
    fric = c["ground_mu"] * m * c["gravity"] / c["ground_v_eps"]
    return max(math.sqrt(k4 / m) + c4 / m, math.sqrt(k4 * arm2 / i_min) + c4 * arm2 / i_min,
               fric / m, fric * arm2 / i_min)


#: examples that stopped where the plant may leave the Region, per reason
OUTSIDE: Counter = Counter()


# ---------------------------------------------------------------------------------------------- checks
def _finite(*xs) -> bool:
    return all(bool(np.all(np.isfinite(np.asarray(x, dtype=float)))) for x in xs)


def check_state(sim: Simulator, n_hi) -> None:
    """The plant state finite, the quaternion a unit one, the rotor speeds inside [0, n_hi], the hover speeds
    in [0, 1]."""
    s = sim.state
    for f in ("r", "v", "q", "omega", "acc", "f_b", "n", "v_b", "omega_dot"):
        a = getattr(s, f)
        assert a.dtype == float and _finite(a), (f, a, s)
    assert math.isfinite(s.t) and s.t == pytest.approx(sim.t)
    assert abs(float(np.linalg.norm(s.q)) - 1.0) < 1e-9, s.q
    assert np.all(s.n >= 0.0) and np.all(s.n <= np.asarray(n_hi) + 1e-12), (s.n, n_hi)
    hover = sim.hover_rotor_speeds()
    assert _finite(sim.wind_ned, sim.rotor_forces(), hover) and np.all((hover >= 0.0) & (hover <= 1.0)), hover
    assert np.all(sim.rotor_forces() >= 0.0)
    m, rg, inertia = sim.mass_properties()
    assert m > 0.0 and _finite(m, rg, inertia)
    assert all(map(math.isfinite, sim.position()))
    nav = sim.nav_state()
    assert _finite(nav.r, nav.v, nav.q, nav.omega, nav.f_b)


def check_measurements(records, sim: Simulator, late: bool = False) -> None:
    """Every record finite and well-formed, stamped at the simulator time (``late``: at most at it)."""
    t = sim.t

    def now(ts):
        return ts <= t + 1e-9 if late else abs(ts - t) <= 1e-9

    for m in records:
        k = type(m)
        if k is ImuSample:
            assert now(m.t), (m.t, t)
            assert _finite(m.gyro, m.accel), m
            imu = sim.imu
            assert np.all(np.abs(m.gyro) <= imu.g_range + imu.g_q + 1e-9), (m.gyro, imu.g_range)
            assert np.all(np.abs(m.accel) <= imu.a_range + imu.a_q + 1e-9), (m.accel, imu.a_range)
        elif k is VisionSample:
            assert m.t_delivery <= t + 1e-9 and m.t_capture <= m.t_delivery + 1e-12
            assert _finite(m.r, m.yaw, m.t_capture, m.t_delivery) and abs(m.yaw) <= math.pi + 1e-12, m
        elif k is GpsSample:
            assert m.t_delivery <= t + 1e-9 and m.t_capture <= m.t_delivery + 1e-12
            assert _finite(m.lat_deg, m.lon_deg, m.alt_m, m.v_ned, m.h_acc_m, m.v_acc_m), m
            assert m.h_acc_m >= 0.0 and m.v_acc_m >= 0.0
        elif k is BaroSample:
            assert now(m.t), (m.t, t)
            assert isinstance(m.pressure_pa, float) and math.isfinite(m.pressure_pa), m
        elif k is MagSample:
            assert now(m.t), (m.t, t)
            assert _finite(m.field_b), m
        else:
            raise AssertionError(f"unknown record {m!r}")


def _rejects(fn, match: str) -> None:
    """An invalid argument is a ValueError whose message names it."""
    with pytest.raises(ValueError, match=match):
        fn()


def _frozen(sim):
    s = sim.state
    return (sim.t, s.r.copy(), s.v.copy(), s.q.copy(), s.omega.copy(), s.n.copy(), list(sim.measurements))


def _same(a, b) -> bool:
    return a[0] == b[0] and all(np.array_equal(x, y) for x, y in zip(a[1:6], b[1:6])) and a[6] == b[6]


# ---------------------------------------------------------------------------------------------- script
finite_big = st.floats(-1e300, 1e300, allow_nan=False, allow_infinity=False)
NONFINITE = (math.nan, math.inf, -math.inf)


@st.composite
def commands(draw, hover):
    """A rotor command: inside [0, 1], outside it (up to +-1e300), the hover trim scaled, or mixed."""
    kind = draw(st.sampled_from(("unit", "unit", "outside", "hover", "corner", "mixed")))
    if kind == "unit":
        return [draw(st.floats(0.0, 1.0)) for _ in range(4)]
    if kind == "outside":
        return [draw(finite_big) for _ in range(4)]
    if kind == "hover":
        return list(np.asarray(hover) * draw(st.floats(0.0, 2.0)))
    if kind == "corner":
        return [draw(st.sampled_from((0.0, 1.0))) for _ in range(4)]
    return [draw(st.one_of(st.floats(0.0, 1.0), finite_big, st.sampled_from((0.0, 1.0, -0.0))))
            for _ in range(4)]


def _vec(draw, lo, hi):
    return tuple(draw(st.floats(lo, hi)) for _ in range(3))


def _opt(draw, make):
    """None, or (drawn only then) ``make()``."""
    return make() if draw(st.booleans()) else None


def _hook(draw, sim: Simulator, vp: VehicleParams, fractions: list) -> None:
    """One runtime hook with arguments its docstring accepts, or one it documents as invalid; ``fractions``:
    the rotors' thrust fractions, kept up to date."""
    h = draw(st.sampled_from(("dropout", "wind", "gust", "turbulence", "attach", "release", "thrust",
                              "poke", "perturb", "reset", "invalid")))
    if h == "dropout":
        sim.set_dropout(draw(st.sampled_from(SENSOR_NAMES + ("all",))),
                        draw(st.one_of(st.just(0.0), st.floats(0.0, 2.0), st.just(1e6))))
    elif h == "wind":
        sim.set_wind(mean=_vec(draw, -40.0, 40.0))
    elif h == "gust":
        sim.set_wind(gust=_vec(draw, -40.0, 40.0),
                     gust_duration_s=draw(st.one_of(st.none(), st.floats(1e-6, 60.0))))
    elif h == "turbulence":
        sim.set_wind(turbulence_sigma=_vec(draw, 0.0, 10.0))
    elif h == "attach":
        sim.attach_mass(mass_kg=vp.mass * _log(draw, 1e-3, 2.0), rotor=draw(st.integers(1, 4)),
                        below_m=draw(st.floats(-0.5, 0.5)))
    elif h == "release":
        sim.release_mass()
    elif h == "thrust":
        rotor, fraction = draw(st.integers(1, 4)), draw(st.one_of(st.just(0.0), st.just(1.0), st.floats(0.0, 1.0)))
        sim.set_rotor_thrust(rotor, fraction)
        fractions[rotor - 1] = fraction
    elif h == "poke":
        m = vp.mass
        sim.poke(tuple(m * x for x in _vec(draw, -5.0, 5.0)),
                 at_b=_opt(draw, lambda: tuple(vp.arm_length * x for x in _vec(draw, -1.0, 1.0))))
    elif h == "perturb":
        sim.perturb(position=_opt(draw, lambda: _vec(draw, -5.0, 5.0)),
                    attitude=_opt(draw, lambda: _vec(draw, -math.pi, math.pi)),
                    velocity=_opt(draw, lambda: _vec(draw, -5.0, 5.0)),
                    rate=_opt(draw, lambda: _vec(draw, -5.0, 5.0)))
    elif h == "reset":
        _reset(draw, sim)
        fractions[:] = [1.0] * 4
    else:
        _invalid(draw, sim)


def _reset(draw, sim: Simulator) -> None:
    seed = draw(st.one_of(st.none(), st.integers(0, 2**32 - 1)))
    xy = (draw(st.floats(-1e3, 1e3)), draw(st.floats(-1e3, 1e3)))
    if draw(st.booleans()):
        sim.reset(r=xy + (draw(st.floats(-1e3, 1e3)),), yaw=draw(st.floats(-10.0, 10.0)), landed=True,
                  n=_opt(draw, lambda: [draw(finite_big) for _ in range(4)]), seed=seed)
        return
    q = None
    if draw(st.booleans()):
        q = [draw(st.floats(-1.0, 1.0)) for _ in range(4)]
        if math.sqrt(sum(x * x for x in q)) <= 1e-3:
            q = [1.0, 0.0, 0.0, 0.0]
    kw = dict(r=xy + (-draw(st.floats(0.0, 500.0)),), yaw=draw(st.floats(-10.0, 10.0)), landed=False,
              v=_opt(draw, lambda: _vec(draw, -20.0, 20.0)), omega=_opt(draw, lambda: _vec(draw, -10.0, 10.0)), q=q,
              n=_opt(draw, lambda: [draw(st.floats(-1.0, 2.0)) for _ in range(4)]), seed=seed)
    try:
        sim.reset(**kw)
    except ValueError as e:                 # documented: an airborne start with the gear below the ground
        assert "below the ground" in str(e)
        sim.reset(r=kw["r"], landed=True)


def _invalid(draw, sim: Simulator) -> None:
    nan = draw(st.sampled_from(NONFINITE))
    case = draw(st.integers(0, 13))
    before = _frozen(sim)
    if case == 0:
        _rejects(lambda: sim.set_dropout("lidar", 1.0), "unknown sensor")
    elif case == 1:
        _rejects(lambda: sim.set_dropout("imu", draw(st.sampled_from((-1e-9, -1.0, nan)))), "duration_s")
    elif case == 2:
        _rejects(lambda: sim.set_wind(mean=(nan, 0.0, 0.0)), "mean")
    elif case == 3:
        _rejects(lambda: sim.set_wind(turbulence_sigma=(0.0, -draw(st.floats(1e-9, 10.0)), 0.0)), "turbulence_sigma")
    elif case == 4:
        _rejects(lambda: sim.set_wind(gust=(1.0, 0.0, 0.0), gust_duration_s=draw(st.sampled_from((0.0, -1.0, nan)))),
                 "gust_duration_s")
    elif case == 5:
        _rejects(lambda: sim.attach_mass(mass_kg=draw(st.sampled_from((0.0, -1.0, nan)))), "mass_kg")
    elif case == 6:
        _rejects(lambda: sim.attach_mass(rotor=draw(st.sampled_from((0, 5, -1)))), "rotor")
    elif case == 7:
        _rejects(lambda: sim.set_rotor_thrust(1, draw(st.sampled_from((-0.1, 1.5, nan)))), "fraction")
    elif case == 8:
        _rejects(lambda: sim.set_rotor_thrust(draw(st.sampled_from((0, 5))), 0.5), "rotor")
    elif case == 9:
        _rejects(lambda: sim.poke((0.0, nan, 0.0)), "impulse_Ns")
    elif case == 10:
        _rejects(lambda: sim.perturb(rate=(0.0, 0.0, nan)), "rate")
    elif case == 11:
        _rejects(lambda: sim.reset(yaw=nan), "yaw")
    elif case == 12:
        _rejects(lambda: sim.reset(q=(0.0, 0.0, 0.0, 0.0)), "quaternion")
    elif sim.cfg["ground_enabled"]:
        _rejects(lambda: sim.reset(r=(0.0, 0.0, 1.0), landed=False), "below the ground")
    if case not in (2, 4):      # set_wind keeps what it validated before the refused argument
        assert _same(before, _frozen(sim))


def _check_bad_command(draw, sim: Simulator) -> None:
    """A non-finite or malformed command: ValueError, the plant not advanced, the last records kept."""
    before = _frozen(sim)
    if draw(st.booleans()):
        cmd = [draw(st.floats(0.0, 1.0)) for _ in range(4)]
        cmd[draw(st.integers(0, 3))] = draw(st.sampled_from(NONFINITE))
        _rejects(lambda: sim.step(cmd), "non-finite rotor command")
    else:
        cmd = draw(st.sampled_from(([0.5] * 3, [0.5] * 5, None, "abcd", [0.5, 0.5, "x", 0.5], 0.5)))
        _rejects(lambda: sim.step(cmd), "n_cmd must be 4 numbers")
    assert _same(before, _frozen(sim))


def _n_ceiling(sim: Simulator):
    """Rotor speeds stay below max(rotor_speed_limit, the speed at reset / after a hook)."""
    return np.maximum(np.asarray(sim.cfg["rotor_speed_limit"]), sim.state.n)


def _counted(name: str, mark: str, body, draw) -> None:
    """Run one example's ``body(draw)``; an example hypothesis discards (it ran out of data) is not an
    example: it leaves the DRAWN / REACHED counts of ``name`` as they were (``mark`` in EXAMPLE: it reached
    the loop)."""
    try:
        body(draw)
    except StopTest:
        DRAWN[name] -= 1
        REACHED[name] -= mark in EXAMPLE
        raise


# ---------------------------------------------------------------------------------------------- simulator
@SETTINGS
@given(data=st.data())
def test_simulator_scripts_stay_finite(data):
    """Random vehicle, parameter block and seed, started as drawn or reset landed / airborne; a script of
    1-50 steps near the hover trim, then 1-12 segments, each a held command over 1-400 steps (or ``advance``
    over 0 .. 1000 steps), before each
    segment maybe a runtime hook (valid, or invalid and refused) or a non-finite / malformed command
    (refused, plant untouched). After every step the records are finite and well-formed, after every
    segment and hook the plant state is finite, |q| = 1, the rotor speeds in range, and no step has diverged
    (Simulator.diverged). The script ends where the plant may leave the Region."""
    _counted("simulator", "stepped", _simulator_script, data.draw)


def _simulator_script(draw) -> None:
    DRAWN["simulator"] += 1
    EXAMPLE.clear()
    sim, vp, _ = draw(sims())
    if draw(st.booleans()):
        _reset(draw, sim)
    region = Region(sim, vp)
    if region.contact and sim.state.r[2] > -50.0:
        # a contact mode of this block is outside the Region: start well above the ground
        sim.reset(r=(0.0, 0.0, -draw(st.floats(50.0, 500.0))), landed=False)
    n_hi = _n_ceiling(sim)
    check_state(sim, n_hi)
    fractions = [1.0] * 4
    # a short hover first: a vehicle whose draws put a differential command outside the Region at once
    # still steps
    if not _steps(sim, region, list(sim.hover_rotor_speeds() * draw(st.floats(0.9, 1.1))), draw(st.integers(1, 50))):
        return
    check_state(sim, n_hi)
    for _ in range(draw(st.integers(1, 12))):
        ev = draw(st.sampled_from(("none", "none", "hook", "hook", "bad")))
        if ev == "hook":
            _hook(draw, sim, vp, fractions)
            n_hi = np.maximum(n_hi, _n_ceiling(sim))
            check_state(sim, n_hi)
            region = Region(sim, vp, fractions)
        elif ev == "bad":
            _check_bad_command(draw, sim)
        cmd = draw(commands(np.nan_to_num(sim.hover_rotor_speeds(), nan=0.0)))
        if not _often(draw, 6):
            if not _advance(sim, region, cmd, draw(st.sampled_from((51.0, 0.0, 0.5, 1.0, 1.5, 2.0, 1000.0)))):
                return
        elif not _steps(sim, region, cmd, draw(st.sampled_from((200, 1, 2, 10, 50, 400)))):
            return
        check_state(sim, n_hi)


def _steps(sim, region, cmd, n: int) -> bool:
    """``n`` steps of ``cmd``, the records of each checked; False (the script ends) where the plant may leave
    the Region."""
    for _ in range(n):
        if not _step(sim, region, cmd, 1, lambda: _step_and_check(sim, cmd)):
            return False
    return True


def _step_and_check(sim, cmd) -> None:
    sim.step(cmd)
    check_measurements(sim.measurements, sim)


def _step(sim, region, cmd, n: int, run) -> bool:
    """``run`` (``n`` steps of ``cmd``) from inside the Region, where no step may diverge; False (counted in
    OUTSIDE) where the plant may leave the Region within those steps."""
    why = region.left(sim, max(1, n), cmd)
    if why is not None:
        OUTSIDE[why] += 1
        return False
    d0 = sim.diverged
    run()
    _stepped(n)
    assert sim.diverged == d0, f"{sim.diverged - d0} steps diverged inside the region RK4 integrates stably"
    return True


def _stepped(n: int = 1) -> None:
    """Count ``n`` steps of the current example (and the example, at its first step)."""
    if n:
        if not EXAMPLE:
            EXAMPLE.add("stepped")
            REACHED["simulator"] += 1
        STEPS["simulator"] += n


def _advance(sim, region, cmd, periods: float) -> bool:
    """``advance`` over ``periods`` physics steps (0, 0.5, 1, 1.5, 2, 51 or 1000) in calls of at most 2 steps,
    each from inside the Region: the step count floor(duration / dt) and the records it returns."""
    left = periods
    while True:
        chunk = min(left, 2.0)
        n = math.floor(chunk + 1e-9)
        k0 = round(sim.t / sim.dt)

        def run():
            recs = sim.advance(cmd, chunk * sim.dt)
            assert round(sim.t / sim.dt) - k0 == n
            check_measurements(recs, sim, late=True)

        if not _step(sim, region, cmd, n, run):
            return False
        left -= chunk
        if left < 1.0:
            return True


def test_simulator_physics_step_limits():
    """The physics step is a parameter: 0, negative, non-finite or above 0.01 s is a ParamError naming it, a
    sensor rate above 1/dt one naming the rate. The smallest and the largest accepted step (with the contact
    softened to be accepted at 0.01 s) run landed and in hover with finite state and records."""
    for bad in (0.0, -0.001, 0.0101, math.nan, math.inf):
        with pytest.raises(ParamError, match="'dt'"):
            Simulator(VehicleParams(), {"dt": bad})
    with pytest.raises(ParamError, match="'imu_rate_hz'"):
        Simulator(VehicleParams(), {"dt": 0.01})
    soft = {"ground_omega_n": 10.0, "ground_zeta": 0.5, "ground_zeta_rebound": 0.5, "ground_mu": 0.02,
            "ground_v_eps": 0.05}      # inside contact_lambda's bound at 0.01 s
    for dt, extra in ((1e-5, {}), (0.01, soft)):
        sim = Simulator(VehicleParams(), dict(extra, dt=dt, imu_rate_hz=min(1000.0, 1.0 / dt), vicon_rate_hz=100.0,
                                              gps_enabled=True))
        for landed in (True, False):
            sim.reset(r=(0.0, 0.0, -1.0), landed=landed)
            for _ in range(300):
                sim.step([0.0] * 4 if landed else sim.hover_rotor_speeds())
                check_measurements(sim.measurements, sim)
            check_state(sim, np.ones(4))
            assert sim.t == pytest.approx(300 * dt)


# ---------------------------------------------------------------------------------------------- lockstep
class _Sink(SimSink):
    """Checks what the scheduler hands out: finite times, well-formed records, a finite truth."""

    def __init__(self, sim):
        self.sim = sim
        self.n = Counter()

    def clock(self, t):
        assert math.isfinite(t) and t == pytest.approx(self.sim.t)
        self.n["clock"] += 1

    def sample(self, rec):
        check_measurements([rec], self.sim, late=True)
        self.n["sample"] += 1

    def truth(self, t, state):
        assert math.isfinite(t) and _finite(state.r, state.v, state.q)
        self.n["truth"] += 1

    def truth_estimate(self, imu, state):
        self.n["est"] += 1

    def warn(self, text):
        assert isinstance(text, str) and text


@FAST_SETTINGS
@given(data=st.data())
def test_lockstep_scheduler_event_sequences(data):
    """The scheduler over a simulator (the default vehicle with mass, inertia and thrust scaled by 0.5 .. 2,
    a random step, landed or in the air), any LOCKSTEP_PARAMS block and an injected wall clock, driven by
    commands (near hover or anywhere in [0, 1], armed or not, stamps behind, at or ahead of the last IMU
    sample), chain stamps and ticks (the wall clock still, or up to 0.6 s on): never raises, sim time never
    goes back, the plant and its records stay finite, no step diverges (the example ends where the plant
    may leave the Region). A non-finite
    command (its caller's to check, LockstepScheduler.command) is the plant's ValueError when it steps,
    which leaves the plant untouched."""
    _counted("lockstep", "lockstep", _lockstep_events, data.draw)


def _lockstep_events(draw) -> None:
    DRAWN["lockstep"] += 1
    EXAMPLE.discard("lockstep")
    vp = perturb_vehicle(VehicleParams(), mass=draw(st.floats(0.5, 2.0)),
                         inertia=[draw(st.floats(0.5, 2.0)) for _ in range(3)], k_n=draw(st.floats(0.5, 2.0)))
    dt = draw(st.sampled_from((1e-4, 0.001, 0.002, 0.005)))
    imu_hz = min(1000.0, draw(st.sampled_from((0.1, 0.25, 0.5, 1.0))) / dt)
    sim = _build(lambda: Simulator(vp, _fit(draw, {"dt": dt, "imu_rate_hz": imu_hz}, vp),
                                   seed=draw(st.integers(0, 100))))
    params = draw(param_sets(LOCKSTEP_PARAMS))
    if draw(st.booleans()):
        params["clock_mode"] = "lockstep"
    region = Region(sim, vp)
    if region.contact or not draw(st.integers(0, 2)):
        sim.reset(r=(0.0, 0.0, -200.0), landed=False)
    clock = [0.0]
    sink = _Sink(sim)
    sched = LockstepScheduler(sim, params, sink, wall=lambda: clock[0])
    t_prev = sim.t
    hover = sim.hover_rotor_speeds()
    for _ in range(draw(st.integers(5, 40))):
        if sim.t > 0.0 and "lockstep" not in EXAMPLE:
            EXAMPLE.add("lockstep")
            REACHED["lockstep"] += 1
        ev = draw(st.sampled_from(("tick", "cmd", "tick", "cmd", "inner", "odom", "bad")))
        clock[0] += draw(st.sampled_from((0.001, 0.0, 1e-4, 0.01, 0.6)))
        stamp = sched.last_imu_t + draw(st.sampled_from((0.0, 0.0, -0.01, 0.001, -1.0)))
        cmd = list(sched.n_cmd)
        if ev == "cmd":
            cmd = ([draw(st.floats(0.0, 1.0)) for _ in range(4)] if not _often(draw, 4) else
                   [min(1.0, h * draw(st.floats(0.9, 1.1))) for h in hover])
        why = region.left(sim, 200, cmd)       # an event takes at most 200 steps (a tick in real time)
        if why is not None:
            OUTSIDE["lockstep"] += 1
            return
        d0 = sim.diverged
        if ev == "cmd":
            sched.command(cmd, draw(st.booleans()), stamp)
        elif ev == "tick":
            sched.tick()
        elif ev == "inner":
            sched.inner_stamp(stamp)
        elif ev == "odom":
            sched.estimate_stamp(stamp)
        else:
            held = list(sched.n_cmd)
            bad = [0.5, 0.5, 0.5, 0.5]
            bad[draw(st.integers(0, 3))] = draw(st.sampled_from(NONFINITE))
            before = _frozen(sim)
            try:
                sched.command(bad, True, stamp)
                sched.tick()
            except ValueError as e:
                assert "non-finite rotor command" in str(e)
            assert _same(before, _frozen(sim))
            sched.command(held, True, stamp)        # the caller's check would have kept the held command
        assert sim.diverged == d0, "a step diverged inside the region RK4 integrates stably"
        assert sim.t >= t_prev
        t_prev = sim.t
        check_state(sim, np.maximum(1.0, sim.state.n))
        assert isinstance(sched.ready(), bool)
        st_ = sched.status()
        assert st_["stale_events"] >= 0 and st_["lockstep_timeouts"] >= 0 and math.isfinite(st_["sim_time"])


# ---------------------------------------------------------------------------------------------- wind
@FAST_SETTINGS
@given(data=st.data())
def test_wind_model_finite_and_gust_bounded(data):
    """WindModel with any WIND_PARAMS block and seed, updated at non-decreasing times (repeats, jumps of up
    to 1e4 s) with changes of mean, intensity and gusts in between: the wind always finite and the gust
    part never above its peak; turbulence_series finite and of the requested shape."""
    draw = data.draw
    DRAWN["wind"] += 1
    cfg = validate(WIND_PARAMS, draw(param_sets(WIND_PARAMS)))
    seed = draw(st.integers(0, 2**32 - 1))
    w = WindModel(cfg, make_rng(seed, 6))
    REACHED["wind"] += 1
    t = 0.0
    for _ in range(draw(st.integers(1, 40))):
        t += draw(st.sampled_from((0.0, 1e-5, 0.001, 0.01, 0.3, 5.0, 1e4)))
        if draw(st.integers(0, 4)) == 0:
            w.set(mean=_opt(draw, lambda: _vec(draw, -40.0, 40.0)),
                  turbulence_sigma=_opt(draw, lambda: _vec(draw, 0.0, 10.0)),
                  gust=_opt(draw, lambda: _vec(draw, -40.0, 40.0)),
                  gust_duration_s=draw(st.one_of(st.none(), st.floats(1e-6, 60.0))), t=t)
        v = w.update(t)
        assert _finite(v, w.turb), (v, w.turb)
        g = [v[i] - w.mean[i] - w.turb[i] for i in range(3)]
        assert all(abs(g[i]) <= abs(w.gust[i]) * (1.0 + 1e-12) + 1e-9 for i in range(3)), (g, w.gust)
    n = draw(st.integers(0, 50))
    series = turbulence_series(draw(param_sets(WIND_PARAMS)), draw(st.sampled_from((1e-5, 0.001, 0.01))), n, seed)
    assert series.shape == (n, 3) and _finite(series)


# ---------------------------------------------------------------------------------------------- sensor models
@FAST_SETTINGS
@given(data=st.data())
def test_sensor_models_any_truth(data):
    """The sensor models alone, any SENSOR_PARAMS block (rates at most 1/dt), fed any finite truth a flight
    can produce (rates and specific forces up to +-1e6, positions up to 10 km from the origin and 30 km
    up, speeds up to 1e3 m/s) at their sample times, with dropouts: every record finite, the IMU inside its
    saturation, the vision heading wrapped, the barometer a real pressure."""
    draw = data.draw
    DRAWN["sensors"] += 1
    vals = draw(param_sets(SENSOR_PARAMS))
    dt = draw(st.sampled_from((1e-5, 0.001, 0.01)))
    for k in _RATE_NAMES:
        if k in SIM_SPECS and k != "turbulence_rate_hz" and vals.get(k, SIM_SPECS[k].default) * dt > 1.0:
            vals[k] = max(SIM_SPECS[k].lo, draw(st.floats(0.05, 1.0)) / dt)
    cfg = validate(SENSOR_PARAMS, vals)
    seed = draw(st.integers(0, 1000))
    imu = ImuModel(cfg, math.radians(draw(st.floats(10.0, 5000.0))), make_rng(seed, 0), make_rng(seed, 1), 0.0, dt)
    prof = draw(st.sampled_from(("vicon", "webcam")))
    vis = VisionModel(cfg, prof, make_rng(seed, 2), 0.0)
    gps = GpsModel(cfg, make_rng(seed, 3), 0.0)
    baro = BaroModel(cfg, make_rng(seed, 0), make_rng(seed, 4), 0.0)
    mag = MagModel(cfg, make_rng(seed, 0), make_rng(seed, 5), 0.0)
    REACHED["sensors"] += 1
    big = st.floats(-1e6, 1e6)
    pos = st.floats(-1e4, 1e4)
    t = 0.0
    for _ in range(draw(st.integers(1, 30))):
        t += draw(st.sampled_from((dt, dt, 10 * dt, 0.2, 3.0)))
        if draw(st.integers(0, 5)) == 0:
            model = draw(st.sampled_from((imu, vis, gps, baro, mag)))
            model.dropout_until = t + draw(st.floats(0.0, 1.0))
        smp = imu.step(t, *[draw(big) for _ in range(9)], draw(st.floats(0.0, 1.0)))
        if smp is not None:
            assert _finite(smp.gyro, smp.accel)
            assert np.all(np.abs(smp.gyro) <= imu.g_range + imu.g_q + 1e-9)
            assert np.all(np.abs(smp.accel) <= imu.a_range + imu.a_q + 1e-9)
        x, y, z = draw(pos), draw(pos), -draw(st.floats(0.0, 3e4))
        if vis.due(t):
            vis.capture(t, x, y, z, draw(st.floats(-1e3, 1e3)), draw(st.floats(0.0, 1e3)))
        while vis.pending:
            s = vis.pending.popleft()
            assert _finite(s.r, s.yaw) and abs(s.yaw) <= math.pi + 1e-12
        if gps.due(t):
            gps.capture(t, x, y, z, *_vec(draw, -1e3, 1e3))
        while gps.pending:
            s = gps.pending.popleft()
            assert _finite(s.lat_deg, s.lon_deg, s.alt_m, s.v_ned, s.h_acc_m, s.v_acc_m)
        if baro.due(t):
            s = baro.sample(t, z)
            assert s is None or (isinstance(s.pressure_pa, float) and math.isfinite(s.pressure_pa)), s
        if mag.due(t):
            q = np.array([draw(st.floats(-1.0, 1.0)) for _ in range(4)])
            nq = float(np.linalg.norm(q))
            e0, e1, e2, e3 = q / nq if nq > 1e-3 else (1.0, 0.0, 0.0, 0.0)
            m = (e0 * e0 + e1 * e1 - e2 * e2 - e3 * e3, 2 * (e1 * e2 - e0 * e3), 2 * (e1 * e3 + e0 * e2),
                 2 * (e1 * e2 + e0 * e3), e0 * e0 - e1 * e1 + e2 * e2 - e3 * e3, 2 * (e2 * e3 - e0 * e1),
                 2 * (e1 * e3 - e0 * e2), 2 * (e2 * e3 + e0 * e1), e0 * e0 - e1 * e1 - e2 * e2 + e3 * e3)
            s = mag.sample(t, m)
            assert s is None or _finite(s.field_b)


# ---------------------------------------------------------------------------------------------- loop monitor
@FAST_SETTINGS
@given(data=st.data())
def test_loop_monitor_bookkeeping(data):
    """Any sequence of published stamps and answers (repeated, unknown, late, out of order, negative
    latency): counts add up, the pending table stays bounded, percentiles finite, ordered and <= max."""
    draw = data.draw
    DRAWN["loop_monitor"] += 1
    pending = draw(st.one_of(st.integers(1, 8), st.integers(1, 300)))
    lm = LoopMonitor(pending)
    REACHED["loop_monitor"] += 1
    answers = 0
    wall = 0.0
    for _ in range(draw(st.integers(1, 120))):
        wall += draw(st.floats(0.0, 0.1))
        stamp = draw(st.integers(0, 400))
        if draw(st.booleans()):
            lm.sent(stamp, wall)
        else:
            answers += 1
            lat = lm.answer(stamp, wall + draw(st.floats(-1e-3, 1.0)))
            assert lat is None or math.isfinite(lat)
        assert len(lm._sent) <= pending
    assert lm.answered + lm.unmatched == answers
    ps = [lm.percentile(p) for p in (0.0, 50.0, 99.0, 100.0)]
    if lm.answered:
        assert all(math.isfinite(p) for p in ps) and ps == sorted(ps) and ps[-1] <= lm.max_s + 1e-12
    else:
        assert ps == [None] * 4
    assert isinstance(lm.stats(), dict)


# ---------------------------------------------------------------------------------------------- edge cases
PLANT_ONLY = {"imu_enabled": False, "vision_profile": "none", "gps_enabled": False, "baro_enabled": False,
              "mag_enabled": False}


def _run(sim: Simulator, cmd, steps: int) -> None:
    """``steps`` steps of ``cmd`` (a callable of the simulator, or 4 values): after each the plant state is
    finite and the records are well-formed."""
    for k in range(steps):
        sim.step(cmd(sim) if callable(cmd) else cmd)
        check_measurements(sim.measurements, sim)
        assert all(map(math.isfinite, sim.position())) and _finite(sim.state.v, sim.state.q, sim.state.omega), \
            f"non-finite plant state after step {k + 1} (t = {sim.t:.3f} s): {sim.state}"


@pytest.mark.parametrize("vehicle, params, cmd, steps", [
    ({}, {"dt": 0.01, "imu_rate_hz": 100.0, "ground_enabled": False}, [1.0, 0.0, 0.0, 0.0], 2600),
    ({"inertia": [1e-4, 1e-4, 1e-4]}, {"ground_enabled": False}, [1.0, 0.0, 0.0, 0.0], 700),
    ({"mass": 0.05, "drag_quadratic": [5.0, 5.0, 5.0]}, {"wind_mean": [40.0, 0.0, 0.0]},
     lambda s: s.hover_rotor_speeds(), 100)],
    ids=["spin-up dt=0.01", "spin-up inertia=1e-4", "stiff drag"])
def test_divergence_is_held_and_counted(vehicle, params, cmd, steps):
    """Where the fixed-step RK4 leaves its stability region (a held differential command spins the default
    vehicle at dt = 0.01 s, or one with the accepted inertia 1e-4 kg m^2 at 1 ms, up to |omega| dt > 2.83 in
    25 s / 0.6 s; mass 0.05 kg with drag_quadratic 5 in a 40 m/s wind: (D_lin + 2 D_quad |v_air|) dt / m = 8),
    the simulator holds the state and counts the step (Simulator.diverged): the state and every sensor
    record stay finite, and reset() clears the count."""
    sim = Simulator(VehicleParams.from_dict(vehicle, prefix=""), params)
    sim.reset(r=(0.0, 0.0, -5000.0), landed=False)
    _run(sim, cmd, steps)
    assert sim.diverged > 0
    check_state(sim, np.ones(4))
    sim.reset()
    assert sim.diverged == 0


@pytest.mark.parametrize("vehicle, sensors", [
    ({"inertia": [1e-6, 1e-6, 1e-6]}, {}),
    ({"inertia": [1e-6, 1e-6, 1e-6]}, {"imu_enabled": False}),
    ({"inertia": [1e-4, 1e-4, 1e-4], "arm_length": 2.0}, {"imu_enabled": False})],
    ids=["imu", "state", "baro"])
def test_divergence_is_held_before_anything_overflows(vehicle, sensors):
    """A held command in [0, 1] on an accepted vehicle with a tiny inertia spins it past the body rate RK4
    integrates at this step (a growing step first reaches huge finite values, |v_b| ~ 1e160 after 10 steps,
    where the accelerations, the IMU's quantisation and the barometer's power overflowed): the plant is held
    and counted from there, the snapshot (its accelerations included) and every record stay finite."""
    vp = VehicleParams.from_dict(dict(vehicle, k_n=200.0, thrust_max=800.0), prefix="")
    sim = Simulator(vp, dict(sensors, ground_enabled=False))
    sim.reset(r=(0.0, 0.0, -5000.0), landed=False)
    for _ in range(60):
        sim.step([1.0, 0.0, 0.0, 0.0])
        check_measurements(sim.measurements, sim)
        check_state(sim, np.ones(4))
    assert sim.diverged > 0


@pytest.mark.xfail(strict=True, raises=AssertionError, reason=(
    "defect: dynamics.QuadDynamics._check_contact_stability bounds the rotational contact modes with the gear "
    "radius as the lever arm and the damping ratio of the vertical mode; a tilted gear point has the lever arm "
    "sqrt(gear_radius^2 + gear_height^2) and the rotation is damped at 2 c arm^2 / I (here "
    "zeta m w arm^2 / I dt = 107 > 2.8 at dt = 1 ms), so the accepted block below tips over on landing and "
    "its contact integration diverges from about step 618 on (held and counted in Simulator.diverged)"))
def test_defect_contact_check_misses_rotational_modes():
    """A block the contact check accepts lands a tilted vehicle without a diverged step (or is refused)."""
    from quad_common.rotations import quat_from_euler
    params = {"ground_omega_n": 50.0, "ground_mu": 0.2, "gear_radius": 0.1, "gear_height": 0.5}
    try:
        sim = Simulator(VehicleParams(mass=10.0), dict(PLANT_ONLY, **params))
    except ParamError:
        return
    sim.reset(r=(0.0, 0.0, -0.9), q=quat_from_euler(0.2, 0.1, 0.0), landed=False, n=[0.0] * 4)
    _run(sim, [0.0] * 4, 1500)
    assert sim.diverged == 0, f"{sim.diverged} of 1500 steps diverged"


def test_cg_offset_beyond_the_inertia_is_refused():
    """An inertia about R below the parallel-axis part of the CG offset (the default inertia with the CG 9 cm
    below R: the inertia about the CG would have the eigenvalues -4.0e-4, -3.7e-4, 7.0e-3 kg m^2) is a
    ValueError naming both; 8 cm is accepted and hovers, rates perturbed, without a diverged step."""
    with pytest.raises(ValueError, match="cg_offset"):
        VehicleParams.from_dict({"cg_offset": [0.0, 0.0, 0.09]}, prefix="")
    sim = Simulator(VehicleParams.from_dict({"cg_offset": [0.0, 0.0, 0.08]}, prefix=""),
                    dict(PLANT_ONLY, ground_enabled=False))
    sim.reset(r=(0.0, 0.0, -1000.0), landed=False)
    sim.perturb(rate=(0.01, 0.0, 0.0))
    _run(sim, lambda s: s.hover_rotor_speeds(), 3500)
    assert sim.diverged == 0


def test_baro_above_the_isa_formula():
    """45 km up (a finite position reset() accepts; the ISA troposphere formula ends at 44 331 m) every
    barometer record is a real, finite pressure."""
    sim = Simulator(VehicleParams())
    sim.reset(r=(0.0, 0.0, -45000.0), landed=False)
    seen = 0
    for _ in range(40):
        sim.step(sim.hover_rotor_speeds())
        for m in sim.measurements:
            if type(m) is BaroSample:
                assert isinstance(m.pressure_pa, float) and math.isfinite(m.pressure_pa), m
                seen += 1
    assert seen == 2


def test_tiny_quantisation_steps_are_off():
    """Accepted quantisation steps so small that a reading divided by one overflows (5e-324 .. 1e-305) leave
    the sensors unquantised: stepping never raises, every record is finite."""
    sim = Simulator(VehicleParams(), {"gyro_quant": 5e-324, "accel_quant": 1e-310, "baro_quant_pa": 1e-305})
    sim.reset(r=(0.0, 0.0, -1.0), landed=False, omega=(3.0, -2.0, 1.0))
    _run(sim, lambda s: s.hover_rotor_speeds(), 50)
    assert sim.imu.g_q == sim.imu.a_q == sim.baro.quant == 0.0


def test_hover_speeds_of_a_lost_rotor():
    """With rotor 1 lost (thrust fraction 0) and a mass under rotor 3 that puts the CG where rotor 1 needs no
    force (its hover force solves to exactly 0), the hover speeds are finite, in [0, 1]."""
    sim = Simulator(VehicleParams(arm_length=0.2), {"gravity": 10.0})
    sim.set_rotor_thrust(1, 0.0)
    sim.attach_mass(0.5, rotor=3)
    hover = sim.hover_rotor_speeds()
    assert _finite(hover) and np.all((hover >= 0.0) & (hover <= 1.0)), hover


@pytest.mark.parametrize("duration", [math.inf, math.nan, -1.0], ids=["inf", "nan", "negative"])
def test_advance_refuses_a_bad_duration(duration):
    """A non-finite or negative duration is a ValueError naming it, the plant untouched."""
    sim = Simulator(VehicleParams(), PLANT_ONLY)
    before = _frozen(sim)
    with pytest.raises(ValueError, match="duration_s"):
        sim.advance([0.5] * 4, duration)
    assert _same(before, _frozen(sim))


# ---------------------------------------------------------------------------------------------- coverage
def test_zz_most_examples_reach_the_stepping_loop():
    """The property tests above test something: most drawn examples (at least 60 %) got past construction
    and took a step (the simulator, the scheduler) or ran their loop (wind, sensors, loop monitor)."""
    ran = [k for k in DRAWN if DRAWN[k]]
    if not ran:
        pytest.skip("no property test of this module ran")
    share = {k: REACHED[k] / DRAWN[k] for k in ran}
    print("share of examples reaching the stepping loop:", {k: f"{REACHED[k]}/{DRAWN[k]}" for k in ran},
          "physics steps:", dict(STEPS), "stopped at the Region's edge:", dict(OUTSIDE))
    assert all(v >= 0.6 for v in share.values()), share
