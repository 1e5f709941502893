"""In-air restart records (pure, no ROS).

A node that the bring-up restarts mid-flight (``ProcessGroup`` with ``restart=True``) must not start as
if the vehicle stood on the ground: the rate loop would come up disarmed (the vehicle falls), the AHRS
would take the gyro mean over a "calibration at rest" as its bias, the observer would calibrate its
accelerometer bias at rest. So these nodes keep a small record of what they know (``resume_file``
parameter, written a few times a second, atomically) and a node started while a *fresh* record exists
(younger than ``resume_max_age`` wall seconds: the restart itself takes 1-3 s) resumes from it.

The bring-up sets ``resume_file`` only when it restarts nodes (one file per node in the run's log
directory); a clean stop writes ``{"stopped": true}`` so a later start does not resume.
"""
from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

from .params import ParamSpec

#: how often a node refreshes its record (wall Hz): well inside resume_max_age, far from the control rates
RESUME_WRITE_HZ = 5.0

#: the two node parameters of every node that can resume (declared flat, read-only)
RESUME_PARAMS = [
    ParamSpec("resume_file", "", "in-air restart record (quad_common.resume): written while running; a node "
              "started while it is fresh resumes from it instead of starting as on the ground (the bring-up sets "
              "it when it restarts nodes); empty = off", read_only=True),
    ParamSpec("resume_max_age", 5.0, "a resume record older than this (wall s) is ignored: the restart (process "
              "start, imports) takes 1-3 s", 0.05, 60.0),
]


class ResumeRecord:
    def __init__(self, path: str, max_age: float):
        self.path = str(path or "")
        self.max_age = float(max_age)
        self.errors = 0

    @property
    def enabled(self) -> bool:
        return bool(self.path)

    def write(self, **fields) -> str | None:
        """Replace the record with ``fields`` (JSON values) and the wall time; None, or why it failed."""
        if not self.path:
            return None
        tmp = f"{self.path}.tmp"
        try:
            Path(tmp).write_text(json.dumps({**fields, "wall": time.time()}))
            os.replace(tmp, self.path)     # atomic: a restarted node never reads half a record
        except (OSError, TypeError, ValueError) as e:
            self.errors += 1
            return str(e)
        return None

    def stopped(self) -> None:
        """A clean stop: nothing to resume from."""
        self.write(stopped=True)

    @staticmethod
    def vector(rec: dict | None, key: str, n: int = 3):
        """``rec[key]`` as a tuple of ``n`` finite floats, or None (a record is input: never trusted)."""
        v = (rec or {}).get(key)
        if not isinstance(v, (list, tuple)) or len(v) != n:
            return None
        try:
            out = tuple(float(x) for x in v)
        except (TypeError, ValueError):
            return None
        return out if all(math.isfinite(x) for x in out) else None

    @staticmethod
    def number(rec: dict | None, key: str) -> float | None:
        """``rec[key]`` as a finite float, or None."""
        v = (rec or {}).get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            return None
        return float(v)

    def read_fresh(self) -> tuple[dict | None, float]:
        """(record, age in s) when a record younger than ``max_age`` exists and was not written by a clean
        stop, else (None, age or inf)."""
        if not self.path:
            return None, math.inf
        try:
            rec = json.loads(Path(self.path).read_text())
            age = time.time() - float(rec["wall"])
        except (OSError, ValueError, KeyError, TypeError):
            return None, math.inf
        if not isinstance(rec, dict) or rec.get("stopped") or not (0.0 <= age <= self.max_age):
            return None, age
        return rec, age
