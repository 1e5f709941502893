"""The simulator's lockstep protocol through real topics: it advances one IMU period per answered
sample, waits while no answer comes (up to the timeout), and rejects invalid rotor commands."""
from sensor_msgs.msg import Imu

from quad_interfaces.msg import RotorCommand


def _t(stamp):
    return stamp.sec + stamp.nanosec * 1e-9


def test_lockstep_advances_only_when_answered(group, probe):
    group.start("simulator", "quad_sim", "simulator", params_file="config/hummingbird.yaml",
                params={"clock_mode": "lockstep", "lockstep_window": 1, "lockstep_sync_inner": False,
                        "lockstep_timeout": 3.0})
    imu = probe.subscribe("imu/data_raw", Imu)
    pub = probe.publisher("rotor_cmd", RotorCommand)
    assert probe.wait_for_node("simulator", 30.0)
    assert probe.spin_until(lambda: len(imu) > 5, 30.0), "no IMU in the pre-command real-time phase"
    assert probe.wait_for_subscriber(pub, 10.0)

    def answer(stamp, n=0.0):
        m = RotorCommand()
        m.header.stamp = stamp
        m.n = [n] * 4
        m.armed = False
        pub.publish(m)

    # first answer switches the simulator to lockstep
    answer(imu[-1].header.stamp)
    probe.spin_for(0.3)
    answer(imu[-1].header.stamp)
    probe.spin_for(0.2)
    # silence: at most one more sample appears within 1 s (timeout is 3 s)
    n0, t0 = len(imu), _t(imu[-1].header.stamp)
    probe.spin_for(1.0)
    assert len(imu) - n0 <= 1, f"simulator ran on without answers: {len(imu) - n0} samples"
    # answer every sample for a while: one IMU period per answer
    answered = 0
    last = None
    for _ in range(400):
        if imu[-1].header.stamp != last:
            last = imu[-1].header.stamp
            answer(last)
            answered += 1
        probe.spin_until(lambda: imu[-1].header.stamp != last, 1.0, step=0.002)
    dt_sim = _t(imu[-1].header.stamp) - t0
    assert answered > 50
    assert abs(dt_sim - answered * 0.001) < 0.0035, (dt_sim, answered)
    # an invalid command (NaN, out of range) is rejected and does not advance the simulator
    n1 = len(imu)
    m = RotorCommand()
    m.header.stamp = imu[-1].header.stamp
    m.n = [float("nan"), 0.5, 0.5, 0.5]
    pub.publish(m)
    m2 = RotorCommand()
    m2.header.stamp = imu[-1].header.stamp
    m2.n = [1.5, 0.5, 0.5, 0.5]
    pub.publish(m2)
    probe.spin_for(0.5)
    assert len(imu) - n1 <= 1
    assert group.nodes["simulator"].running()
    assert "rejected rotor_cmd" in group.nodes["simulator"].log_text()
