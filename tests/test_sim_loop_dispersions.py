"""Campaign dispersions reach the plant and only the plant: the sim loop's ``plant_vehicle`` (mass, CG
offset, inertia, arm length, k_m, tau_motor), the per-rotor plant parameters (thrust and moment
constants, speed limit) and ``initial_error`` (position, attitude, rate at the mission's start) change
the flight, the nominal values do not, the flight stack keeps the nominal vehicle, and a dispersed
campaign run is reproducible from (campaign seed, run index) alone."""
from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("quad_estimation.navigation")

from quad_bringup.campaign.draws import make_draw  # noqa: E402
from quad_bringup.campaign.runner import applicable, deterministic, fly_draw, run_flight  # noqa: E402
from quad_bringup.campaign.spec import parse_spec  # noqa: E402
from quad_bringup.flight_stack import load_params  # noqa: E402
from quad_bringup.sim_loop import fly, make_sim, plant_vehicle_for  # noqa: E402
from quad_common.params import ParamError  # noqa: E402

SHORT = dict(mission="hover", sensors="vicon", design="b2", l1=True, seed=4, laps=0.2, record_every=5)


def _open_loop(vehicle=None, sim_params=None, perturb=None, steps=300):
    """Plant alone: level, rotors at 0.6, then a step of the command to 0.62 for 0.3 s; the final state."""
    vp, params = load_params("vicon")
    sim = make_sim(plant_vehicle_for(vp, vehicle), params, seed=1, sim_params=sim_params)
    sim.reset(r=(0.0, 0.0, -1.0), landed=False, n=[0.6] * 4)
    if perturb:
        sim.perturb(**perturb)
    for _ in range(steps):
        sim.step([0.62, 0.62, 0.62, 0.62])
    st = sim.state
    return np.concatenate([st.r, st.v, st.q, st.omega])


@pytest.mark.parametrize("vehicle, sim_params, perturb", [
    ({"mass": 0.55}, None, None),
    ({"cg_offset": [0.004, -0.002, 0.001]}, None, None),
    ({"inertia": [4.0e-3, 3.5e-3, 7.5e-3]}, {"rotor_gain": [1.02, 1.0, 1.0, 1.0]}, None),
    ({"arm_length": 0.18}, {"rotor_gain": [1.02, 1.0, 1.0, 1.0]}, None),
    ({"k_m": 0.03}, {"rotor_gain": [1.02, 1.0, 1.0, 1.0]}, None),
    ({"tau_motor": 0.04}, None, None),
    (None, {"rotor_gain": [1.0, 0.98, 1.0, 1.0]}, None),
    (None, {"rotor_moment_gain": [1.1, 1.0, 1.0, 1.0]}, None),
    (None, {"rotor_speed_limit": [1.0, 1.0, 0.55, 1.0]}, None),
    (None, None, {"position": [0.1, 0.0, 0.0]}),
    (None, None, {"attitude": [0.05, 0.0, 0.0]}),
    (None, None, {"rate": [0.0, 0.1, 0.0]}),
    (None, None, {"velocity": [0.0, 0.2, 0.0]}),
])
def test_each_dispersed_plant_parameter_changes_the_plant(vehicle, sim_params, perturb):
    nominal = _open_loop()
    assert np.array_equal(nominal, _open_loop(vehicle={} if vehicle else None))     # nominal dict = nominal
    moved = _open_loop(vehicle, sim_params, perturb)
    assert np.all(np.isfinite(moved))
    assert np.max(np.abs(moved - nominal)) > 1e-6


def test_nominal_values_leave_the_plant_exactly_as_it_was():
    vp, params = load_params("vicon")
    base = _open_loop()
    same = _open_loop(vehicle=dict(vp.__dict__), sim_params={"rotor_gain": [1.0] * 4, "rotor_moment_gain": [1.0] * 4,
                                                            "rotor_speed_limit": [1.0] * 4})
    assert np.array_equal(base, same)


