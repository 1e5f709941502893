"""The flat-output controller adapter: frames and rotor mapping against rotorpy's conventions, and the
default flight core flying rotorpy's own plant through rotorpy's controller interface."""
import math

import numpy as np
import pytest

from quad_bringup.adapters import FlatOutputController, body_map, vehicle_from_params

rotorpy = pytest.importorskip("rotorpy")


def _qp():
    from quad_sim.rotorpy_crosscheck import rotorpy_params
    return rotorpy_params()


def test_vehicle_and_body_map_match_the_rotorpy_crosscheck():
    from quad_sim.rotorpy_crosscheck import P, vehicle_from_rotorpy
    qp = _qp()
    vp, off, order = vehicle_from_params(qp)
    ref = vehicle_from_rotorpy(qp)
    assert order == [0, 1, 2, 3] and vp.rotor_layout == "x"
    assert np.allclose(vp.inertia, ref.inertia) and np.allclose(vp.drag_linear, ref.drag_linear)
    assert vp.k_n == pytest.approx(ref.k_n) and vp.k_m == pytest.approx(ref.k_m)
    c = FlatOutputController(qp)
    w = np.array([0.3, -0.2, 0.7])
    assert np.allclose(c._body_in(w), P @ w)             # the cross-check's body permutation
    assert np.allclose(c._body_out(c._body_in(w)), w)
    from scipy.spatial.transform import Rotation
    q = Rotation.from_euler("xyz", [0.2, -0.1, 0.4]).as_quat()
    nav = c._state_in(0.0, {"x": np.zeros(3), "v": np.zeros(3), "q": q, "w": w})
    q_exp = np.r_[q[3], P @ q[:3]]
    assert np.allclose(nav.q, q_exp * np.sign(q_exp[0] * nav.q[0]))
    # a plus layout with the first rotor on the left is found as well, with its rotor order
    plus = {"r1": [0.0, 0.2, 0.0], "r2": [0.2, 0.0, 0.0], "r3": [0.0, -0.2, 0.0], "r4": [-0.2, 0.0, 0.0]}
    off, layout, order = body_map(plus, [1, -1, 1, -1])
    assert layout == "plus" and sorted(order) == [0, 1, 2, 3]
    with pytest.raises(ValueError):
        body_map({"a": [0.1, 0.05, 0], "b": [0.2, 0, 0], "c": [0, 0.3, 0], "d": [-0.1, 0, 0]}, [1, -1, 1, -1])


def test_default_core_flies_a_rotorpy_circle():
    from rotorpy.trajectories.circular_traj import ThreeDCircularTraj
    from rotorpy.vehicles.multirotor import Multirotor
    qp = _qp()
    traj = ThreeDCircularTraj(center=np.array([0.0, 0.0, 1.0]), radius=np.array([1.0, 1.0, 0.0]),
                              freq=np.array([0.2, 0.2, 0.0]))
    veh = Multirotor(qp, control_abstraction="cmd_motor_speeds", aero=True, enable_ground=False,
                     integrator_kwargs={"method": "RK23", "first_step": 0.001})
    flat0 = traj.update(0.0)
    w_h = math.sqrt(qp["mass"] * 9.81 / (4 * qp["k_eta"]))
    s = {"x": np.array(flat0["x"], dtype=float), "v": np.array(flat0["x_dot"], dtype=float),
         "q": np.array([0.0, 0.0, 0.0, 1.0]), "w": np.zeros(3), "wind": np.zeros(3), "rotor_speeds": np.full(4, w_h)}
    ctrl = FlatOutputController(qp)
    err, err_ref = [], []
    dt = 0.001
    for k in range(3000):
        t = k * dt
        flat = traj.update(t)
        u = ctrl.update(t, s, flat)
        assert np.all(np.isfinite(u["cmd_motor_speeds"]))
        assert np.all(u["cmd_motor_speeds"] >= 0.0) and np.all(u["cmd_motor_speeds"] <= qp["rotor_speed_max"] + 1e-6)
        s = veh.step(s, {"cmd_motor_speeds": u["cmd_motor_speeds"]}, dt)
        if t > 1.5:
            err.append(np.linalg.norm(s["x"] - traj.update(t + dt)["x"]))
            r_ref = ctrl.outer.reference.ref.r                 # what the core tracks (NED)
            from quad_common import frames as F
            err_ref.append(np.linalg.norm(F.enu_to_ned(s["x"]) - r_ref))
    assert ctrl.inner.following, ctrl.inner.status()["reason"]
    # a few mm against the reference-model output and against the raw circle alike: the circle is fed to the
    # model as a trajectory with its full feed-forward (no lag of the 4th-order model)
    assert max(err_ref) < 0.01, max(err_ref)
    assert max(err) < 0.01, max(err)


