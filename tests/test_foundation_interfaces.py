"""Every custom message and service type crosses a process boundary intact."""
import subprocess
import textwrap

import sys

PYTHON = sys.executable

PUBLISHER = textwrap.dedent('''
    import time, rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    import quad_interfaces.msg as M
    rclpy.init()
    n = rclpy.create_node("iface_pub")
    q = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    msgs = {}
    m = M.RotorCommand(); m.header.frame_id = "base_link"; m.n = [0.1, 0.2, 0.3, 0.4]; m.thrust = 4.9
    m.moment.x = 0.01; m.armed = True; msgs["rotor"] = m
    m = M.ReferenceState(); m.header.frame_id = "map"; m.position.x = 1.5; m.snap.z = -400.0; m.yaw = 0.25
    m.saturated = True; msgs["ref"] = m
    m = M.InnerLoopCommand(); m.mode = M.InnerLoopCommand.MODE_GRAVITY; m.gravity.x = -1.0; m.thrust = 5.0
    m.orientation.w = 1.0; msgs["inner"] = m
    m = M.ControllerStatus(); m.design = "b2"; m.state = M.ControllerStatus.STATE_ARMED; m.l1_estimate.x = 2.0
    m.sat_yaw = True; msgs["ctrl"] = m
    m = M.EstimatorStatus(); m.estimator = "ekf"; m.health = M.EstimatorStatus.HEALTH_COASTING
    m.innovation_names = ["gps_n", "baro"]; m.innovations = [0.5, -0.1]; m.rejected_gate = 7; msgs["est"] = m
    pubs = {k: n.create_publisher(type(v), "iface/" + k, q) for k, v in msgs.items()}
    end = time.time() + 20
    try:
        while time.time() < end:
            for k, p in pubs.items():
                p.publish(msgs[k])
            rclpy.spin_once(n, timeout_sec=0.05)
    except Exception:
        pass
''')


def test_custom_messages_cross_process(probe, ros_env):
    import quad_interfaces.msg as M
    from quad_common.node_base import QOS_CONTROL

    bufs = {k: probe.subscribe("iface/" + k, t, QOS_CONTROL) for k, t in
            [("rotor", M.RotorCommand), ("ref", M.ReferenceState), ("inner", M.InnerLoopCommand),
             ("ctrl", M.ControllerStatus), ("est", M.EstimatorStatus)]}
    proc = subprocess.Popen([PYTHON, "-c", PUBLISHER], env=ros_env)
    try:
        assert probe.spin_until(lambda: all(bufs.values()), 20.0), {k: len(v) for k, v in bufs.items()}
    finally:
        proc.terminate()
        proc.wait(10)
    r, ref, inner, ctrl, est = (bufs[k][-1] for k in ("rotor", "ref", "inner", "ctrl", "est"))
    assert list(r.n) == [0.1, 0.2, 0.3, 0.4] and r.thrust == 4.9 and r.armed and r.header.frame_id == "base_link"
    assert ref.position.x == 1.5 and ref.snap.z == -400.0 and ref.yaw == 0.25 and ref.saturated
    assert inner.mode == M.InnerLoopCommand.MODE_GRAVITY and inner.gravity.x == -1.0 and inner.orientation.w == 1.0
    assert ctrl.design == "b2" and ctrl.l1_estimate.x == 2.0 and ctrl.sat_yaw
    assert est.innovation_names == ["gps_n", "baro"] and list(est.innovations) == [0.5, -0.1] and est.rejected_gate == 7


def test_sim_command_service_types():
    from quad_interfaces.srv import SimCommand

    req = SimCommand.Request(command="attach_mass", values=[0.18, 1.0])
    assert req.command == "attach_mass" and list(req.values) == [0.18, 1.0]
    assert SimCommand.Response(success=True, message="ok").success
