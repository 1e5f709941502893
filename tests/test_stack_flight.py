"""Topic-level integration tests: the real node executables, brought up by quad_bringup in lockstep,
fly through DDS; assertions are on what comes over the topics (ground truth from the simulator,
the reference from the reference model, rotor commands from the rate controller)."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

from quad_common import frames as F


def opts(**kw):
    d = dict(mission="hover", sensors="vicon", design="b2", l1="on", disturbance="none", speed=None,
             clock="lockstep", vehicle="hummingbird", altitude=1.0, laps=1.0, seed=1, overrides={})
    d.update(kw)
    return SimpleNamespace(**d)


@pytest.fixture
def flight(tmp_path, ros_env):
    from quad_bringup.fly import Flight

    made = []

    def make(restart=False, **kw):
        fl = Flight(opts(**kw), tmp_path / f"run{len(made)}", env=ros_env, record=False, restart=restart)
        made.append(fl)
        return fl.__enter__()
    yield make
    for fl in made:
        fl.close()


def takeoff_and_hover(fl, altitude, settle, window, timeout=8.0):
    """Take off to ``altitude``, wait ``settle`` sim s, hover ``window`` sim s:
    (hover point ENU, RMS error, max error, window start)."""
    hover = fl.takeoff(altitude, timeout=timeout)
    fl.spin_sim(settle)
    t0 = fl.now()
    fl.spin_sim(window)
    rms, mx = hover_error(fl, t0, fl.now(), hover)
    return hover, rms, mx, t0


def hover_error(fl, t0, t1, hover_enu):
    tr = fl.log.arrays()["truth"]
    sel = (tr[:, 0] >= t0) & (tr[:, 0] <= t1)
    e = np.linalg.norm(tr[sel, 1:4] - np.asarray(hover_enu), axis=1)
    return float(np.sqrt(np.mean(e ** 2))), float(e.max())


def test_vicon_hover_figure8_and_observer_loss(flight):
    """VICON profile: hover, a figure-eight at 3 m/s, then the position observer is killed:
    the rate controller falls back (level hover, controlled descent) and the vehicle lands softly."""
    from quad_bringup import missions

    fl = flight(sensors="vicon")
    hover, rms, mx, t0 = takeoff_and_hover(fl, 1.0, 2.0, 4.0, timeout=8.0)
    print(f"hover rms {rms * 1000:.1f} mm, max {mx * 1000:.1f} mm")
    assert rms < 0.01, rms          # the 1 cm (3.6-5.1 mm measured)
    traj = missions.make_trajectory("figure8", F.enu_to_ned(hover), speed=3.0)
    a, b = fl.fly_trajectory(traj, tail=1.0)
    m = fl.log.metrics(a, b)
    print(f"figure-eight 3 m/s: rmse {m['rmse_m'] * 100:.1f} cm, max {m['max_err_m'] * 100:.1f} cm")
    # the 5 cm: 2.4 cm measured since the missions stay in the VICON volume (3.2-5.4 cm before,
    # when the figure-eight left it at north +-2 m and the observer dead-reckoned at each end)
    assert m["rmse_m"] < 0.05 and not m["rotor_nan"]
    # kill the estimate: no more odom -> no inner commands -> supervisor fallback and descent
    fl.allow_dead = True
    fl.stack.group.kill("position_observer")
    fl.spin_sim(8.0)
    tr = fl.log.arrays()["truth"]
    after = tr[tr[:, 0] > b]
    assert after[-1, 3] < 0.15, "vehicle did not come down after losing the estimate"
    vz = after[:, 6]
    assert vz.min() > -1.5, f"hit the ground too fast: {vz.min():.2f} m/s"
    assert np.abs(after[:, 1:3] - after[0, 1:3]).max() < 1.5, "drifted away while descending"


def test_arm_mass_rejected_better_with_l1(flight):
    """Thesis §7.3: 180 g under a motor during a circle; L1 on keeps the position error smaller."""
    from quad_bringup import missions

    results = {}
    for l1 in ("on", "off"):
        fl = flight(sensors="vicon", l1=l1)
        hover = fl.takeoff(1.0, timeout=8.0)
        fl.spin_sim(1.0)
        traj = missions.make_trajectory("circle", F.enu_to_ned(hover), speed=1.0)
        fl.schedule(fl.now() + 0.5, lambda fl=fl: fl.sim_command("attach_mass", [0.18, 1]))
        a, b = fl.fly_trajectory(traj, tail=1.0)
        results[l1] = fl.log.metrics(a + 1.0, b)["rmse_m"]
        fl.close()
    print(f"arm mass: rmse L1 on {results['on'] * 100:.1f} cm, off {results['off'] * 100:.1f} cm")
    assert results["on"] < 0.7 * results["off"], results


def test_webcam_profile(flight):
    fl = flight(sensors="webcam")
    hover, rms, mx, t0 = takeoff_and_hover(fl, 1.0, 2.0, 4.0, timeout=10.0)
    print(f"webcam hover rms {rms * 100:.1f} cm, max {mx * 100:.1f} cm")
    assert rms < 0.15


def test_gps_profile_with_ekf(flight):
    fl = flight(sensors="gps")
    hover, rms, mx, t0 = takeoff_and_hover(fl, 2.0, 4.0, 4.0, timeout=12.0)
    tr = fl.log.arrays()["truth"]
    sel = (tr[:, 0] >= t0) & (tr[:, 0] <= fl.now())
    d = tr[sel, 1:4] - np.asarray(hover)
    h_rms = float(np.sqrt(np.mean(d[:, 0] ** 2 + d[:, 1] ** 2)))
    v_rms = float(np.sqrt(np.mean(d[:, 2] ** 2)))
    q = tr[sel, 7:11]                                                    # ENU <- FLU, w x y z
    tilt = np.degrees(np.arccos(np.clip(1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2), -1.0, 1.0)))
    speed = np.linalg.norm(tr[sel, 4:7], axis=1)
    print(f"GPS hover rms {rms:.2f} m (horizontal {h_rms:.2f}, vertical {v_rms:.2f}), max {mx:.2f} m; "
          f"tilt max {tilt.max():.1f} deg, speed max {speed.max():.2f} m/s")
    # a calm hover on the EKF: it swung by 10-32 deg at up to 1.6 m/s while the GPS velocity was not fused
    # (fix and velocity not paired); 1-4 deg and 0.5 m/s once it is
    assert tilt.max() < 8.0 and speed.max() < 1.0, (tilt.max(), speed.max())
    # The simulated GPS has a slowly varying error of 2 m per horizontal axis (a 2.4 m CEP receiver,
    # "3-5 m" at 95 %, thesis §8.2; correlation time 30 s). The EKF starts on the take-off pad at the world
    # origin (init_pos_std 0.5 m in config/), so the error at power-up is observable and estimated by its
    # Gauss-Markov states; it stays known for a time of the order of the correlation time (this window
    # ends ~15 s after start: 0.15-0.29 m measured). Long after, the unobservable part grows to the
    # receiver's own error (2.8 m RMS horizontally) and no estimator can do better than that.
    assert rms < 2.5 and v_rms < 0.5, (rms, h_rms, v_rms)


def test_goal_outside_volume_refused_ahrs_restart_recovers_and_lost_setpoints_land(flight):
    """A goal outside the capture volume is refused. The AHRS is killed in hover and restarted by the
    bring-up: the vehicle falls back, recovers and is back at the hover point (in-air restart). Then the
    setpoints stop (the reference model is stopped): the vehicle hovers at the last reference, lands after
    land_after (5 s) at the same place and the position controller has the rate loop disarm it."""
    # the restart takes wall time (process start, imports, DDS discovery: 2-4 s) while lockstep sim time runs
    # at the stack's pace, so how much sim time it costs depends on the machine's load: a longer fallback
    # hover than config's 3 s keeps this a test of the recovery, not of the load
    fl = flight(sensors="vicon", restart=True, overrides={"rate_controller": {"supervisor.fallback_hover_time": 8.0}})
    fl.spin_sim(30.0, until=lambda: fl.last_odom is not None)
    fl.goal(0.0, 0.0, 500.0)       # 500 m up: outside the capture volume
    fl.spin_sim(0.5)
    log = fl.stack.group.nodes["reference_model"].log_text()
    assert "refused" in log and "capture volume" in log
    fl.allow_dead = True
    hover = fl.takeoff(1.0, timeout=8.0)
    fl.spin_sim(1.0)
    g = fl.stack.group
    t_k, r0 = fl.now(), g.nodes["ahrs"].restarts
    g.kill("ahrs")
    fl.spin_sim(8.0)
    end = fl.log.landing(t_k, hover)
    tr = fl.log.arrays()["truth"]
    z_min = float(tr[tr[:, 0] >= t_k, 3].min())
    print(f"AHRS killed and restarted: {end}, lowest {z_min:.3f} m")
    assert g.nodes["ahrs"].restarts > r0 and "in-air restart" in g.nodes["ahrs"].log_text()
    assert end["max_xy_dev_m"] < 0.5 and z_min > 0.5          # fell back, never came down
    assert fl.near(hover, 0.1, 0.2)                            # recovered: back at the hover point
    fl.spin_sim(1.0)
    t_s = fl.now()
    fl.stack.group.stop("reference_model")
    fl.spin_sim(4.5)
    rms, mx = hover_error(fl, t_s, fl.now(), hover)
    fl.spin_sim(9.0)
    end = fl.log.landing(t_s, hover)
    print(f"setpoints stop: hold max {mx * 1000:.1f} mm; then {end}")
    assert mx < 0.05                                   # held where it was
    assert end["landed"] and end["land_xy_m"] < 0.1     # on the ground, at rest, below the hover point
    assert end["touchdown_mps"] is not None and end["touchdown_mps"] < 0.6
    assert end["rotors_stopped"]                        # disarmed
    assert "setpoints: landed without reference" in fl.stack.group.nodes["position_controller"].log_text()


def test_realtime_clock_hover(flight):
    # wall-clock paced at 0.3x real time: the whole stack at 1 kHz on 2 shared cores keeps up with that
    fl = flight(sensors="vicon", clock="realtime", overrides={"simulator": {"speed": 0.3}})
    hover, rms, mx, t0 = takeoff_and_hover(fl, 1.0, 1.0, 3.0, timeout=8.0)
    print(f"realtime hover rms {rms * 1000:.1f} mm")
    assert rms < 0.25          # real time depends on the machine's load (34-154 mm measured here)


def test_composed_stack_hovers_and_steps(flight):
    """--compose all: the six estimation/control nodes in one container process (quad_bringup.container),
    configured exactly as the stand-alone executables; the simulator apart. Same hover bound as the
    separate-process stack, and a 2 m step east is flown (within 5 cm of the goal 4 s after the step)."""
    from quad_bringup import missions

    fl = flight(sensors="vicon", compose=["all"])
    assert sorted(fl.stack.group.nodes) == ["container", "simulator"]
    hover, rms, mx, t0 = takeoff_and_hover(fl, 1.0, 2.0, 3.0, timeout=8.0)
    print(f"composed hover rms {rms * 1000:.1f} mm, max {mx * 1000:.1f} mm")
    assert rms < 0.01, rms
    traj = missions.make_trajectory("step", F.enu_to_ned(hover))
    a, b = fl.fly_trajectory(traj, tail=0.0)
    goal = np.asarray(hover) + np.array([2.0, 0.0, 0.0])        # east in map ENU
    err, _ = hover_error(fl, a + 5.0, b, goal)
    print(f"composed step: rms error after settling {err * 100:.1f} cm")
    assert err < 0.05, err


def test_whole_stack_with_the_simulator_in_one_process_flies(flight):
    """--compose simulator all: the plant composed with the stack (the fastest lockstep layout). The
    simulator sets the members' clocks directly (node_base.share_sim_clock) and the endless lockstep chain
    yields to the executor (intra_process MAX_DRAIN_S), so arming (a service) and the flight work: the
    same hover bound, and the status topics still reach this test's process over DDS."""
    fl = flight(sensors="vicon", compose=["simulator", "all"])
    assert sorted(fl.stack.group.nodes) == ["container"]
    hover, rms, mx, t0 = takeoff_and_hover(fl, 1.0, 2.0, 3.0, timeout=8.0)
    print(f"whole stack in one process: hover rms {rms * 1000:.1f} mm, max {mx * 1000:.1f} mm")
    assert rms < 0.01, rms
