"""The in-process sim loop: deterministic by seed, picklable results and events, the fault hooks reach
the plant, and the flight stack's parameters are the nodes' (one loader)."""
import math
import pickle

import numpy as np
import pytest

from quad_bringup.flight_stack import load_params
from quad_bringup.sim_loop import Event, FlightResult, SimLoop, disturbance_events, make_sim


def test_load_params_nests_the_nodes_parameters_as_the_yaml_and_stack_give_them():
    vp, p = load_params("vicon", design="b2", l1=False)
    assert vp.mass > 0.0
    assert p["rate_controller"]["l1_enabled"] is False and p["rate_controller"]["design"] == "b2"
    assert p["rate_controller"]["supervisor"]["arm_max_pos_std"] == 0.05          # stack.yaml profile_params
    assert p["position_observer"]["observer"]["profile"] == "vicon"                # dotted key nested
    assert p["ahrs"]["ahrs"]["accel_compensation"] == "external"                   # vehicle yaml section
    assert p["simulator"]["vision_profile"] == "vicon"
    _, g = load_params("gps", overrides={"reference_model": {"omega": 1.2}})
    assert g["reference_model"]["omega"] == 1.2 and "ekf" in g and "position_observer" not in g


def test_events_reach_the_plant_and_pickle():
    vp, p = load_params("vicon")
    sim = make_sim(vp, p, seed=2)
    ev = [Event(0.0, "rotor_thrust", {"rotor": 2, "fraction": 0.5}), Event(0.0, "attach_mass", {"mass_kg": 0.1}),
          Event(0.0, "dropout", {"sensor": "vision", "duration_s": 1.0}),
          Event(0.0, "wind", {"mean": [1.0, 0.0, 0.0]})]
    for e in pickle.loads(pickle.dumps(ev)):
        e.apply(sim)
    assert sim._dyn.kn[1] == pytest.approx(0.5 * sim._dyn.kn[0])
    assert sim.attached_mass[0] == pytest.approx(0.1)
    assert sim.wind_ned[0] == pytest.approx(1.0)
    assert sim.vision.dropout_until == pytest.approx(sim.t + 1.0, abs=1e-6)
    assert sim.imu.dropout_until == -math.inf                # only the named sensor
    sim.reset()
    assert sim._dyn.kn[1] == pytest.approx(sim._dyn.kn[0]) and sim.attached_mass is None
    with pytest.raises(ValueError):
        Event(0.0, "meteor").apply(sim)
    kinds = [e.kind for e in disturbance_events("armmass", 10.0)]
    assert kinds == ["attach_mass", "release_mass"]
    with pytest.raises(ValueError):
        disturbance_events("tornado", 1.0)


def _run(seed):
    pytest.importorskip("quad_estimation.navigation")
    from quad_bringup.flight_stack import FlightStack
    vp, p = load_params("vicon", seed=seed)
    stack = FlightStack(vp, p, "vicon")
    loop = SimLoop(stack, make_sim(vp, p, seed), record_every=5)
    loop.run(10.0, until=lambda: stack.estimate is not None)
    for _ in range(50):                                 # the pre-arm checks settle (as fly() retries)
        ok, why = stack.arm()
        if ok:
            break
        loop.run(0.1)
    assert ok, why
    x, y, z = loop.sim.position()
    assert stack.set_goal((x, y, z - 0.5), 0.0)[0]
    loop.run(1.5)
    return loop


def test_sim_loop_is_deterministic_by_seed_and_lifts_off():
    a, b, c = _run(4), _run(4), _run(5)
    ra, rb, rc = (l.arrays()["r"] for l in (a, b, c))
    assert np.array_equal(ra, rb)                       # same seed: bit-identical
    assert not np.array_equal(ra, rc)                   # another seed: other noise
    assert -ra[-1, 2] > 0.2                             # climbing to the 0.5 m goal
    assert a.stack.following and a.stack.failsafe_events == 0
    m = a.metrics()
    assert m["max_tilt_deg"] < 10.0 and math.isfinite(m["rotor_max"]) and m["rotor_max"] <= 1.0
    arr = a.arrays()
    res = FlightResult(phases=[], mission_window=(0.0, 0.0), metrics=m, config={}, **arr)
    back = pickle.loads(pickle.dumps(res))
    assert np.array_equal(back.r, res.r) and back.metrics == res.metrics