def test_the_start_keeps_the_thrust_the_vehicle_has():
    """The core starts (at the second call, the first with a measured specific force) from the thrust of the
    state's rotor speeds (k_n (omega/omega_max)^2 per rotor), else from the flat output's m |a - g|: a start on
    a turning trajectory from the hover thrust dropped the thrust by a third at the hand-over and put the rotors
    at a limit."""
    qp = _qp()
    k_eta, m = qp["k_eta"], qp["mass"]
    w = math.sqrt(1.3 * m * 9.81 / (4 * k_eta))            # 1.3 g of thrust, as on a turn
    state = {"x": np.zeros(3), "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]), "w": np.zeros(3),
             "wind": np.zeros(3), "rotor_speeds": np.full(4, w)}
    flat = {"x": np.zeros(3), "x_dot": np.zeros(3), "x_ddot": np.zeros(3), "yaw": 0.0}
    ctrl = FlatOutputController(qp)
    u = ctrl.update(0.0, state, flat)
    assert np.allclose(u["cmd_motor_speeds"], w)             # first call: the rotors held
    ctrl.update(0.001, state, flat)
    assert ctrl.outer.position.ctrl.thrust_cmd == pytest.approx(1.3 * m * 9.81, rel=1e-6)
    # no rotor speeds: the flat output's thrust (here 0.5 g sideways on top of hover), held evenly first
    ctrl = FlatOutputController(qp)
    state.pop("rotor_speeds")
    flat = dict(flat, x_ddot=np.array([4.905, 0.0, 0.0]))
    u = ctrl.update(0.0, state, flat)
    assert np.allclose(u["cmd_moment"], 0.0) and np.ptp(u["cmd_motor_speeds"]) == 0.0
    assert u["cmd_thrust"] == pytest.approx(m * math.hypot(9.81, 4.905), rel=1e-6)
    ctrl.update(0.001, state, flat)
    assert ctrl.outer.position.ctrl.thrust_cmd == pytest.approx(m * math.hypot(9.81, 4.905), rel=1e-6)


def test_the_first_command_uses_a_measured_specific_force():
    """Started in trim on rotorpy's lissajous (4.5 m/s, drag 2 m/s^2 along the path), the first command is made
    with the specific force of the first step (finite difference of the velocity), not with a guess along body z
    that misses the drag: with it, the acceleration feedback put a rotor at zero on the first sample (default
    gains) and took a faster accepted design 30 cm off the path."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "bench"))
    import peer_rotorpy as pr
    from rotorpy.vehicles.multirotor import Multirotor
    qp = _qp()
    rp = pr.rotorpy_trajectory("lissajous")
    for variant in ("direct", "direct@2"):
        ctrl = pr.ours_controller(qp, variant)
        veh = Multirotor(qp, control_abstraction="cmd_motor_speeds", aero=True, enable_ground=False,
                         integrator_kwargs={"method": "RK23", "first_step": 0.001})
        s = pr.initial_state(rp.update(0.0), qp, np.zeros(3), "trim")
        worst, n_min = 0.0, 1.0
        for k in range(300):
            t = k * 0.001
            flat = rp.update(t)
            u = ctrl.update(t, s, flat)
            if k > 0:
                n_min = min(n_min, float(np.min(u["cmd_motor_speeds"])) / qp["rotor_speed_max"])
            s = veh.step(s, {"cmd_motor_speeds": u["cmd_motor_speeds"]}, 0.001)
            worst = max(worst, float(np.linalg.norm(s["x"] - rp.update(t + 0.001)["x"])))
        assert worst < 0.005, (variant, worst)
        assert n_min > 0.05, (variant, n_min)


def test_the_default_stack_follows_from_its_first_command():
    """With the reference model (the default), the design flies from the core's first step: the model's initial
    state is its first reference, so the supervisor's level-hover fallback (which levels a vehicle started tilted
    on a turn with full authority) never flies. Started in trim on rotorpy's 0.3 Hz circle (36 deg of bank)."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "bench"))
    import peer_rotorpy as pr
    qp = _qp()
    rp = pr.rotorpy_trajectory("circle_0.3")
    s = pr.initial_state(rp.update(0.0), qp, np.zeros(3), "trim")
    from rotorpy.vehicles.multirotor import Multirotor
    veh = Multirotor(qp, control_abstraction="cmd_motor_speeds", aero=True, enable_ground=False,
                     integrator_kwargs={"method": "RK23", "first_step": 0.001})
    ctrl = pr.ours_controller(qp, "ref")
    hold = ctrl.update(0.0, s, rp.update(0.0))["cmd_motor_speeds"]
    s = veh.step(s, {"cmd_motor_speeds": hold}, 0.001)
    u = ctrl.update(0.001, s, rp.update(0.001))
    assert ctrl.inner.following, ctrl.inner.status()["reason"]
    # no kick: every rotor within 10 % of the speed it holds (the fallback put one at 8 % and another at 55 %)
    assert np.max(np.abs(u["cmd_motor_speeds"] - hold)) < 0.1 * qp["rotor_speed_max"]
