"""`mavlink_test_responder`: a minimal stand-in for the stack's rate controller, for the MAVLink
round-trip tests and bench/mavlink.py when the lead's ``rate_controller`` node is not there.

It answers every IMU sample on ``imu/data_raw`` with a command stamped with that sample's time
(the RotorCommand convention), so the bridge can map it back to the vehicle's IMU message:

* ``mode: motors`` -- RotorCommand on ``rotor_cmd`` from the flight core's inner loop
  (``quad_control.inner_loop.InnerLoop``, armed at the first sample) holding zero rates at ``thrust`` (N);
* ``mode: rates``  -- InnerLoopCommand (MODE_RATES, zero rates, ``thrust``) on ``inner_cmd``
  for every ``decimation``-th sample (a position loop runs slower than the IMU).

It does not fly anything on purpose (zero-rate hold at a fixed thrust); ``thrust`` 0 means the
vehicle's hover thrust.
"""
from __future__ import annotations

import numpy as np
from sensor_msgs.msg import Imu

from quad_common import msg_conv as C

from quad_common.node_base import QOS_CONTROL, QOS_LATEST, QuadNode, new_message, run_node
from quad_common.params import ParamSpec
from quad_common.timeutil import copy_stamp, stamp_to_sec
from quad_common.types import MODE_RATES, ImuSample, InnerCommand
from quad_control.inner_loop import InnerLoop
from quad_interfaces.msg import InnerLoopCommand, RotorCommand

PARAMS = [
    ParamSpec("mode", "motors", "answer with RotorCommand (motors) or InnerLoopCommand (rates)",
              choices=("motors", "rates")),
    ParamSpec("thrust", 0.0, "thrust demand (N), 0 = hover thrust", 0.0, 100.0),
    ParamSpec("decimation", 1, "answer every k-th IMU sample", 1, 1000),
]


class ResponderNode(QuadNode):
    def __init__(self, **kw):
        super().__init__("mavlink_test_responder", PARAMS, **kw)
        self.thrust = self.cfg["thrust"] or self.vehicle.hover_thrust
        self.inner = InnerLoop(self.vehicle)
        self.hold = InnerCommand(mode=MODE_RATES, thrust=self.thrust)
        self.k = 0
        self.imu_rx = 0
        self.last_t = None
        if self.cfg["mode"] == "motors":
            self.pub = self.create_publisher(RotorCommand, "rotor_cmd", QOS_CONTROL)
            self.out = new_message(RotorCommand)
        else:
            self.pub = self.create_publisher(InnerLoopCommand, "inner_cmd", QOS_CONTROL)
            self.out = new_message(InnerLoopCommand)
            self.cmd = InnerCommand(mode=MODE_RATES, thrust=self.thrust)
        # newest sample only: a responder that falls behind answers the latest IMU, never a queue
        self.create_subscription(Imu, "imu/data_raw", self._on_imu, QOS_LATEST)

    def _on_imu(self, msg: Imu) -> None:
        self.imu_rx += 1
        r = C.imu_from_msg(msg)
        if r is None:
            self.reject("imu/data_raw", "invalid")
            return
        t, gyro, acc, _q = r
        self.last_t = t
        self.k += 1
        if self.k < self.cfg["decimation"]:
            return
        self.k = 0
        out = self.out
        copy_stamp(out.header.stamp, msg.header.stamp)
        out.header.frame_id = C.BODY_FRAME
        if self.cfg["mode"] == "motors":
            inner = self.inner
            inner.feed_command(self.hold, t)          # the command is always fresh: a zero-rate hold
            res = inner.step(ImuSample(t, np.asarray(gyro, dtype=float), np.asarray(acc, dtype=float)))
            if not inner.flying:
                inner.arm(t)                          # (needs one IMU sample: arms from the second on)
            out.n = [float(x) for x in np.clip(res.n, 0.0, 1.0)]
            out.thrust = float(res.thrust)
            out.armed = True
        else:
            self.cmd.t = stamp_to_sec(msg.header.stamp)
            C.inner_to_msg(out, self.cmd)
            copy_stamp(out.header.stamp, msg.header.stamp)
        self.pub.publish(out)

    def diagnostics(self) -> dict:
        return {"imu_rx": self.imu_rx, "mode": self.cfg["mode"]}


def main(args=None):
    raise SystemExit(run_node(ResponderNode, args))


if __name__ == "__main__":
    main()