def test_plant_vehicle_is_validated():
    vp, _ = load_params("vicon")
    with pytest.raises(ParamError):
        plant_vehicle_for(vp, {"mass": -1.0})
    with pytest.raises(ValueError):
        plant_vehicle_for(vp, {"mas": 0.5})
    pv = plant_vehicle_for(vp, {"k_n": 0.5})        # below thrust_max / 4: the plant takes it (the limits are the controller's)
    assert pv.k_n == 0.5 and vp.k_n != 0.5


def test_perturb_keeps_the_world_velocity_and_the_gear_above_ground():
    vp, params = load_params("vicon")
    sim = make_sim(vp, params, seed=1)
    sim.reset(r=(0.0, 0.0, -1.0), landed=False, v=(0.3, -0.2, 0.1))
    v0 = sim.state.v.copy()
    sim.perturb(attitude=[0.3, -0.2, 1.0])
    assert np.allclose(sim.state.v, v0, atol=1e-12)
    sim.perturb(position=[0.0, 0.0, 5.0])            # would be 4 m under ground: put on it instead
    assert sim._dyn.gear_penetration() == pytest.approx(0.0, abs=1e-12)


@pytest.fixture(scope="module")
def nominal_flight():
    return fly(**SHORT)


@pytest.mark.slow
def test_dispersed_plant_flies_differently_and_the_controller_keeps_the_nominal_model(nominal_flight):
    seen = {}

    def grab(loop):
        seen["plant"], seen["model"] = loop.sim.vehicle, loop.stack.vehicle

    vp, _ = load_params("vicon")
    same = fly(**SHORT, plant_vehicle=dict(vp.__dict__))
    assert np.array_equal(same.r, nominal_flight.r) and np.array_equal(same.n, nominal_flight.n)
    res = fly(**SHORT, plant_vehicle={"mass": 1.15 * vp.mass, "cg_offset": [0.005, 0.0, 0.0]}, on_start=grab)
    assert not res.metrics["crashed"], res.metrics["cause"]
    assert seen["plant"].mass == pytest.approx(1.15 * vp.mass) and seen["model"].mass == vp.mass
    assert seen["model"].cg_offset == vp.cg_offset
    assert res.config["plant_vehicle"]["mass"] == pytest.approx(1.15 * vp.mass)
    # the heavier plant needs more thrust than the nominal model predicts: higher rotor commands in hover
    def hover_n(r):
        t0, t1 = r.mission_window
        return float(np.mean(r.n[(r.t >= t0) & (r.t <= t1)]))
    assert hover_n(res) > hover_n(nominal_flight) + 0.01


@pytest.mark.slow
def test_initial_error_steps_the_state_at_the_mission_start(nominal_flight):
    res = fly(**SHORT, initial_error={"position": [0.15, 0.0, 0.0], "attitude": [0.0, 0.05, 0.0],
                                      "rate": [0.2, 0.0, 0.0]})
    assert not res.metrics["crashed"], res.metrics["cause"]
    t0 = res.mission_window[0]
    i = int(np.searchsorted(res.t, t0 + 1e-6))
    j = int(np.searchsorted(nominal_flight.t, t0 + 1e-6))
    assert res.r[i, 0] - nominal_flight.r[j, 0] == pytest.approx(0.15, abs=0.01)
    assert res.metrics["max_err_m"] > 0.12 > nominal_flight.metrics["max_err_m"]
    assert np.array_equal(res.r[: i - 1], nominal_flight.r[: j - 1])       # nothing changes before the start
    with pytest.raises(ValueError):
        fly(**SHORT, initial_error={"orientation": [0.0, 0.0, 0.0]})


DOC = {"name": "disp", "runs": 2, "seed": 21,
       "flight": {"mission": "hover", "laps": 0.2},
       "failure": {"max_err_m": 0.5},
       "dispersions": {"vehicle.mass": {"normal": [0.0, 0.05], "mode": "rel"},
                       "vehicle.cg_offset": {"normal": [0.0, 0.003], "size": 3, "mode": "add"},
                       "vehicle.inertia": {"normal": [0.0, 0.05], "size": 3, "mode": "rel"},
                       "vehicle.arm_length": {"normal": [0.0, 0.01], "mode": "rel"},
                       "vehicle.tau_motor": {"uniform": [-0.2, 0.2], "mode": "rel"},
                       "rotor.gain": {"normal": [1.0, 0.02], "size": 4},
                       "rotor.moment_gain": {"normal": [1.0, 0.05], "size": 4},
                       "rotor.speed_limit": {"uniform": [0.95, 1.0], "size": 4},
                       "init.position": {"normal": [0.0, 0.02], "size": 3},
                       "init.attitude": {"normal": [0.0, 0.02], "size": 3},
                       "init.rate": {"normal": [0.0, 0.05], "size": 3}}}


