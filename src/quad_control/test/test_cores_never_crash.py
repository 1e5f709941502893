"""Property-based robustness of the control and reference cores: no exception and no NaN for any finite
input and any parameter set the parameter layer accepts (random vehicles including ``thrust_min = 0``,
random parameter blocks drawn from the ParamSpec ranges, thrust at zero or at its limits, saturated rotors,
inverted or tumbling attitude, zero and huge dt, huge errors).

A parameter set that a constructor refuses (``ValueError`` / ``ParamError`` with a message: broken
time-scale separation, a vehicle that cannot hover inside the reference model's thrust margin) is not an
accepted set and is skipped; everything after construction must hold. Bounded example counts keep the
module well under a minute.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, assume, given, settings
from hypothesis import strategies as st

from quad_common.params import ParamError
from quad_common.types import (MODE_ANG_ACCEL, MODE_ATTITUDE, MODE_GRAVITY, MODE_RATES, ImuSample, InnerCommand,
                               NavState, RefState)
from quad_common.vehicle import VehicleParams
from quad_control.allocation import ALLOCATION_PARAMS, ControlAllocator
from quad_control.designs import POSITION_DESIGNS, make_position_controller, position_specs
from quad_control.gains import BANDWIDTH_MIN, GAINS_PARAMS, cascade_ratios, design_b2
from quad_control.inner_loop import InnerLoop
from quad_control.l1_rate import L1_BLOCK_PARAMS, L1_PARAMS, L1RateAugmentation
from quad_control.outer_loop import OuterLoop
from quad_control.rate_rd1 import RATE_PARAMS, RateController
from quad_control.supervisor import SUPERVISOR_PARAMS, Supervisor
from quad_reference.reference_model4 import REFERENCE_PARAMS, ReferenceModel4

# no shrinking phase: a failure reports the example as drawn (a shrink of these nested draws took minutes on a
# loaded machine); the example count bounds the run time
PHASES = (Phase.explicit, Phase.reuse, Phase.generate)
SETTINGS = settings(max_examples=30, deadline=None, phases=PHASES,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
FLOW_SETTINGS = settings(max_examples=15, deadline=None, phases=PHASES,
                         suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])

# ---------------------------------------------------------------------------------------------- strategies
finite = st.floats(min_value=-1e4, max_value=1e4, allow_nan=False, allow_infinity=False)
big = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)
rate = st.floats(min_value=-60.0, max_value=60.0, allow_nan=False)
vec3 = st.tuples(finite, finite, finite).map(np.array)
rates3 = st.tuples(rate, rate, rate).map(np.array)
dts = st.one_of(st.just(0.0), st.just(1e-6), st.floats(min_value=1e-5, max_value=0.2))


@st.composite
def quaternions(draw):
    """Any attitude, including inverted (the unit quaternion of four gaussians; upright/inverted/edge-on)."""
    kind = draw(st.sampled_from(("random", "upright", "inverted", "edge")))
    if kind == "upright":
        return np.array([1.0, 0.0, 0.0, 0.0])
    if kind == "inverted":
        return np.array([0.0, 1.0, 0.0, 0.0])
    if kind == "edge":
        return np.array([math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0])
    q = np.array([draw(st.floats(-1.0, 1.0)) for _ in range(4)])
    n = float(np.linalg.norm(q))
    assume(n > 0.1)
    return q / n


@st.composite
def vehicles(draw):
    """Vehicles the parameter layer accepts (VehicleParams.from_dict), thrust_min = 0 often."""
    mass = draw(st.floats(0.05, 20.0))
    t_max = draw(st.floats(0.2, 800.0))
    k_n = draw(st.floats(max(0.01, t_max / 4.0), min(200.0, max(0.01, t_max / 4.0) * 3.0)))
    assume(t_max <= 4.0 * k_n)
    t_min = draw(st.one_of(st.just(0.0), st.floats(0.0, min(100.0, 0.9 * t_max))))
    assume(t_min < t_max)
    vals = {"mass": mass, "thrust_max": t_max, "k_n": k_n, "thrust_min": t_min,
            "tau_motor": draw(st.floats(0.001, 0.5)),
            "inertia": [draw(st.floats(1e-5, 1.0)) for _ in range(3)],
            "arm_length": draw(st.floats(0.02, 2.0)),
            "rotor_layout": draw(st.sampled_from(("plus", "x"))),
            "rotor_exponent": draw(st.floats(1.0, 2.0)),
            "k_m": draw(st.floats(1e-4, 0.5)),
            "drag_linear": [draw(st.floats(0.0, 10.0)) for _ in range(3)]}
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
    lo = spec.lo if spec.lo is not None else -1e4
    hi = spec.hi if spec.hi is not None else 1e4
    if k is int:
        return draw(st.integers(int(math.ceil(lo)), int(math.floor(min(hi, lo + 1e4)))))
    if k is list:
        return [draw(st.floats(lo, hi)) for _ in spec.default]
    return draw(st.one_of(st.just(float(lo)), st.just(float(hi)), st.floats(lo, hi)))


@st.composite
def param_sets(draw, specs):
    """A few parameters of ``specs`` set to values inside their ranges (the rest default)."""
    specs = [s for s in specs if not s.read_only]
    chosen = draw(st.lists(st.sampled_from(specs), max_size=min(5, len(specs)), unique_by=lambda s: s.name)) \
        if specs else []
    return {s.name: _value(draw, s) for s in chosen}


@st.composite
def nav_states(draw):
    return NavState(r=draw(vec3), v=draw(vec3), q=draw(quaternions()), omega=draw(rates3),
                    f_b=draw(st.tuples(big, big, big).map(np.array)), t=draw(st.floats(0.0, 100.0)))


@st.composite
def ref_states(draw):
    return RefState(r=draw(vec3), v=draw(vec3), a=draw(vec3), j=draw(vec3), s=draw(vec3),
                    yaw=draw(st.floats(-10.0, 10.0)), yaw_rate=draw(st.floats(-10.0, 10.0)),
                    yaw_acc=draw(st.floats(-100.0, 100.0)))


def _build(fn):
    """Construct a core; a refused parameter set (a clear ValueError) is not an accepted set: skip it."""
    try:
        return fn()
    except (ParamError, ValueError):
        assume(False)


# bandwidths of the gains block: 0 (automatic) or at least gains.BANDWIDTH_MIN; a positive bandwidth below it is
# refused (test_gains_tiny_bandwidth_is_refused below), so the draws start there
GAINS_DRAW_PARAMS = [s if s.name not in ("pos_omega_xy", "pos_omega_z", "rate_omega_xy") else
                    type(s)(s.name, s.default, s.description, BANDWIDTH_MIN, s.hi) for s in GAINS_PARAMS]


def _separated(draw, vals: dict, tau_motor: float) -> dict:
    """The drawn bandwidths scaled into the time-scale separation the gain design demands (gains.py: motor >=
    rate loop (both axes) >= 3 x position bandwidth, L1 filter below both), each at a drawn fraction of its bound: drawn
    independently of the vehicle's motor, most sets break it and are refused, which tests nothing after
    construction. A bound below gains.BANDWIDTH_MIN leaves the bandwidth automatic (0)."""
    d = {sp.name: sp.default for sp in GAINS_PARAMS}
    d.update(vals)
    w_m = 1.0 / tau_motor
    kw = d["rate_omega_xy"] if d["rate_omega_xy"] > 0.0 else \
        min(max(d["rate_omega_xy_tested"], w_m / d["tss_design_ratio"]), w_m / d["motor_tss_min_ratio"])
    bounds = {"rate_omega_xy": min(200.0, w_m / d["motor_tss_min_ratio"]),
              "pos_omega_xy": min(20.0, kw / (3.0 * d["tss_min_ratio"])),
              "pos_omega_z": min(20.0, w_m / (3.0 * d["tss_min_ratio"])),
              "l1_omega_c": min(200.0, min(kw, w_m) / d["l1_tss_min_ratio"])}
    out = dict(vals)
    for k, hi in bounds.items():
        if isinstance(out.get(k), float) and out[k] > 0.0:
            v = hi * draw(st.floats(0.05, 1.0))
            out[k] = v if v >= BANDWIDTH_MIN else 0.0
    z_hi = w_m / d["motor_tss_min_ratio"]            # the yaw-rate bandwidth (never automatic) below the motor too
    if d["rate_omega_z"] > z_hi and z_hi > 0.5:
        out["rate_omega_z"] = max(0.5, z_hi * draw(st.floats(0.05, 1.0)))
    return out


def _gains(draw, vp):
    vals = draw(param_sets(GAINS_DRAW_PARAMS))
    if draw(st.booleans()):
        vals = {k: (0.0 if k in ("pos_omega_xy", "pos_omega_z", "rate_omega_xy") else v) for k, v in vals.items()}
    if draw(st.integers(0, 3)) > 0:      # 3 draws in 4 inside the time-scale separation, 1 in 4 as drawn
        vals = _separated(draw, vals, vp.tau_motor)
    return _build(lambda: design_b2(vals, vp.tau_motor))


def _finite_cmd(cmd: InnerCommand) -> bool:
    arrs = (cmd.rates, cmd.rates_dot, cmd.g_xy, cmd.g_xy_dot, cmd.g_xy_ddot, cmd.q, cmd.ang_accel)
    return all(bool(np.all(np.isfinite(a))) for a in arrs) and all(
        math.isfinite(x) for x in (cmd.thrust, cmd.thrust_rate, cmd.yaw_rate))


@pytest.mark.parametrize("name", ("pos_omega_xy", "pos_omega_z", "rate_omega_xy"))
@pytest.mark.parametrize("value", (1e-273, 1e-103, 0.5 * BANDWIDTH_MIN))
def test_gains_tiny_bandwidth_is_refused(name, value):
    """Found by the property test: a positive pos_omega_xy so small that K0 = w^3 underflowed to 0 made
    gains.cascade_ratios divide by zero (ZeroDivisionError). A positive bandwidth below gains.BANDWIDTH_MIN is
    now refused with a ParamError naming it; 0 stays automatic, and the minimum itself is accepted."""
    with pytest.raises(ParamError, match=f"'{name}'.*smallest usable bandwidth"):
        design_b2({name: value}, 0.03)
    g = design_b2({"pos_omega_xy": BANDWIDTH_MIN, "pos_omega_z": BANDWIDTH_MIN}, 0.03)
    assert all(k > 0.0 and math.isfinite(k) for k in g.cascade_rv + g.cascade_va + g.cascade_aj)


def test_cascade_ratios_refuse_a_zero_coefficient():
    """The guard of the divisions in gains.cascade_ratios: a zero (underflowed) coefficient is a ValueError."""
    with pytest.raises(ValueError, match="positive"):
        cascade_ratios([0.0, 3.0, 3.0])


def test_l1_zero_step_holds_instead_of_raising():
    """Found by the property test: L1 adapt() with dt = 0 raised ValueError. Now the adaptive term is held
    and the predictor does not move."""
    l1 = L1RateAugmentation({}, 0.03)
    l1.reset([0.1, 0.0, 0.0])
    a1 = list(l1.adapt(0.3, 0.0, 0.0, 0.001))
    l1.propagate(0.3, 0.0, 0.0, 1.0, 0.0, 0.0)
    wh = list(l1.omega_hat)
    assert list(l1.adapt(0.5, 0.0, 0.0, 0.0)) == a1
    l1.propagate(0.5, 0.0, 0.0, 5.0, 0.0, 0.0)
    assert list(l1.omega_hat) == wh


def test_reference_model_zero_and_long_steps_do_not_raise():
    """Found by the property test: ReferenceModel4.step(0) raised ValueError (any dt outside (0, 1] did).
    Now dt = 0 holds the output and a long step advances by at most MAX_STEP."""
    from quad_reference.reference_model4 import MAX_STEP
    m = ReferenceModel4({})
    m.reset([0.0, 0.0, -1.0])
    m.set_goal([1.0, 0.0, -1.0])
    r0 = m.step(0.01).r.copy()
    assert np.array_equal(m.step(0.0).r, r0)
    out = m.step(50.0)
    assert np.all(np.isfinite(out.r)) and MAX_STEP <= 1.0


@pytest.mark.parametrize("design", ("a", "b1g", "b1e"))
def test_design_tiny_bandwidth_is_refused_with_a_message(design):
    """Found by the property test: design a with omega_xy = 1.8e-124 (accepted by its range) divided by zero
    in the cascade ratios of its underflowed RD4 gains. Now refused at construction, naming the parameter."""
    with pytest.raises(ValueError, match="omega_xy"):
        make_position_controller(design, VehicleParams(), {"omega_xy": 1e-124})


# ---------------------------------------------------------------------------------------------- position designs
@pytest.mark.parametrize("design", POSITION_DESIGNS)
@SETTINGS
@given(data=st.data())
def test_position_design_finite_and_bounded(design, data):
    """Every design, random vehicle / parameters / states / references / dt, thrust reset at 0, its limits or
    any value: each step returns a finite command with the thrust inside [T_min, T_max] and, for the rate
    command of b2, p and q inside the rate limit."""
    draw = data.draw
    vp = draw(vehicles())
    gains = _gains(draw, vp)
    ctrl = _build(lambda: make_position_controller(design, vp, draw(param_sets(position_specs(design))), gains=gains))
    lim = ctrl.lim
    t0 = draw(st.sampled_from((0.0, lim.t_min, lim.t_max, None, -5.0, 1e4)))
    ctrl.reset(None if draw(st.booleans()) else draw(st.tuples(big, big, big).map(np.array)), t0)
    for _ in range(draw(st.integers(1, 6))):
        cmd = ctrl.step(draw(nav_states()), draw(ref_states()), draw(dts))
        assert _finite_cmd(cmd), (design, ctrl.status())
        assert lim.t_min - 1e-9 <= cmd.thrust <= lim.t_max + 1e-9
        if cmd.mode == MODE_RATES:
            assert abs(cmd.rates[0]) <= lim.rate + 1e-9 and abs(cmd.rates[1]) <= lim.rate + 1e-9
    st_ = ctrl.status()
    assert isinstance(st_, dict)


# ---------------------------------------------------------------------------------------------- rate loop, L1, allocation
@st.composite
def inner_commands(draw, modes=(MODE_RATES, MODE_ANG_ACCEL)):
    return InnerCommand(mode=draw(st.sampled_from(modes)), rates=draw(st.tuples(big, big, big).map(np.array)),
                        rates_dot=draw(vec3), thrust=draw(st.one_of(st.just(0.0), big)), thrust_rate=draw(big),
                        g_xy=np.array([draw(finite), draw(finite)]), q=draw(quaternions()),
                        ang_accel=draw(st.tuples(big, big, big).map(np.array)), yaw_rate=draw(finite))


@SETTINGS
@given(data=st.data())
def test_rate_loop_rotor_commands_finite_in_unit_range(data):
    """RD1 + L1 + allocation with random vehicles, blocks, commands (huge rates, zero thrust), gyro rates and
    dt (0 included): rotor speeds always finite and in [0, 1], moments finite."""
    draw = data.draw
    vp = draw(vehicles())
    gains = _gains(draw, vp)
    ctrl = _build(lambda: RateController(vp, draw(param_sets(RATE_PARAMS)), gains=gains,
                                         l1_params=draw(param_sets(L1_PARAMS)),
                                         allocation_params=draw(param_sets(ALLOCATION_PARAMS))))
    ctrl.reset(draw(rates3) if draw(st.booleans()) else None, draw(st.sampled_from((0.0, vp.thrust_max, None))))
    for _ in range(draw(st.integers(1, 8))):
        if draw(st.booleans()):
            ctrl.set_command(draw(inner_commands()))
        res = ctrl.step(draw(rates3), draw(dts))
        assert np.all(np.isfinite(res.n)) and np.all(res.n >= 0.0) and np.all(res.n <= 1.0)
        assert all(math.isfinite(x) for x in ctrl.moments) and math.isfinite(ctrl.thrust)


@SETTINGS
@given(data=st.data())
def test_allocation_saturated_demands_stay_in_range(data):
    """Any finite moment / thrust demand (far beyond the rotors' authority, negative thrust): n in [0, 1]."""
    draw = data.draw
    vp = draw(vehicles())
    alloc = _build(lambda: ControlAllocator(vp, draw(param_sets(ALLOCATION_PARAMS))))
    res = alloc.allocate(draw(big), draw(big), draw(big), draw(big))
    assert np.all(np.isfinite(res.n)) and np.all(res.n >= 0.0) and np.all(res.n <= 1.0)
    assert np.all(np.isfinite(res.achieved)) and np.all(np.isfinite(res.forces))


@SETTINGS
@given(data=st.data())
def test_l1_adaptation_finite_and_limited(data):
    draw = data.draw
    l1 = _build(lambda: L1RateAugmentation(draw(param_sets(L1_PARAMS)), draw(st.floats(0.001, 0.5))))
    l1.reset(draw(rates3) if draw(st.booleans()) else None)
    for _ in range(draw(st.integers(1, 10))):
        w = draw(rates3)
        ad = l1.adapt(w[0], w[1], w[2], draw(dts))
        assert all(math.isfinite(x) for x in ad)
        assert all(abs(x) <= lim + 1e-9 for x, lim in zip(ad, l1.limit))
        l1.propagate(w[0], w[1], w[2], draw(big), draw(big), draw(big))
    rep = l1.report()
    assert all(np.all(np.isfinite(np.asarray(v, dtype=float))) for v in rep.values() if not isinstance(v, bool))


# ---------------------------------------------------------------------------------------------- reference model
@SETTINGS
@given(data=st.data())
def test_reference_model_outputs_finite(data):
    """The 4th-order model from any finite state (far outside its limits), any accepted goal, any dt."""
    draw = data.draw
    vp = draw(vehicles())
    model = _build(lambda: ReferenceModel4(draw(param_sets([s for s in REFERENCE_PARAMS
                                                            if s.name not in ("capture_min", "capture_max")])), vp))
    model.reset(draw(vec3), v=draw(vec3), a=draw(vec3), j=draw(vec3), yaw=draw(st.floats(-10, 10)))
    try:
        model.set_goal(draw(vec3), draw(st.one_of(st.none(), st.floats(-10, 10))))
    except ValueError:
        pass                                   # outside the capture volume: refused with a reason
    for _ in range(draw(st.integers(1, 6))):
        out = model.step(draw(dts))
        for a in (out.r, out.v, out.a, out.j, out.s):
            assert np.all(np.isfinite(a))
        assert all(math.isfinite(x) for x in (out.yaw, out.yaw_rate, out.yaw_acc))


# ---------------------------------------------------------------------------------------------- flight-core objects
@pytest.mark.parametrize("design", ("b2", "b1g", "a"))
@FLOW_SETTINGS
@given(data=st.data())
def test_inner_loop_event_sequences(design, data):
    """InnerLoop driven by random event sequences (commands of every mode, estimates, attitudes, IMU samples
    with repeated / backward / NaN stamps and NaN rates, arming, disarming, resume): never raises, the rotor
    command is always 4 finite values in [0, 1]."""
    draw = data.draw
    vp = draw(vehicles())
    il = _build(lambda: InnerLoop(vp, {"design": design, "l1_enabled": draw(st.booleans()),
                                       "rate": draw(param_sets(RATE_PARAMS)), "l1": draw(param_sets(L1_BLOCK_PARAMS)),
                                       "supervisor": {"require_estimate": draw(st.booleans())}}))
    t = 0.0
    modes = (MODE_RATES, MODE_ANG_ACCEL, MODE_GRAVITY, MODE_ATTITUDE)
    for _ in range(draw(st.integers(5, 40))):
        ev = draw(st.sampled_from(("imu", "imu", "imu", "cmd", "nav", "att", "arm", "disarm", "resume", "bad")))
        if ev == "imu":
            t += draw(st.sampled_from((0.001, 0.001, 0.0, -0.002, 0.05, 2.0)))
            out = il.step(ImuSample(t, draw(rates3), draw(st.tuples(big, big, big).map(np.array))))
        elif ev == "bad":
            out = il.step(ImuSample(draw(st.sampled_from((math.nan, t))), np.array([math.nan, 0.0, 0.0]),
                                    np.zeros(3)))
        else:
            if ev == "cmd":
                il.feed_command(draw(inner_commands(modes)), t)
            elif ev == "nav":
                il.feed_estimate(draw(nav_states()), t, draw(st.one_of(st.none(), st.floats(0.0, 10.0))))
            elif ev == "att":
                il.feed_attitude(t, draw(quaternions()), draw(rates3))
            elif ev == "arm":
                ok, why = il.arm(t)
                assert isinstance(why, str)
            elif ev == "disarm":
                il.disarm(t)
            else:
                il.resume_in_flight(None, draw(st.one_of(st.none(), big)))
            continue
        n = out.n
        assert n.shape == (4,) and np.all(np.isfinite(n)) and np.all(n >= 0.0) and np.all(n <= 1.0)
        assert math.isfinite(out.thrust)
    assert il.faults == 0, il.last_fault
    assert isinstance(il.status(), dict)


@FLOW_SETTINGS
@given(data=st.data())
def test_supervisor_fallback_any_parameters_and_inputs(data):
    """The supervisor with any accepted parameter set, driven through arming, stale and too-uncertain
    estimates (the blind fallback: dead reckoning, learned hover thrust, thrust cap, touchdown by the
    ground carrying the weight) with any finite inputs: never raises, every command it selects is finite,
    the gated rotor command is 4 values in [0, 1]."""
    draw = data.draw
    vp = draw(vehicles())
    sup = _build(lambda: Supervisor(vp, draw(param_sets(SUPERVISOR_PARAMS))))
    t = 0.0
    for _ in range(draw(st.integers(5, 60))):
        ev = draw(st.sampled_from(("imu", "imu", "nav", "cmd", "arm", "update", "update", "resume")))
        t += draw(st.sampled_from((0.001, 0.001, 0.0, 0.02, 0.5, 3.0)))
        if ev == "imu":
            sup.feed_imu(draw(rates3), draw(st.tuples(big, big, big).map(np.array)), t)
        elif ev == "nav":
            sup.feed_estimate(draw(nav_states()), t, draw(st.one_of(st.none(), st.floats(0.0, 1e3))))
        elif ev == "cmd":
            sup.feed_command(draw(inner_commands((MODE_RATES, MODE_ATTITUDE))), t)
        elif ev == "arm":
            sup.arm(t)
        elif ev == "resume":
            sup.resume_in_flight(t, draw(st.one_of(st.none(), big)))
        dt = draw(st.sampled_from((0.0, 0.001, 0.01)))
        sup.update(t, dt)
        cmd = sup.select_command(t, dt)
        if cmd is not None:
            assert math.isfinite(cmd.thrust) and np.all(np.isfinite(cmd.rates)), cmd
        n = sup.gate(draw(st.tuples(big, big, big, big)))
        assert n.shape == (4,) and np.all(np.isfinite(n)) and np.all(n >= 0.0) and np.all(n <= 1.0)
    assert math.isfinite(sup.hover_learned)


@pytest.mark.parametrize("design", ("b2", "g2"))
@FLOW_SETTINGS
@given(data=st.data())
def test_outer_loop_random_estimates(design, data):
    """OuterLoop on random estimates (tumbling, far away, huge speeds, stamps jumping), goals and arming:
    a command is None or finite."""
    draw = data.draw
    vp = draw(vehicles())
    ol = _build(lambda: OuterLoop(vp, {"position_controller": {"design": design,
                                                               "position": draw(param_sets(position_specs(design)))}}))
    t = 0.0
    for _ in range(draw(st.integers(3, 25))):
        nav = draw(nav_states())
        t += draw(st.sampled_from((0.002, 0.002, 0.0, 0.5)))
        nav.t = t
        ev = draw(st.sampled_from(("step", "step", "step", "goal", "arm", "disarm")))
        if ev == "goal":
            ok, why = ol.set_goal(draw(vec3), draw(st.one_of(st.none(), st.floats(-10, 10))))
            assert isinstance(why, str)
        elif ev == "arm":
            ol.set_armed(True)
        elif ev == "disarm":
            ol.set_armed(False)
        cmd = ol.step(nav, t)
        assert cmd is None or _finite_cmd(cmd)
    assert isinstance(ol.status(), dict)
