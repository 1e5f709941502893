"""Flight log: the time series a run keeps in memory (and re-reads from its bag), its metrics and plots.

All series are in the topics' frames (map ENU, base_link FLU) and sim time.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from quad_common.rotations import euler_from_quat
from quad_common.timeutil import stamp_to_sec


class FlightLog:
    def __init__(self):
        self.truth = []      # (t, x, y, z, vx, vy, vz, qw, qx, qy, qz)
        self.odom = []       # (t, x, y, z)
        self.ref = []        # (t, x, y, z)
        self.rotor = []      # (t, n1..n4)
        self.l1 = []         # (t, ex, ey, ez)
        self.phases = []     # (t, name)

    # ---- message sinks ------------------------------------------------------------------
    def on_truth(self, m) -> None:
        p, q, v = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist.linear
        self.truth.append((stamp_to_sec(m.header.stamp), p.x, p.y, p.z, v.x, v.y, v.z, q.w, q.x, q.y, q.z))

    def on_odom(self, m) -> None:
        p = m.pose.pose.position
        self.odom.append((stamp_to_sec(m.header.stamp), p.x, p.y, p.z))

    def on_ref(self, m) -> None:
        p = m.position
        self.ref.append((stamp_to_sec(m.header.stamp), p.x, p.y, p.z))

    def on_rotor(self, m) -> None:
        self.rotor.append((stamp_to_sec(m.header.stamp), *list(m.n)))

    def on_status(self, m) -> None:
        e = m.l1_estimate
        self.l1.append((stamp_to_sec(m.header.stamp), e.x, e.y, e.z))

    def phase(self, t: float, name: str) -> None:
        self.phases.append((t, name))

    # ---- metrics --------------------------------------------------------------------------
    def arrays(self) -> dict:
        def a(x, n):
            return np.array(x, dtype=float) if x else np.zeros((0, n))
        return dict(truth=a(self.truth, 11), odom=a(self.odom, 4), ref=a(self.ref, 4), rotor=a(self.rotor, 5),
                    l1=a(self.l1, 4))

    def tracking_error(self, t0: float = -math.inf, t1: float = math.inf):
        """(t, |r_truth - r_ref|) with the truth interpolated at the reference times in [t0, t1]."""
        d = self.arrays()
        tr, rf = d["truth"], d["ref"]
        if len(tr) < 2 or len(rf) < 1:
            return np.zeros(0), np.zeros(0)
        sel = (rf[:, 0] >= max(t0, tr[0, 0])) & (rf[:, 0] <= min(t1, tr[-1, 0]))
        rf = rf[sel]
        pos = np.column_stack([np.interp(rf[:, 0], tr[:, 0], tr[:, i]) for i in (1, 2, 3)])
        return rf[:, 0], np.linalg.norm(pos - rf[:, 1:4], axis=1)

    def metrics(self, t0: float = -math.inf, t1: float = math.inf) -> dict:
        t, e = self.tracking_error(t0, t1)
        d = self.arrays()
        rot = d["rotor"]
        return {
            "rmse_m": float(np.sqrt(np.mean(e ** 2))) if len(e) else None,
            "max_err_m": float(np.max(e)) if len(e) else None,
            "samples": int(len(e)),
            "rotor_nan": bool(np.isnan(rot[:, 1:]).any()) if len(rot) else False,
            "rotor_min": float(np.min(rot[:, 1:])) if len(rot) else None,
            "rotor_max": float(np.max(rot[:, 1:])) if len(rot) else None,
        }

    def landing(self, t0: float, hover_enu) -> dict:
        """How a flight ended after sim time ``t0``, from the ground truth (ENU) and rotor commands:
        ``touchdown_mps`` the largest sink rate below 0.3 m (the CG rests at 0.05 m; the truth arrives at
        50 Hz, so a lower band can fall between two samples of a fall; None if it never came that low), ``landed``
        (on the ground and at rest at the end), ``land_xy_m`` the end's horizontal distance from
        ``hover_enu``, ``max_xy_dev_m`` the largest one since ``t0``, ``rotors_stopped`` (last command all zero)."""
        d = self.arrays()
        tr, rot = d["truth"], d["rotor"]
        w = tr[tr[:, 0] >= t0]
        if not len(w):
            return {"touchdown_mps": None, "landed": False, "land_xy_m": None, "max_xy_dev_m": None,
                    "rotors_stopped": False}
        low = w[w[:, 3] < 0.3]
        xy = np.hypot(w[:, 1] - hover_enu[0], w[:, 2] - hover_enu[1])
        return {"touchdown_mps": float(max(0.0, -low[:, 6].min())) if len(low) else None,
                "landed": bool(w[-1, 3] < 0.1 and abs(w[-1, 6]) < 0.05),
                "land_xy_m": float(xy[-1]), "max_xy_dev_m": float(xy.max()),
                "rotors_stopped": bool(len(rot) and not rot[-1, 1:].any())}

    # ---- persistence ------------------------------------------------------------------------
    @classmethod
    def from_bag(cls, bag: str | Path) -> "FlightLog":
        from .recorder import read_bag

        log = cls()
        sinks = {"/ground_truth/odom": log.on_truth, "/odom": log.on_odom, "/reference": log.on_ref,
                 "/rotor_cmd": log.on_rotor, "/rate_controller/status": log.on_status}
        for topic, msg in read_bag(bag, topics=list(sinks)):
            sinks[topic](msg)
        summ = Path(bag).with_name("summary.json")
        if summ.exists():
            log.phases = [tuple(p) for p in json.loads(summ.read_text()).get("phases", [])]
        return log

    # ---- plots ----------------------------------------------------------------------------
    def plot(self, out_dir: str | Path) -> list:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        d = self.arrays()
        files = []

        def save(fig, name):
            for t, ph in self.phases:
                for ax in fig.axes:
                    ax.axvline(t, color="0.7", lw=0.8, ls=":")
            fig.tight_layout()
            p = out / name
            fig.savefig(p, dpi=110)
            plt.close(fig)
            files.append(str(p))

        tr, rf, od = d["truth"], d["ref"], d["odom"]
        fig, axs = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
        for i, lab in enumerate("xyz"):
            if len(tr):
                axs[i].plot(tr[:, 0], tr[:, 1 + i], label="truth")
            if len(od):
                axs[i].plot(od[:, 0], od[:, 1 + i], label="estimate", lw=0.8)
            if len(rf):
                axs[i].plot(rf[:, 0], rf[:, 1 + i], "--", label="reference")
            axs[i].set_ylabel(f"{lab} (m, map ENU)")
        axs[0].legend(loc="upper right")
        axs[-1].set_xlabel("sim time (s)")
        save(fig, "position.png")

        t, e = self.tracking_error()
        fig, ax = plt.subplots(figsize=(9, 3.5))
        ax.plot(t, e * 100.0)
        ax.set_xlabel("sim time (s)")
        ax.set_ylabel("|r - r_ref| (cm)")
        save(fig, "error.png")

        if len(tr):
            eul = np.array([euler_from_quat(q) for q in tr[:, 7:11]])
            fig, ax = plt.subplots(figsize=(9, 3.5))
            for i, lab in enumerate(("roll", "pitch", "yaw")):
                ax.plot(tr[:, 0], np.degrees(eul[:, i]), label=lab)
            ax.set_ylabel("attitude, ENU/FLU (deg)")
            ax.set_xlabel("sim time (s)")
            ax.legend()
            save(fig, "attitude.png")
        rot = d["rotor"]
        if len(rot):
            fig, ax = plt.subplots(figsize=(9, 3.5))
            for i in range(4):
                ax.plot(rot[:, 0], rot[:, 1 + i], lw=0.7, label=f"n{i + 1}")
            ax.set_ylabel("normalised rotor speed")
            ax.set_xlabel("sim time (s)")
            ax.legend(ncol=4)
            save(fig, "rotors.png")
        l1 = d["l1"]
        if len(l1):
            fig, ax = plt.subplots(figsize=(9, 3.5))
            for i, lab in enumerate(("roll", "pitch", "yaw")):
                ax.plot(l1[:, 0], l1[:, 1 + i], label=lab)
            ax.set_ylabel("L1 estimate (rad/s^2, FLU)")
            ax.set_xlabel("sim time (s)")
            ax.legend()
            save(fig, "l1.png")
        return files