@pytest.mark.slow
def test_every_dispersion_is_flown_and_a_run_is_reproducible_from_seed_and_index():
    spec = parse_spec(DOC)
    assert applicable(spec)[1] == []                 # nothing left out of the draws
    draw = make_draw(spec, 1)
    seen = {}
    res = fly_draw(draw, on_start=lambda loop: seen.update(sim=loop.sim))
    sim = seen["sim"]
    for k, v in draw["vehicle"].items():
        assert getattr(sim.vehicle, k) == v
    for k in ("rotor_gain", "rotor_moment_gain", "rotor_speed_limit"):
        assert sim.cfg[k] == draw["sim"][k]
    assert res.config["initial_error"] == draw["init"]
    rec = run_flight(make_draw(parse_spec(DOC), 1))     # a fresh spec and draw: (seed, index) alone
    assert rec["error"] is None, rec["error"]
    assert deterministic(rec) == deterministic(run_flight(draw))
    assert rec["rmse_m"] == res.metrics["rmse_m"]
    assert any(k.startswith("p.init.rate") for k in rec) and any(k.startswith("p.vehicle.cg_offset") for k in rec)
    assert math.isfinite(rec["rmse_m"])


def test_vision_stamped_at_arrival_carries_the_latency_and_the_estimate_finds_it():
    """``vision_stamp: arrival``: the plant stamps each fix when it is delivered (capture + latency, as a
    driver stamping at reception), the sim loop reports that true delay behind the stamps, and the stack's
    online estimate, configured 30 ms off, replaces the configured value and ends near the truth; fused
    with the configured value alone the same flight tracks worse."""
    from quad_sim.simulator import Simulator

    vp, params = load_params("vicon")
    sim = Simulator(vp, {"vision_stamp": "arrival", "vicon_latency_s": 0.07}, seed=2)
    sim.reset(r=(0.0, 0.0, -1.0), landed=False, n=[0.6] * 4)
    fixes = []
    for _ in range(300):
        sim.step([0.6] * 4)
        fixes += [m for m in sim.measurements if type(m).__name__ == "VisionSample"]
    assert fixes and all(abs(m.t_capture - m.t_delivery) < 1e-12 for m in fixes)   # stamped at delivery

    kw = dict(mission="figure8", sensors="vicon", seed=3, laps=2.0, record_every=20,
              sim_params={"vision_stamp": "arrival", "vicon_latency_s": 0.07})
    est = fly(**kw, overrides={"position_observer": {"vision_delay.initial": 0.04}}).metrics
    assert est["vision_delay_true_s"] == pytest.approx(0.07)
    assert est["vision_delay_in_use"] is True
    assert abs(est["vision_delay_s"] - 0.07) < 0.003
    assert est["vision_delay_s"] == est["vision_delay_est_s"] and 0.0 < est["vision_delay_std_s"] < 0.003
    conf = fly(**kw, overrides={"position_observer": {"vision_delay.initial": 0.04,
                                                      "vision_delay.enabled": False}}).metrics
    assert conf["vision_delay_s"] == pytest.approx(0.04) and conf["vision_delay_in_use"] is False
    assert est["rmse_m"] < 0.8 * conf["rmse_m"]


def test_fixes_stamped_at_capture_have_no_delay_behind_their_stamps(nominal_flight):
    m = nominal_flight.metrics
    assert m["vision_delay_true_s"] == 0.0
    assert m["vision_delay_s"] == 0.0 and m["vision_delay_in_use"] is False    # the configured 0 holds
