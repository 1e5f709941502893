"""EstimatorStatus filling from a core's EstimatorHealth (one place for all three estimator nodes)."""
from __future__ import annotations

import math

from quad_common.timeutil import fill_stamp
from quad_interfaces.msg import EstimatorStatus

from .health import HEALTH_CODES


def fill_status(msg: EstimatorStatus, name: str, health, t: float, pos_std: float = 0.0, att_std: float = 0.0,
                aiding=()) -> EstimatorStatus:
    fill_stamp(msg.header.stamp, max(t, 0.0))
    msg.estimator = name
    msg.health = HEALTH_CODES.get(health.status, 3)
    names, innov, nis = [], [], []
    for sensor, vals in health.innovation.items():
        for i, v in enumerate(vals):
            names.append(f"{sensor}_{i}")
            innov.append(float(v) if math.isfinite(v) else 0.0)
            n = health.nis.get(sensor, float("nan"))
            nis.append(float(n) if math.isfinite(n) else -1.0)
    msg.innovation_names, msg.innovations, msg.normalized_innovations = names, innov, nis
    for k, v in health.msg_counts().items():
        setattr(msg, k, int(v))
    msg.position_std = float(pos_std) if math.isfinite(pos_std) else -1.0
    msg.attitude_std = float(att_std) if math.isfinite(att_std) else -1.0
    ages = [health.age(s, t) for s in aiding]
    age = min(ages) if ages else 0.0
    msg.last_aiding_age = float(age) if math.isfinite(age) else -1.0
    return msg


def health_diagnostics(health, started: bool) -> dict:
    """/diagnostics key/values of an estimator node (level, message, counters)."""
    return {"_level": 0 if health.status == "OK" else 1, "_message": health.status, "started": started,
            **{f"counts.{k}": v for k, v in health.msg_counts().items()}}


class StatusTail:
    """What every estimator node does after a sample: log the core's start-up / re-alignment events and
    publish its EstimatorStatus at ``status_rate``, and its /diagnostics. ``node``: the QuadNode (its logger,
    ``reject``, ``create_publisher``); ``est``: the navigation core (``events``, ``take_events``,
    ``started``); ``core``: its filter (``health``, ``refresh_health``)."""

    def __init__(self, node, name: str, est, core, status_rate: float, aiding=()):
        from quad_common.node_base import QOS_CONTROL, new_message

        self.node, self.name, self.est, self.core, self.aiding = node, name, est, core, tuple(aiding)
        self.pub = node.create_publisher(EstimatorStatus, f"{name}/status", QOS_CONTROL)
        self.msg = new_message(EstimatorStatus)
        self.period = 1.0 / status_rate          # status_rate >= 0.1 Hz (its ParamSpec)
        self.t_last = -math.inf

    def events(self) -> None:
        """Log the core's events (start-up, calibration, re-alignment) as they happen."""
        est = self.est
        if est.events:
            for ev in est.take_events():
                self.node.get_logger().info(ev)

    def status(self, t: float, aiding=None, **fields) -> None:
        """Publish the EstimatorStatus at ``t`` if one is due (``fields``: pos_std, att_std; ``aiding``: the
        aiding sensors now, default the constructor's)."""
        if t - self.t_last < self.period:
            return
        self.t_last = t
        self.core.refresh_health()
        fill_status(self.msg, self.name, self.core.health, t, aiding=self.aiding if aiding is None else aiding,
                    **fields)
        self.pub.publish(self.msg)

    def diagnostics(self) -> dict:
        return health_diagnostics(self.core.health, self.est.started)
