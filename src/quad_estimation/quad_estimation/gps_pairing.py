"""Pairing of a GPS position fix with the GPS velocity of the same epoch (pure, no ROS).

A receiver driver publishes the fix (sensor_msgs/NavSatFix) and the velocity (TwistStamped) as two
messages with the same capture stamp, in either order (the simulator sends the fix first, the
MAVLink bridge splits GPS_RAW_INT into both). The EKF fuses them jointly (position and velocity in one
6-dof update, thesis §4.2.3, §8.2), so whichever arrives first waits for its partner:

* fix first: held until the velocity with its stamp arrives (then fused jointly), or until
  ``wait_s`` of filter time has passed (then fused alone, position only);
* velocity first: kept; the fix with its stamp picks it up at once;
* a velocity whose fix never comes is replaced by the next one (the core has no velocity-only update).

Before this the node paired a fix only with an *earlier* velocity: with the fix sent first every fix
was fused without its velocity, and the closed-loop GPS hover swung by 10-20 deg on position jumps.
"""
from __future__ import annotations

import math

#: stamps closer than this are the same epoch (s)
SAME_EPOCH_S = 1e-3


class GpsPairer:
    """``offer_fix`` / ``offer_vel`` / ``poll`` return a list of ``(fix, v_ned or None)`` ready to fuse,
    ``fix`` being whatever the caller passed (its capture stamp first: ``fix[0]``)."""

    def __init__(self, wait_s: float = 0.02):
        self.wait_s = float(wait_s)
        self._fix = None          # (fix, filter time when it arrived)
        self._vel = None          # (t_capture, v_ned)
        self.paired = 0
        self.alone = 0

    @property
    def waiting(self) -> bool:
        """A fix is held for its velocity (the caller then polls on each IMU sample)."""
        return self._fix is not None

    def _take_vel(self, t_fix: float):
        if self._vel is not None and abs(self._vel[0] - t_fix) < SAME_EPOCH_S:
            v = self._vel[1]
            self._vel = None
            return v
        return None

    def offer_fix(self, fix, t_now: float) -> list:
        """A fix arrived at filter time ``t_now``. A fix still waiting is fused alone first."""
        out = self._flush()
        v = self._take_vel(fix[0])
        if v is not None:
            self.paired += 1
            out.append((fix, v))
        else:
            self._fix = (fix, float(t_now) if math.isfinite(t_now) else -math.inf)
        return out

    def offer_vel(self, t_capture: float, v_ned) -> list:
        self._vel = (float(t_capture), v_ned)
        if self._fix is not None:
            v = self._take_vel(self._fix[0][0])
            if v is not None:
                fix = self._fix[0]
                self._fix = None
                self.paired += 1
                return [(fix, v)]
        return []

    def poll(self, t_now: float) -> list:
        """Call on every IMU sample: a fix that waited ``wait_s`` is fused without velocity."""
        if self._fix is not None and t_now - self._fix[1] >= self.wait_s:
            return self._flush()
        return []

    def _flush(self) -> list:
        if self._fix is None:
            return []
        fix = self._fix[0]
        self._fix = None
        self.alone += 1
        return [(fix, None)]
