"""The one time module: ROS stamps <-> float seconds, and sim-time helpers."""
from __future__ import annotations

import math

NS = 1_000_000_000


def stamp_to_sec(stamp) -> float:
    """builtin_interfaces/Time (or anything with sec/nanosec) -> float seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def sec_to_stamp_fields(t: float):
    """Float seconds -> (sec, nanosec) with 0 <= nanosec < 1e9; raises on non-finite or negative."""
    if not math.isfinite(t) or t < 0.0:
        raise ValueError(f"invalid time {t!r}")
    ns = int(round(t * NS))
    return ns // NS, ns % NS


def fill_stamp(stamp, t: float):
    """Write float seconds into a builtin_interfaces/Time in place and return it."""
    stamp.sec, stamp.nanosec = sec_to_stamp_fields(t)
    return stamp


def steps(duration: float, dt: float) -> int:
    """Number of fixed steps of size dt covering duration (robust to float round-off)."""
    return int(math.floor(duration / dt + 1e-9))
