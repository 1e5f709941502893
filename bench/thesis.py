#!/usr/bin/env python
"""Thesis-reproduction benchmark: the quantitative / comparative results of chapters 3, 5, 6, 7
re-measured on this stack (the reproduction targets of docs/thesis.md), with comparison plots.

    .venv/bin/python bench/thesis.py [--out bench/out/thesis] [--quick] [--only R-nn ...]

Plants: the *ideal* simulation is :class:`quad_control.ideal_model.IdealQuad` (control-design
model + first-order motors, no drag, no sensor errors, true states fed back); the *high-fidelity*
simulation is :class:`quad_sim.simulator.Simulator` (RK4 rigid body about R, rotor/motor model,
drag, wind and turbulence, IMU with noise/bias/misalignment/quantisation/400 deg/s range) with
its gyro and accelerometer in the loop and true position/velocity/attitude (R-16 flies the estimates of
the flight core's navigation instead: AHRS + delayed-vision observer on the simulated VICON).
Controllers: the cores of ``quad_control`` selected through ``quad_control.designs`` (every design with
the same gains rule: position bandwidth of the b2 gains, rate loop/filter of the b2 gains; the
non-cascaded RD4 design a gets the closed-loop polynomial of b2, its position gains around its rate
gain, the thesis's Table 3.1 rule), reference signals from ``quad_reference``.

Nothing is tuned to agree with the thesis; the measured values and whether the thesis's claim
holds are printed, and the last line is one JSON object with one entry per acceptance target:
``{"R-01": {"measured": ..., "claim": "...", "holds": true/false}, ...}``.
Scenario parameters the thesis does not give (amplitudes, unit times, gust size) are marked [A].
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import traceback

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for _pkg in ("quad_common", "quad_sim", "quad_reference", "quad_control", "quad_estimation", "quad_bringup"):
    sys.path.insert(0, os.path.join(ROOT, "src", _pkg))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from quad_common.rotations import G0, euler_from_quat, quat_from_euler  # noqa: E402
from quad_common.types import MODE_ATTITUDE, MODE_GRAVITY, InnerCommand, RefState  # noqa: E402
from quad_common.vehicle import VehicleParams  # noqa: E402
from quad_control import generic_ch3 as g3  # noqa: E402
from quad_control.designs import attitude_law_for, closed_loop, make_attitude_law, make_position_controller  # noqa: E402
from quad_control.gains import design_b2  # noqa: E402
from quad_control.ideal_model import IdealQuad  # noqa: E402
from quad_control.rate_rd1 import RateController  # noqa: E402
from quad_reference.reference_model4 import ReferenceModel4  # noqa: E402
from quad_reference.trajectories import Command3211, StepCommand, feed  # noqa: E402
from quad_control.truth_loop import TruthLoop  # noqa: E402
from quad_sim.simulator import Simulator  # noqa: E402

VP = VehicleParams()
DT = 1e-3
HIFI = {"vision_profile": "none", "baro_enabled": False, "mag_enabled": False, "gps_enabled": False}
FIG612_LIMITS = dict(v_max_xy=10.0, a_max_xy=15.0, j_max_xy=60.0, s_max_xy=400.0, nonlinear_limits=False)
OUT = "bench/out/thesis"
QUICK = False


def entry(measured, claim: str, holds) -> dict:
    return {"measured": measured, "claim": claim, "holds": bool(holds)}


def _r(x, n=4):
    if isinstance(x, dict):
        return {k: _r(v, n) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_r(v, n) for v in x]
    if isinstance(x, (float, np.floating)):
        return round(float(x), n) if math.isfinite(x) else str(float(x))   # strict JSON: no Infinity/NaN
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def savefig(fig, name: str) -> None:
    os.makedirs(OUT, exist_ok=True)
    fig.tight_layout()
    fig.savefig(os.path.join(OUT, name), dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------------------------------------
# reference tables (precomputed once per scenario, shared by every design)
# ---------------------------------------------------------------------------------------------
class RefTable:
    """Reference samples at the control rate; ``table(t)`` fills and returns one RefState."""

    def __init__(self, n: int, dt: float = DT):
        self.dt, self.n = dt, n
        self.r, self.v, self.a, self.j, self.s = (np.zeros((n, 3)) for _ in range(5))
        self.yaw = np.zeros(n)
        self._out = RefState()

    @classmethod
    def from_model(cls, params: dict, command, t_end: float, r0):
        model = ReferenceModel4(params, VP)
        model.reset(r0)
        n = int(round(t_end / DT)) + 2
        tab = cls(n)
        for k in range(n):
            feed(model, command, k * DT)
            o = model.out
            tab.r[k], tab.v[k], tab.a[k], tab.j[k], tab.s[k] = o.r, o.v, o.a, o.j, o.s
            tab.yaw[k] = o.yaw
            model.step(DT)
        return tab

    def __call__(self, t: float) -> RefState:
        k = min(int(round(t / self.dt)), self.n - 1)
        o = self._out
        o.r[:] = self.r[k]; o.v[:] = self.v[k]; o.a[:] = self.a[k]; o.j[:] = self.j[k]; o.s[:] = self.s[k]
        o.yaw = float(self.yaw[k]); o.yaw_rate = 0.0; o.yaw_acc = 0.0; o.t = t
        return o


def smooth_speed_table(speed: float, t_ramp: float, t_end: float, r0=(0.0, 0.0, -5.0)) -> RefTable:
    """Straight flight along x: speed ramps 0 -> ``speed`` with a septic smoothstep over ``t_ramp``
    starting at t = 1 s, then constant (Fig. 6.15 scenario [A] ramp)."""
    n = int(round(t_end / DT)) + 2
    tab = RefTable(n)
    t = np.arange(n) * DT
    u = np.clip((t - 1.0) / t_ramp, 0.0, 1.0)
    # v = speed * S(u), S septic smoothstep; derivatives by the chain rule
    S = u ** 4 * (35 - 84 * u + 70 * u ** 2 - 20 * u ** 3)
    S1 = 140 * u ** 3 - 420 * u ** 4 + 420 * u ** 5 - 140 * u ** 6
    S2 = 420 * u ** 2 - 1680 * u ** 3 + 2100 * u ** 4 - 840 * u ** 5
    S3 = 840 * u - 5040 * u ** 2 + 8400 * u ** 3 - 4200 * u ** 4
    inside = (t > 1.0) & (t < 1.0 + t_ramp)
    v = speed * S
    x = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * DT)])
    tab.r[:, 0] = r0[0] + x
    tab.r[:, 1] = r0[1]
    tab.r[:, 2] = r0[2]
    tab.v[:, 0] = v
    tab.a[:, 0] = np.where(inside, speed * S1 / t_ramp, 0.0)
    tab.j[:, 0] = np.where(inside, speed * S2 / t_ramp ** 2, 0.0)
    tab.s[:, 0] = np.where(inside, speed * S3 / t_ramp ** 3, 0.0)
    return tab


def hold_table(r, t_end: float) -> RefTable:
    n = int(round(t_end / DT)) + 2
    tab = RefTable(n)
    tab.r[:] = r
    return tab


def hifi(seed: int = 1, **over) -> Simulator:
    p = dict(HIFI)
    p.update(over)
    return Simulator(VP, p, seed=seed)


# the thesis's laws: b2 without the disturbance-rate feed-forward the flight core adds by default
THESIS_LAW = {"b2": {"disturbance_rate_gain": 0.0}}


def run(design: str, plant, ref: RefTable, t_end: float, params=None, **kw):
    """The flight core on true states (``quad_control.truth_loop.TruthLoop``: position loop + inner loop with
    its supervisor, RD1 rate loop, L1 and allocation) flying ``design`` on the reference table ``ref``, the
    thesis's law (:data:`THESIS_LAW`) unless ``params`` says otherwise."""
    stack = TruthLoop(VP, design, l1=kw.pop("l1", False), attitude_law=kw.pop("attitude_law", "gravity_a"),
                      position_params=dict(THESIS_LAW.get(design, {}), **(params or {})), rate_hz=1.0 / DT)
    return closed_loop(stack, plant, ref, t_end, DT, **kw), stack


def _best_time(fn, n: int = 1000, repeats: int = 7) -> float:
    """Seconds per call: the best of ``repeats`` batches of ``n`` calls (robust on shared cores)."""
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n)
    return best


def _paired_best_time(calls: dict, n: int = 300, repeats: int = 25) -> dict:
    """Best-of-``repeats`` seconds per call for several callables, batches interleaved so that the
    load of the shared cores affects all alike."""
    best = {k: math.inf for k in calls}
    for _ in range(repeats):
        for k, fn in calls.items():
            t0 = time.perf_counter()
            for _ in range(n):
                fn()
            best[k] = min(best[k], (time.perf_counter() - t0) / n)
    return best


def err_stats(log, sl=slice(None)):
    e = log.pos_error[sl]
    return float(e.max()), float(np.sqrt(np.mean(e * e)))


# ---------------------------------------------------------------------------------------------
# chapter 3
# ---------------------------------------------------------------------------------------------
def at_ch3() -> dict:
    res = g3.run_table_3_1()
    print("\n== R-01..03: generic example (ch. 3, Table 3.1), unit step, zeta 1, omega 10, actuator 25/(s+25)")
    for k, r in res.items():
        bs = np.abs(r.bs_term).max() / np.abs(r.u).max()
        print(f"  {k:8s} max|e| {r.max_error:.4f}  overshoot {100 * r.overshoot():5.2f} %  max|bs term|/max|u| {bs:.4f}")
    groups = {g: {n: res[n].max_error for n in names} for g, names in g3.GROUPS.items()}
    blue = list(groups["blue"].values()); cyan = list(groups["cyan"].values()); yel = list(groups["yellow"].values())
    coincide = (max(blue) - min(blue) < 1e-4) and (max(cyan) - min(cyan) < 1e-3) and (max(yel) - min(yel) < 1e-3)
    ordered = max(blue) < min(cyan) < max(cyan) < min(yel)
    ov_ok = min(res[n].overshoot() for n in g3.GROUPS["yellow"]) > max(res[n].overshoot() for n in g3.GROUPS["cyan"])
    c_table = res["c_table"]
    fig, ax = plt.subplots(figsize=(7, 4))
    colors = {"blue": "tab:blue", "cyan": "c", "yellow": "y"}
    for gname, names in g3.GROUPS.items():
        for nme in names:
            ax.plot(res[nme].t, res[nme].error, color=colors[gname], lw=1.2, label=nme)
    ax.plot(c_table.t, c_table.error, "k--", lw=0.8, label="c (Table gains 10/10)")
    ax.set_xlabel("t (s)"); ax.set_ylabel("tracking error x1r - x1"); ax.set_title("Fig. 3.10: tracking errors")
    ax.legend(ncol=3, fontsize=7); ax.grid(True)
    savefig(fig, "fig3_10_ch3_errors.png")
    bs_ratio = {n: float(np.abs(res[n].bs_term).max() / np.abs(res[n].u).max()) for n in ("g-I", "h-I", "g-II", "h-II")}
    w0, z, ratio = g3.tss_closed_loop(5.0, 20.0)
    ratios = {str(zeta): g3.tss_closed_loop(10 / (2 * zeta), 2 * zeta * 10)[2] for zeta in (0.7, 1.0, 1.3)}
    return {
        "R-01": entry(_r({"max_error": groups, "overshoot_pct": {n: 100 * res[n].overshoot() for n in res},
                           "c_table_10_10_max_error": c_table.max_error}),
                       "a,c,d,e coincide (best); b,f,g-I,h-I coincide; g-II,h-II worst with more overshoot "
                       "(A.2: 0.071 / 0.190 / 0.192)", coincide and ordered and ov_ok),
        "R-02": entry(_r(bs_ratio), "Backstepping terms g1 z1, g1 (z1+xi1) negligible relative to |u|",
                       max(bs_ratio.values()) < 0.02),
        "R-03": entry(_r({"k1_5_k2_20": {"omega0": w0, "zeta": z, "k2/k1": ratio}, "k2/k1_vs_zeta": ratios}),
                       "k2/k1 = 4 zeta; ratio 4 <-> zeta = 1 (measured relation: 4 zeta^2, equal at zeta = 1)",
                       abs(ratio - 4.0) < 1e-9 and abs(z - 1.0) < 1e-9),
    }


# ---------------------------------------------------------------------------------------------
# chapter 5: attitude
# ---------------------------------------------------------------------------------------------
def attitude_run(design: str, omega0: float, edges, amp_deg: float, t_end: float, seed: int = 1,
                 bank0_deg: float = 0.0, rm: bool = True):
    """Roll command sequence in the high-fidelity sim; MODE_GRAVITY (or Euler) attitude law + b2 rate loop.
    ``bank0_deg`` starts the vehicle banked; ``rm=False`` feeds the command as the reference (no 5.8 model),
    so that an initial error shows the pure error dynamics (5.18)/(5.22)."""
    sim = hifi(seed)
    sim.reset(r=(0.0, 0.0, -30.0), landed=False, q=quat_from_euler(math.radians(bank0_deg), 0.0, 0.0))
    law = make_attitude_law("euler" if design == "euler" else "gravity_" + design, {"omega0": omega0, "rm_enable": rm})
    rc = RateController(VP, gains=design_b2({}, VP.tau_motor), attitude_law=law)
    rc.l1.set_enabled(False)
    cmd = InnerCommand(mode=MODE_ATTITUDE if design == "euler" else MODE_GRAVITY, thrust=VP.hover_thrust)
    n = int(round(t_end / DT))
    out = {"t": np.arange(n) * DT, "p": np.zeros(n), "phi": np.zeros(n), "phi_cmd": np.zeros(n)}
    gyro = sim.state.omega.copy()
    q = sim.state.q.copy()
    for k in range(n):
        t = k * DT
        ang = 0.0
        for i in range(len(edges) - 1):
            if edges[i] <= t < edges[i + 1]:
                ang = math.radians(amp_deg) * (1.0 if i % 2 == 0 else -1.0)
        if design == "euler":
            cmd.q = quat_from_euler(ang, 0.0, 0.0)
        else:
            cmd.g_xy = np.array([0.0, G0 * math.sin(ang)])
        cmd.thrust = VP.hover_thrust / math.cos(ang)
        rc.set_command(cmd)
        sim.step(rc.step(gyro, DT, q=q).n)
        for m in sim.measurements:
            if hasattr(m, "gyro"):
                gyro = m.gyro
        s = sim.state
        q = s.q
        out["p"][k] = s.omega[0]
        out["phi"][k] = euler_from_quat(q)[0]
        out["phi_cmd"][k] = ang
    return out


def step_metrics(o, t0: float, t1: float, amp_deg: float):
    sl = slice(int(t0 / DT), int(t1 / DT))
    phi = np.degrees(o["phi"][sl])
    p = o["p"][sl]
    overshoot = (phi.max() - amp_deg) / amp_deg
    reversal = max(0.0, -p.min()) / p.max()            # negative rate lobe after the step: oscillation
    return overshoot, reversal


def at_ch5() -> dict:
    print("\n== R-04..06: attitude designs (ch. 5) in the high-fidelity sim")
    amp = 15.0                                        # [A] step size (deg)
    sweep = [10.0, 13.0, 16.0, 20.0, 25.0, 30.0] if not QUICK else [13.0, 16.0, 25.0]
    step_edges = [1.0, 2.5]
    rev = {}
    ovs = {}
    for w0 in sweep:
        o = attitude_run("a", w0, step_edges, amp, 2.6)
        ovs[w0], rev[w0] = step_metrics(o, 1.0, 2.5, amp)
        print(f"  design a, omega0 {w0:4.0f}: step overshoot {100 * ovs[w0]:6.2f} %, rate reversal {100 * rev[w0]:5.1f} % of peak rate")
    thr = 0.10                                        # "visible oscillation": rate reverses by > 10 % of its peak
    onset = None
    ws = sorted(rev)
    for a_, b_ in zip(ws[:-1], ws[1:]):
        if rev[a_] <= thr < rev[b_]:
            onset = a_ + (b_ - a_) * (thr - rev[a_]) / (rev[b_] - rev[a_])
            break
    if onset is None and rev[ws[0]] > thr:
        onset = ws[0]
    # 3-2-1-1 (Fig. 5.4): designs a, c, c0, d at omega0 = 16; d at lower omega0
    tu = 0.4                                          # [A] unit time (s)
    edges = [1.0 + tu * k for k in (0, 3, 5, 6, 7)]
    runs = {}
    for d in ("a", "c", "c0", "d"):
        runs[d] = attitude_run(d, 16.0, edges, amp, 4.4)
    e = {d: float(np.degrees(np.abs(runs[d]["phi"] - runs["a"]["phi"]).max())) for d in runs}
    print(f"  3-2-1-1 at omega0 16: max |phi - phi_a| (deg): " + ", ".join(f"{d} {v:.3f}" for d, v in e.items()))
    # design d vs c, single step at several omega0 ((5.22): g_z^2 matters when K2 K1 ~ g_z^2)
    dvc = {}
    for w0 in ((6.0, 8.0, 13.0, 16.0) if not QUICK else (8.0, 16.0)):
        oc = attitude_run("c", w0, step_edges, amp, 2.6)
        od = attitude_run("d", w0, step_edges, amp, 2.6)
        mc, md = step_metrics(oc, 1.0, 2.5, amp), step_metrics(od, 1.0, 2.5, amp)
        zeta_d = (w0 / 2 + 2 * w0) / (2 * math.sqrt(w0 * w0 + G0 * G0))
        dvc[w0] = {"overshoot_c_pct": 100 * mc[0], "overshoot_d_pct": 100 * md[0],
                   "rate_reversal_c_pct": 100 * mc[1], "rate_reversal_d_pct": 100 * md[1], "zeta_d_5_22": zeta_d}
        print(f"  omega0 {w0:4.0f}: overshoot c {100 * mc[0]:6.2f} %  d {100 * md[0]:6.2f} %  (linear (5.22) zeta_d = {zeta_d:.2f})")
    # pure error dynamics: start banked 10 deg, reference 0 (no reference model); (5.22) predicts that
    # g_z^2 lowers d's damping where K2 K1 is comparable with g_z^2 ~ 96, i.e. at low omega0
    errdyn = {}
    for w0 in ((4.0, 6.0, 10.0, 16.0) if not QUICK else (6.0, 16.0)):
        row = {}
        for d in ("c", "d"):
            o = attitude_run(d, w0, [], 0.0, 1.5, bank0_deg=10.0, rm=False)
            row["undershoot_%s_pct" % d] = float(-np.degrees(o["phi"]).min() / 10.0 * 100.0)
        k1, k2 = w0 / 2.0, 2.0 * w0
        row["zeta_c"] = 1.0
        row["zeta_d_5_22"] = (k1 + k2) / (2.0 * math.sqrt(k1 * k2 + G0 * G0))
        errdyn[w0] = row
        print(f"  error dynamics, omega0 {w0:4.0f}: overshoot through zero c {row['undershoot_c_pct']:6.2f} %, "
              f"d {row['undershoot_d_pct']:6.2f} % (linear (5.22) zeta_d {row['zeta_d_5_22']:.2f})")
    fig, axs = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for d, o in runs.items():
        axs[0].plot(o["t"], np.degrees(o["phi"]), label=f"design {d}")
        axs[1].plot(o["t"], np.degrees(o["p"]), label=f"design {d}")
    axs[0].plot(runs["a"]["t"], np.degrees(runs["a"]["phi_cmd"]), "k:", label="command")
    axs[0].set_ylabel("bank (deg)"); axs[1].set_ylabel("p (deg/s)"); axs[1].set_xlabel("t (s)")
    axs[0].set_title("Figs. 5.4-5.6: 3-2-1-1 bank command, omega0 = 16"); axs[0].legend(fontsize=7); axs[0].grid(); axs[1].grid()
    savefig(fig, "fig5_4_attitude_3211.png")
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(list(rev), [100 * v for v in rev.values()], "o-", label="design a: rate reversal")
    ax.plot(list(ovs), [100 * v for v in ovs.values()], "s-", label="design a: step overshoot")
    ax.axvline(16, color="k", ls=":", label="thesis limit 16")
    ax.set_xlabel("omega0 (rad/s)"); ax.set_ylabel("%"); ax.legend(); ax.grid()
    savefig(fig, "fig5_4_omega0_sweep.png")
    d16 = dvc[16.0]
    d_osc = d16["rate_reversal_d_pct"] > d16["rate_reversal_c_pct"] + 2.0 or d16["overshoot_d_pct"] > d16["overshoot_c_pct"] + 2.0
    return {
        "R-04": entry(_r({"oscillation_onset_omega0": onset, "rate_reversal_pct": {str(k): 100 * v for k, v in rev.items()},
                           "overshoot_pct": {str(k): 100 * v for k, v in ovs.items()}, "criterion": "rate reversal > 10 %"}),
                       "design a: omega0 tunable up to 16; above, visible angular-rate oscillation",
                       onset is not None and 12.0 <= onset <= 20.0),
        "R-05": entry(_r({"max_bank_diff_c_vs_a_deg": e["c"], "max_bank_diff_c0_vs_a_deg": e["c0"]}),
                       "design c with / without the G1_dot modification term: almost negligible difference, same as a",
                       e["c"] < 0.5 and e["c0"] < 0.5),
        "R-06": entry(_r({"omega0_16": d16, "by_omega0": {str(k): v for k, v in dvc.items()},
                           "error_dynamics_from_10deg": {str(k): v for k, v in errdyn.items()},
                           "max_bank_diff_d_vs_a_deg_3211": e["d"]}),
                       "design d at the same omega0 (16) oscillates in attitude (g_z^2 added to K_p); lower omega0 removes it",
                       d_osc),
    }


# ---------------------------------------------------------------------------------------------
# §6.3: reference models
# ---------------------------------------------------------------------------------------------
def at_reference() -> dict:
    from quad_reference.low_order import NaiveSecondOrderReference, SecondOrderReference
    print("\n== R-10/11: reference models (§6.3)")
    out = {}
    tab = RefTable.from_model(FIG612_LIMITS, StepCommand((0.0, 0.0, -5.0), (20.0, 0.0, -5.0), 1.0), 12.0, (0.0, 0.0, -5.0))
    peaks = {"v": float(np.abs(tab.v[:, 0]).max()), "a": float(np.abs(tab.a[:, 0]).max()),
             "j": float(np.abs(tab.j[:, 0]).max()), "s": float(np.abs(tab.s[:, 0]).max())}
    lim = {"v": 10.0, "a": 15.0, "j": 60.0, "s": 400.0}
    exceeded = [k for k in lim if peaks[k] > lim[k] * (1 + 1e-9)]
    # consistency: integrate the (held) snap exactly and compare with r
    s = tab.s[:-1, 0]                                  # RefState.s at k = snap held over [k, k+1]
    j = tab.j[0, 0] + np.concatenate([[0.0], np.cumsum(s * DT)])
    a = tab.a[0, 0] + np.concatenate([[0.0], np.cumsum(tab.j[:-1, 0] * DT + 0.5 * s * DT ** 2)])
    v = tab.v[0, 0] + np.concatenate([[0.0], np.cumsum(tab.a[:-1, 0] * DT + 0.5 * tab.j[:-1, 0] * DT ** 2 + s * DT ** 3 / 6)])
    r = tab.r[0, 0] + np.concatenate([[0.0], np.cumsum(tab.v[:-1, 0] * DT + 0.5 * tab.a[:-1, 0] * DT ** 2
                                                        + tab.j[:-1, 0] * DT ** 3 / 6 + s * DT ** 4 / 24)])
    cons = float(max(np.abs(j - tab.j[:, 0]).max(), np.abs(a - tab.a[:, 0]).max(), np.abs(v - tab.v[:, 0]).max(),
                     np.abs(r - tab.r[:, 0]).max()))
    verb = RefTable.from_model(dict(FIG612_LIMITS, strict_limits=False), StepCommand((0, 0, -5.0), (20.0, 0, -5.0), 1.0),
                               12.0, (0.0, 0.0, -5.0))
    vpk = {"v": float(np.abs(verb.v[:, 0]).max()), "a": float(np.abs(verb.a[:, 0]).max()),
           "j": float(np.abs(verb.j[:, 0]).max()), "s": float(np.abs(verb.s[:, 0]).max())}
    print(f"  Fig. 6.12 (20 m step, strict limits): peaks {peaks}; exceeded: {exceeded}; chain consistency {cons:.2e}")
    print(f"  thesis cascade verbatim (strict_limits off): peaks {_r(vpk, 2)}")
    t = np.arange(tab.n) * DT
    fig, axs = plt.subplots(5, 1, figsize=(7, 8), sharex=True)
    for ax, arr, nme in zip(axs, (tab.r, tab.v, tab.a, tab.j, tab.s), ("r (m)", "v (m/s)", "a (m/s2)", "jerk", "snap")):
        ax.plot(t, arr[:, 0]); ax.set_ylabel(nme); ax.grid()
    axs[0].set_title("Fig. 6.12: 4th-order reference, 20 m step, limits 10 / 15 / 60 / 400")
    axs[-1].set_xlabel("t (s)")
    savefig(fig, "fig6_12_reference.png")
    out["R-10"] = entry(_r({"peaks": peaks, "limits": lim, "exceeded": exceeded, "chain_consistency_max_err": cons,
                             "peaks_thesis_cascade_verbatim": vpk}),
                         "20 m step, limits v 10, a 15, jerk 60, snap 400: smooth, no limit exceeded, consistent chain",
                         not exceeded and cons < 1e-6)
    # second-order model with xdot limit 5 and xddot limit 100 (Figs. 6.9/6.10); step at t = 1 s [A: size 5, omega 10]
    n = 3000
    nv = NaiveSecondOrderReference(10.0, 1.0, 5.0, 100.0)
    pr = SecondOrderReference(10.0, 1.0, 5.0, 100.0)
    nv.reset(0.0); pr.reset(0.0)
    X = np.zeros((n, 3)); Y = np.zeros((n, 3))
    for k in range(n):
        if k * DT >= 1.0:
            nv.set_command(5.0); pr.set_command(5.0)
        X[k] = (nv.x, nv.xdot, nv.xddot)
        Y[k] = (pr.x, pr.xdot, pr.xddot)
        nv.step(DT); pr.step(DT)
    tt = np.arange(n) * DT
    sat_n = np.where(np.abs(X[:, 1]) >= 5.0 - 1e-9)[0]
    t_sat = float(tt[sat_n[0]]) if len(sat_n) else None
    incons_n = float(np.abs(X[sat_n, 2]).max()) if len(sat_n) else 0.0       # xddot while xdot sits on the limit
    # consistency of xdot = int xddot
    def int_err(Z):     # the xddot recorded at k + 1 is the one integrated over [k, k + 1]
        zi = Z[0, 1] + np.concatenate([[0.0], np.cumsum(Z[1:, 2] * DT)])
        return float(np.abs(zi - Z[:, 1]).max())
    sat_p = np.where(np.abs(Y[:, 1]) >= 5.0 - 1e-6)[0]
    print(f"  naive: xdot saturates at t = {t_sat}, |xddot| there up to {incons_n:.1f}, int(xddot) - xdot = {int_err(X):.3f}")
    print(f"  proposed: max xdot {np.abs(Y[:, 1]).max():.3f}, int(xddot) - xdot = {int_err(Y):.2e}")
    fig, axs = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    axs[0].plot(tt, X[:, 1], label="naive (Fig. 6.9)"); axs[0].plot(tt, Y[:, 1], "r", label="proposed (Fig. 6.10)")
    axs[1].plot(tt, X[:, 2]); axs[1].plot(tt, Y[:, 2], "r")
    axs[0].set_ylabel("xdot_r"); axs[1].set_ylabel("xddot_r"); axs[1].set_xlabel("t (s)"); axs[0].legend(); axs[0].grid(); axs[1].grid()
    savefig(fig, "fig6_9_10_second_order.png")
    out["R-11"] = entry(_r({"naive_t_xdot_saturates": t_sat, "naive_xddot_while_saturated": incons_n,
                             "naive_integration_inconsistency": int_err(X), "proposed_max_xdot": float(np.abs(Y[:, 1]).max()),
                             "proposed_integration_inconsistency": int_err(Y)}),
                         "naive integrator limits: inconsistent at t ~ 1.05 s (xddot != 0 while xdot saturated); "
                         "proposed structure reaches +-5 with consistent xddot",
                         t_sat is not None and abs(t_sat - 1.05) < 0.02 and incons_n > 1.0 and int_err(Y) < 1e-6
                         and len(sat_p) > 0)
    return out


# ---------------------------------------------------------------------------------------------
# §6.4.1: gravity vector vs Euler (b1)
# ---------------------------------------------------------------------------------------------
def at_b1() -> dict:
    print("\n== R-12/13/14: design b1, gravity vector vs Euler angles (§6.4.1), high-fidelity sim")
    out = {}
    t_end = 12.0 if not QUICK else 9.0
    tab = smooth_speed_table(5.0, 3.0, t_end)
    logs = {}
    for d in ("b1g", "b1e"):
        sim = hifi(3)
        sim.reset(r=(0.0, 0.0, -5.0), landed=False)
        logs[d], _ = run(d, sim, tab, t_end)
    sl = slice(int((t_end - 3.0) / DT), None)                 # last 3 s at constant 5 m/s
    lg, le = logs["b1g"], logs["b1e"]
    fx_mean = float(np.mean(lg.f_b[sl, 0]))
    gx_mean = float(np.mean(lg.g_xy_cmd[sl, 0]))
    along = {d: float(np.mean(logs[d].r_ref[sl, 0] - logs[d].r[sl, 0])) for d in logs}
    verr = {d: float(np.mean(logs[d].v_ref[sl, 0] - logs[d].v[sl, 0])) for d in logs}
    print(f"  5 m/s: b1g mean g_x,cmd {gx_mean:.3f} vs -f_x {-fx_mean:.3f} m/s^2; steady along-track error "
          f"b1g {along['b1g']:.3f} m, b1e {along['b1e']:.3f} m; velocity error b1g {verr['b1g']:.3f}, b1e {verr['b1e']:.3f} m/s")
    fig, axs = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    axs[0].plot(lg.t, lg.g_xy_cmd[:, 0], label="b1g g_x,cmd")
    axs[0].plot(lg.t, -lg.f_b[:, 0], alpha=0.4, label="-f_x measured (raw)")
    axs[0].legend(); axs[0].grid(); axs[0].set_ylabel("m/s^2")
    for d in logs:
        axs[1].plot(logs[d].t, logs[d].r_ref[:, 0] - logs[d].r[:, 0], label=d)
    axs[1].set_ylabel("x error (m)"); axs[1].set_xlabel("t (s)"); axs[1].legend(); axs[1].grid()
    axs[0].set_title("Fig. 6.15: constant 5 m/s flight")
    savefig(fig, "fig6_15_constant_speed.png")
    gx_ok = abs(gx_mean + fx_mean) < 0.1 * abs(fx_mean)
    out["R-12"] = entry(_r({"fx_mean": fx_mean, "gx_cmd_mean": gx_mean, "steady_along_track_error_m": along,
                             "steady_velocity_error_mps": verr}),
                         "5 m/s: gravity-vector b1 converges to g_x,cmd = -f_x with no steady position/velocity error; "
                         "Euler b1 needs a constant position error",
                         gx_ok and abs(along["b1g"]) < 0.2 * abs(along["b1e"]) and abs(along["b1e"]) > 0.05)
    # the same lateral gust for both [A: 1-cosine, 6 m/s peak east, 1 s]
    t_end = 6.0
    tab = hold_table((0.0, 0.0, -5.0), t_end)
    dl = {}
    for d in ("b1g", "b1e"):
        sim = hifi(4)
        sim.reset(r=(0.0, 0.0, -5.0), landed=False)

        def ev(t, plant, _done=[False]):
            if not _done[0] and t >= 1.0:
                plant.set_wind(gust=(0.0, 6.0, 0.0), gust_duration_s=1.0)
                _done[0] = True
        dl[d], _ = run(d, sim, tab, t_end, events=ev)
    pk = {d: float(np.abs(dl[d].r[:, 1]).max()) for d in dl}
    vk = {d: float(np.abs(dl[d].v[:, 1]).max()) for d in dl}
    print(f"  gust: peak lateral position error b1g {pk['b1g']:.3f} m, b1e {pk['b1e']:.3f} m; "
          f"peak velocity b1g {vk['b1g']:.3f}, b1e {vk['b1e']:.3f} m/s")
    fig, axs = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for d, c in (("b1g", "b"), ("b1e", "r")):
        axs[0].plot(dl[d].t, dl[d].r[:, 1], c, label=d)
        axs[1].plot(dl[d].t, dl[d].v[:, 1], c, label=d)
    axs[0].set_ylabel("y (m)"); axs[1].set_ylabel("v_y (m/s)"); axs[1].set_xlabel("t (s)")
    axs[0].set_title("Fig. 6.16: disturbance rejection (lateral gust)"); axs[0].legend(); axs[0].grid(); axs[1].grid()
    savefig(fig, "fig6_16_disturbance.png")
    out["R-13"] = entry(_r({"peak_position_error_m": pk, "peak_velocity_error_mps": vk}),
                         "same disturbance: gravity-vector b1 reacts faster, smaller velocity and position errors",
                         pk["b1g"] < pk["b1e"] and vk["b1g"] < vk["b1e"])
    # computation per call (Python, not ARM7 fixed point): whole b1 step (position loop + attitude law)
    # and the interface inversions alone ((6.14) + law (5.14) vs (6.6)-(6.10) + Euler angles + (5.6))
    from quad_common.types import NavState
    from quad_common.state_conversion import accel_to_thrust_gravity_f
    from quad_common.rotations import dcm_from_quat
    us = {}
    nav = NavState(r=np.array([0.1, -0.1, -5.0]), v=np.array([0.2, 0.0, 0.0]), omega=np.array([0.1, -0.2, 0.05]),
                   q=quat_from_euler(0.1, -0.05, 0.3))
    ref = tab(0.0)
    calls = {}
    for d, law in (("b1g", "gravity_a"), ("b1e", "euler")):     # the two components alone
        pos = make_position_controller(d, VP, gains=design_b2({}, VP.tau_motor))
        att = attitude_law_for(d, law)
        pos.reset(nav.f_b, None)
        att.reset(nav.q, nav.omega)
        for _ in range(200):
            att.angular_accel(pos.step(nav, ref, DT), nav.q, nav.omega, DT)
        cmd = pos.step(nav, ref, DT)
        calls[d + "_pos"] = (lambda pos=pos: pos.step(nav, ref, DT))
        calls[d + "_att"] = (lambda att=att, cmd=cmd: att.angular_accel(cmd, nav.q, nav.omega, DT))
    best = _paired_best_time(calls)
    for d in ("b1g", "b1e"):
        t_pos, t_att = best[d + "_pos"], best[d + "_att"]
        us[d] = {"position_us": 1e6 * t_pos, "attitude_us": 1e6 * t_att, "total_us": 1e6 * (t_pos + t_att)}
    a_d = (0.5, -0.3, -0.2)
    mwb = tuple(dcm_from_quat(nav.q).ravel().tolist())
    mbw = (mwb[0], mwb[3], mwb[6], mwb[1], mwb[4], mwb[7], mwb[2], mwb[5], mwb[8])
    inv_g = _best_time(lambda: accel_to_thrust_gravity_f(a_d[0], a_d[1], a_d[2], mbw, 0.1, -0.1, G0 * mwb[8], VP.mass))

    def euler_inv():
        q0, q1, q2, q3 = nav.q
        psi = math.atan2(2.0 * (q1 * q2 + q0 * q3), q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3)
        c, s_ = math.cos(psi), math.sin(psi)
        ax = c * a_d[0] + s_ * a_d[1]; ay = -s_ * a_d[0] + c * a_d[1]; azg = a_d[2] - G0
        td = VP.mass * math.sqrt(ax * ax + ay * ay + azg * azg)
        quat_from_euler(math.asin(VP.mass * ay / td), math.atan2(-ax, -azg), 0.0)
    inv_e = _best_time(euler_inv)
    saving = 1.0 - us["b1g"]["total_us"] / us["b1e"]["total_us"]
    saving_att = 1.0 - us["b1g"]["attitude_us"] / us["b1e"]["attitude_us"]
    print(f"  computation (Python): b1g + gravity law {us['b1g']['total_us']:.1f} us, b1e + Euler law "
          f"{us['b1e']['total_us']:.1f} us (saving {100 * saving:.0f} %); attitude laws alone saving {100 * saving_att:.0f} %; "
          f"interface inversion {1e6 * inv_g:.2f} vs {1e6 * inv_e:.2f} us")
    out["R-14"] = entry(_r({"per_call_us": us, "saving_fraction_total": saving, "saving_fraction_attitude_law": saving_att,
                             "interface_inversion_us": {"gravity_6_14": 1e6 * inv_g, "euler_6_8_to_6_10": 1e6 * inv_e},
                             "note": "CPython on x86 (not ARM7 fixed point); b1g's step includes the accelerometer "
                                     "low pass that b1e does not have"}, 2),
                         "gravity-vector code uses 20-40 % less computation than Euler (ARM7)", 0.2 <= saving <= 0.4)
    return out


# ---------------------------------------------------------------------------------------------
# §6.4.2-6.4.3: position designs
# ---------------------------------------------------------------------------------------------
def at_ideal_rd() -> dict:
    print("\n== R-15: RD2 vs RD3 vs RD4, ideal simulation, Fig. 6.12 trajectory")
    t_end = 12.0
    cmdstep = StepCommand((0.0, 0.0, -5.0), (20.0, 0.0, -5.0), 1.0)
    tab = RefTable.from_model(FIG612_LIMITS, cmdstep, t_end, (0.0, 0.0, -5.0))
    tab_slow = RefTable.from_model(dict(FIG612_LIMITS, omega=1.5), cmdstep, t_end, (0.0, 0.0, -5.0))
    # ideal simulation = no sensor errors: the accelerometer conditioning of §8.1.2.2 (a practical
    # modification against noise) is opened up (low pass 1000 rad/s), i.e. the theoretical laws
    ideal = {"accel_lpf_omega": 1000.0}

    def case(design, table, params, vehicle=VP):
        sim = IdealQuad(vehicle)
        sim.reset(r=(0.0, 0.0, -5.0))
        log, _ = run(design, sim, table, t_end, params)
        return log

    res, logs = {}, {}
    for d in ("a", "b2", "b1g"):
        logs[d] = case(d, tab, ideal)
        res[d] = err_stats(logs[d])
    lslow = case("b1g", tab_slow, ideal)
    res["b1g_slow_reference"] = err_stats(lslow)
    info = {}
    for d in ("a", "b2"):
        info[d + "_with_accel_lpf_20"] = err_stats(case(d, tab, {}))
        info[d + "_motor_tau_5ms"] = err_stats(case(d, tab, ideal, VP.replace(tau_motor=0.005)))
    info["b1g_motor_tau_5ms"] = err_stats(case("b1g", tab, ideal, VP.replace(tau_motor=0.005)))
    for k, (mx, rms) in list(res.items()) + list(info.items()):
        print(f"  {k:22s} max |e| {mx:.4f} m  rms {rms:.4f} m")
    fig, ax = plt.subplots(figsize=(7, 4))
    for d, lbl in (("a", "a: RD4"), ("b2", "b2: RD3 + RD1"), ("b1g", "b1: RD2 + RD2")):
        ax.plot(logs[d].t, logs[d].pos_error, label=lbl)
    ax.plot(lslow.t, lslow.pos_error, "--", label="b1, reference omega 1.5")
    ax.set_yscale("log"); ax.set_ylim(1e-5, 1.0); ax.set_xlabel("t (s)"); ax.set_ylabel("|r_r - r| (m)"); ax.legend(); ax.grid()
    ax.set_title("Fig. 6.17: position tracking errors, ideal simulation (motor tau %.0f ms)" % (1e3 * VP.tau_motor))
    savefig(fig, "fig6_17_ideal_errors.png")
    holds = (res["a"][0] < res["b2"][0] and res["a"][1] < res["b2"][1] and 3.0 * res["b2"][0] < res["b1g"][0]
             and res["b1g_slow_reference"][0] < res["b1g"][0])
    meas = {k: {"max_m": v[0], "rms_m": v[1]} for k, v in res.items()}
    meas["sensitivity"] = {k: {"max_m": v[0], "rms_m": v[1]} for k, v in info.items()}
    return {"R-15": entry(_r(meas), "ideal sim, Fig. 6.12 trajectory: error RD4 (a) < RD3 (b2, close to a) << RD2 (b1); "
                                     "b1 error shrinks with a lower reference bandwidth", holds)}


def _navigation_nav():
    """nav_fn with the navigation of the flight core in the loop (``quad_estimation.navigation.Navigation``,
    VICON profile, configured as the stack flies it by ``quad_bringup.flight_stack.load_params``: the AHRS
    (§4.2.1) + the delayed-vision position observer (§8.1.1) with their start-up in motion): the controller
    flies the estimated position, velocity, attitude and bias-corrected rates once the estimate is valid (the
    true state until then, the estimators' alignment window). ``fn.gyro`` keeps the raw gyro samples."""
    from quad_bringup.flight_stack import load_params
    from quad_estimation.navigation import Navigation
    _, params = load_params("vicon")
    core = Navigation(VP, params, "vicon")

    def fn(plant, nav):
        s = plant.state
        for m in plant.measurements:
            core.push(m)
            if hasattr(m, "gyro"):
                fn.gyro.append(m.gyro)
        est = core.estimate(s.t)
        if est.valid:
            e = est.nav
            nav.r, nav.v, nav.q, nav.omega, nav.f_b = e.r.copy(), e.v.copy(), e.q.copy(), e.omega.copy(), e.f_b.copy()
            if fn.t_valid is None:
                fn.t_valid = s.t
            elif s.t > fn.t_valid + 0.5:        # after the estimators' start-up transient
                fn.att_err = max(fn.att_err, _qangle(nav.q, s.q))
        else:
            nav.r, nav.v, nav.q, nav.omega, nav.f_b = s.r.copy(), s.v.copy(), s.q.copy(), s.omega.copy(), s.f_b.copy()
        nav.t = s.t
    fn.gyro, fn.t_valid, fn.att_err = [], None, 0.0
    return fn


def _qangle(a, b):
    d = abs(float(np.dot(a, b)))
    return math.degrees(2.0 * math.acos(min(1.0, d)))


def at_rd4_gyro() -> dict:
    print("\n== R-16: RD4 vs b2 in the high-fidelity sim (Fig. 6.12 trajectory, turbulence, navigation in the loop)")
    t_end = 12.0 if not QUICK else 8.0
    tab = RefTable.from_model(FIG612_LIMITS, StepCommand((0.0, 0.0, -5.0), (20.0, 0.0, -5.0), 1.0), t_end, (0.0, 0.0, -5.0))
    rng_dps = VP.gyro_range_dps
    res = {}
    logs = {}

    def gust(t, plant, _done=[False]):
        if t < 0.01:
            _done[0] = False
        if not _done[0] and t >= 3.0:          # [A] 1-cosine gust, 8 m/s peak from the side, 1 s, during the dash
            plant.set_wind(gust=(0.0, 8.0, 0.0), gust_duration_s=1.0)
            _done[0] = True

    for case, events in (("turbulence", None), ("turbulence+gust", gust)):
        for d in ("a", "b2"):
            # [A] the VICON capture volume widened to cover the 20 m dash at 5 m (a simulation choice)
            sim = hifi(5, turbulence_sigma=[1.0, 1.0, 0.5], vision_profile="vicon", vicon_volume=[60.0, 20.0, 10.0],
                       vision_volume_center=[10.0, 0.0])
            sim.reset(r=(0.0, 0.0, -5.0), landed=False)
            fn = _navigation_nav()
            try:
                log, _ = run(d, sim, tab, t_end, nav_fn=fn, events=events)
                status = "ok"
            except (ValueError, FloatingPointError) as exc:   # the simulation itself failed (e.g. ground)
                log, status = None, f"aborted: {exc}"
            key = f"{d} ({case})"
            if log is not None:
                sat = np.abs(np.degrees(np.asarray(fn.gyro)[:, :2])) >= rng_dps * 0.999
                t_sat = float(np.any(sat, axis=1).sum() * DT)     # IMU samples at the control rate
                wmax = float(np.degrees(np.abs(log.omega[:, :2]).max()))
                emax = float(log.pos_error.max())
                lost = bool(emax > 5.0 or not np.all(np.isfinite(log.r)))
                res[key] = {"max_true_rate_dps": wmax, "gyro_saturated_s": t_sat, "max_pos_error_m": emax,
                            "max_attitude_error_deg": fn.att_err, "estimate_valid_at_s": fn.t_valid,
                            "lost_control": lost, "status": status}
                logs[key] = log
            else:
                res[key] = {"status": status}
            print(f"  {key}: {_r(res[key], 3)}")
    fig, ax = plt.subplots(figsize=(7, 4))
    for d in logs:
        ax.plot(logs[d].t, np.degrees(logs[d].omega[:, 1]), label=f"{d}: q true", lw=1.0)
    ax.axhline(rng_dps, color="k", ls=":"); ax.axhline(-rng_dps, color="k", ls=":", label="gyro range")
    ax.set_xlabel("t (s)"); ax.set_ylabel("deg/s"); ax.legend(); ax.grid()
    ax.set_title("R-16: pitch rate, RD4 vs b2, high-fidelity sim")
    savefig(fig, "at16_rd4_gyro.png")
    holds = any(res.get(f"a ({c})", {}).get("gyro_saturated_s", 0.0) > 0.0
                and res.get(f"b2 ({c})", {}).get("gyro_saturated_s", 1.0) == 0.0 for c in ("turbulence", "turbulence+gust"))
    return {"R-16": entry(_r(res, 3), "high-fidelity sim: RD4 rate-level feed-forward saturates the 400 deg/s gyro "
                                       "(attitude estimation fails, loss of stability); b2 does not", holds)}


def _table_3211(amp: float, t_end: float) -> RefTable:
    return RefTable.from_model({"v_max_xy": 10.0}, Command3211((0.0, 0.0, -5.0), (1.0, 0.0, 0.0), amp, 2.0), t_end,
                               (0.0, 0.0, -5.0))


def at_3211() -> dict:
    print("\n== R-17/19/20: 3-2-1-1 position input, high-fidelity sim")
    # [A] amplitude chosen so that the reference velocity peaks at 8 m/s (thesis: 'velocity peak reaches 8 m/s')
    lo, hi = 7.0, 12.0
    t_end = 23.0 if not QUICK else 16.0
    for _ in range(6 if not QUICK else 3):
        mid = 0.5 * (lo + hi)
        vpk = np.abs(_table_3211(mid, 16.0).v[:, 0]).max()
        lo, hi = (mid, hi) if vpk < 8.0 else (lo, mid)
    amp = 0.5 * (lo + hi)
    tab = _table_3211(amp, t_end)
    vpk = float(np.abs(tab.v[:, 0]).max())
    print(f"  amplitude {amp:.2f} m, t_unit 2 s: reference velocity peak {vpk:.2f} m/s")
    designs = ("b2", "b1g", "b1e", "g1", "g2", "h", "a")
    logs, res = {}, {}
    for d in designs:
        sim = hifi(6)
        sim.reset(r=(0.0, 0.0, -5.0), landed=False)
        logs[d], _ = run(d, sim, tab, t_end)
        mx, rms = err_stats(logs[d])
        # overshoot: largest excursion beyond the reference's extreme along x (reported, m)
        ov = float(np.max(np.abs(logs[d].r[:, 0])) - np.max(np.abs(tab.r[:, 0])))
        vmx = float(np.abs(logs[d].v_ref - logs[d].v).max())
        res[d] = {"max_err_m": mx, "rms_err_m": rms, "overshoot_m": ov, "max_vel_err_mps": vmx,
                  "max_rate_dps": float(np.degrees(np.abs(logs[d].omega[:, :2]).max()))}
        print(f"  {d:4s} max |e| {mx:.3f} m  rms {rms:.3f} m  overshoot {ov:+.3f} m  max vel err {vmx:.3f} m/s")
    t = logs["b2"].t
    fig, axs = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    axs[0].plot(t, logs["b2"].r_ref[:, 0], "k:", label="reference")
    for d, c in (("b1g", "r"), ("b1e", "m"), ("b2", "g")):
        axs[0].plot(t, logs[d].r[:, 0], c, label=d)
        axs[1].plot(t, logs[d].v[:, 0], c, label=d)
    axs[1].plot(t, logs["b2"].v_ref[:, 0], "k:")
    axs[0].set_ylabel("x (m)"); axs[1].set_ylabel("v_x (m/s)"); axs[1].set_xlabel("t (s)")
    axs[0].set_title(f"Figs. 6.18/6.19: 3-2-1-1 (amplitude {amp:.1f} m), b1 vs b2"); axs[0].legend(); axs[0].grid(); axs[1].grid()
    savefig(fig, "fig6_18_19_3211_b1_b2.png")
    fig, ax = plt.subplots(figsize=(8, 4))
    for d in ("b2", "g1", "g2", "h"):
        ax.plot(t, logs[d].pos_error, label=d)
    ax.set_xlabel("t (s)"); ax.set_ylabel("|r_r - r| (m)"); ax.legend(); ax.grid()
    ax.set_title("Fig. 6.23: position tracking errors b2, g1, g2, h (high-fidelity sim)")
    savefig(fig, "fig6_23_backstepping_errors.png")
    fig, axs = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    axs[0].plot(t, logs["b2"].ang_accel[:, 1], label="b2 omega_dot_d (q)")
    axs[0].set_ylabel("rad/s^2"); axs[0].legend(); axs[0].grid()
    axs[1].plot(t, logs["g2"].bs_term[:, 1], label="g2: [G3^T z3] (q)")
    axs[1].plot(t, logs["g1"].bs_term[:, 1], label="g1: [G3^T z3] (q)", alpha=0.7)
    axs[1].legend(); axs[1].grid(); axs[1].set_ylabel("rad/s^2")
    axs[2].plot(t, logs["h"].xi3_term[:, 1], label="h: [G3^T xi3] (q)")
    axs[2].legend(); axs[2].grid(); axs[2].set_ylabel("rad/s^2"); axs[2].set_xlabel("t (s)")
    axs[0].set_title("Fig. 6.24: control signals and Backstepping / CFB terms")
    savefig(fig, "fig6_24_terms.png")
    out = {}
    out["R-17"] = entry(_r({"velocity_peak_mps": vpk, "amplitude_m": amp, "b2": res["b2"], "b1g": res["b1g"], "b1e": res["b1e"]}, 3),
                         "3-2-1-1, 8 m/s peaks: b2 has less overshoot and tracking error than b1",
                         res["b2"]["max_err_m"] < min(res["b1g"]["max_err_m"], res["b1e"]["max_err_m"])
                         and res["b2"]["rms_err_m"] < min(res["b1g"]["rms_err_m"], res["b1e"]["rms_err_m"])
                         and res["b2"]["max_vel_err_mps"] < min(res["b1g"]["max_vel_err_mps"], res["b1e"]["max_vel_err_mps"]))
    four = {d: res[d]["rms_err_m"] for d in ("b2", "g1", "g2", "h")}
    four_max = {d: res[d]["max_err_m"] for d in ("b2", "g1", "g2", "h")}
    spread = max(four.values()) / min(four.values())
    spread_max = max(four_max.values()) / min(four_max.values())
    terms = {}
    for d in ("g1", "g2"):
        terms[d + "_bs_term_over_ang_accel"] = float(np.abs(logs[d].bs_term[:, :2]).max() / np.abs(logs[d].ang_accel[:, :2]).max())
    terms["h_xi3_term_over_ang_accel"] = float(np.abs(logs["h"].xi3_term[:, :2]).max() / np.abs(logs["h"].ang_accel[:, :2]).max())
    print(f"  b2/g1/g2/h rms spread {spread:.3f}, max-error spread {spread_max:.3f}; terms {_r(terms, 3)}")
    out["R-19"] = entry(_r({"rms_err_m": four, "max_err_m": four_max, "rms_spread": spread, "max_spread": spread_max,
                             "terms_relative": terms}, 4),
                         "b2, g1, g2, h almost the same, errors of the same magnitude (within 20 %); Backstepping and "
                         "xi3 terms negligible in the rate commands", spread <= 1.2 and spread_max <= 1.2)
    ndi = {d: res[d]["rms_err_m"] for d in ("b2", "b1g", "b1e", "a")}
    best_ndi = min(ndi, key=ndi.get)
    out["R-20"] = entry(_r({"rms_err_m_all": {d: res[d]["rms_err_m"] for d in designs}, "best_ndi": best_ndi}, 4),
                         "Table 6.1 ranking: b2 best overall (tracking performance among NDI; Backstepping at best equal)",
                         best_ndi == "b2" and four["b2"] <= 1.2 * min(four.values()))
    return out


# ---------------------------------------------------------------------------------------------
# §7: L1
# ---------------------------------------------------------------------------------------------
def at_l1() -> dict:
    print("\n== R-21: L1 on the b2 rate loop, 180 g mass at an arm tip (high-fidelity sim)")
    t_end = 9.0
    t_on, t_off = 3.0, 6.0
    tab = hold_table((0.0, 0.0, -5.0), t_end)
    sim = hifi(7)
    sim.reset(r=(0.0, 0.0, -5.0), landed=False)
    stack = TruthLoop(VP, "b2", l1=True, position_params=THESIS_LAW["b2"], rate_hz=1.0 / DT)
    est = np.zeros((int(round(t_end / DT)), 3))
    k = [0]

    def ev(t, plant, _st=[0]):
        if _st[0] == 0 and t >= t_on:
            plant.attach_mass(0.18, rotor=2)     # rotor 2: right arm (+y_B) -> roll disturbance
            _st[0] = 1
        elif _st[0] == 1 and t >= t_off:
            plant.release_mass()
            _st[0] = 2
        if k[0] < len(est):
            est[k[0]] = stack.rate.l1.adaptive
            k[0] += 1
    log = closed_loop(stack, sim, tab, t_end, DT, events=ev)
    t = log.t
    sl_on = (t > t_off - 1.0) & (t < t_off)
    p_hat = -est[:, 0]                                # adaptive term = -C(s) sigma_hat: the estimate is its negative
    settled = float(np.mean(p_hat[sl_on]))
    base = float(np.mean(p_hat[(t > t_on - 1.0) & (t < t_on)]))
    after = np.where((t > t_off) & (np.abs(p_hat - base) < 0.1 * abs(settled - base)))[0]
    t_ret = float(t[after[0]] - t_off) if len(after) else None
    emax = float(log.pos_error.max())
    # the same event without L1 (baseline b2 alone)
    sim = hifi(7)
    sim.reset(r=(0.0, 0.0, -5.0), landed=False)
    stack0 = TruthLoop(VP, "b2", l1=False, position_params=THESIS_LAW["b2"], rate_hz=1.0 / DT)
    st0 = [0]

    def ev0(t, plant):
        if st0[0] == 0 and t >= t_on:
            plant.attach_mass(0.18, rotor=2); st0[0] = 1
        elif st0[0] == 1 and t >= t_off:
            plant.release_mass(); st0[0] = 2
    try:
        log0 = closed_loop(stack0, sim, tab, t_end, DT, events=ev0)
        emax0 = float(log0.pos_error.max()) if np.all(np.isfinite(log0.r)) else float("inf")
    except ValueError as exc:
        log0, emax0 = None, f"aborted: {exc}"
    print(f"  without L1 (b2 alone): max position error {emax0}")
    print(f"  roll-acceleration estimate with the mass: {settled:.2f} rad/s^2 (baseline {base:.2f}); "
          f"return within 10 % after release: {t_ret} s; max position error {emax:.3f} m")
    fig, axs = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    axs[0].plot(t, p_hat, label="roll estimate (-omega_dot_a, p)")
    axs[0].axvline(t_on, color="k", ls=":"); axs[0].axvline(t_off, color="k", ls=":")
    axs[0].set_ylabel("rad/s^2"); axs[0].legend(); axs[0].grid()
    axs[1].plot(t, log.pos_error, label="b2 + L1")
    if log0 is not None:
        axs[1].plot(log0.t, log0.pos_error, label="b2 without L1")
    axs[1].legend(); axs[1].set_ylabel("|e| (m)"); axs[1].set_xlabel("t (s)"); axs[1].grid()
    axs[0].set_title("Fig. 7.4: L1 with a 180 g mass attached at 3 s, cut at 6 s")
    savefig(fig, "fig7_4_l1_mass.png")
    holds = abs(settled) > 0 and 1.0 <= abs(settled - base) <= 3.0 and t_ret is not None and t_ret <= 0.5 and emax < 0.5
    return {"R-21": entry(_r({"roll_estimate_with_mass_radps2": settled, "baseline_radps2": base,
                               "return_time_s": t_ret, "max_position_error_m": emax,
                               "max_position_error_without_l1_m": emax0,
                               "physics_note": "0.18 kg x g x 0.17 m / I_xx = %.0f rad/s^2 with the controller's inertia"
                                               % (0.18 * G0 * 0.17 / VP.inertia[0])}, 3),
                           "180 g at an arm tip: roll-acceleration estimate settles at ~2 rad/s^2; returns within 0.5 s "
                           "after the cut; position tracking maintained", holds)}


#: the sections in run order and the targets each measures (``--only``)
SECTIONS = {at_ch3: ("R-01", "R-02", "R-03"), at_ch5: ("R-04", "R-05", "R-06"), at_reference: ("R-10", "R-11"),
            at_b1: ("R-12", "R-13", "R-14"), at_ideal_rd: ("R-15",), at_rd4_gyro: ("R-16",),
            at_3211: ("R-17", "R-19", "R-20"), at_l1: ("R-21",)}


def main() -> None:
    global OUT, QUICK
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=os.path.join(ROOT, "bench", "out", "thesis"), help="folder for the PNG plots")
    ap.add_argument("--quick", action="store_true", help="shorter sweeps (smoke test)")
    ap.add_argument("--only", action="append", default=[], metavar="R-nn",
                    help="run only the section(s) that measure this target (repeatable), e.g. --only R-15")
    args = ap.parse_args()
    OUT, QUICK = args.out, args.quick
    t0 = time.time()
    results = {}
    sections = [fn for fn in SECTIONS if not args.only or any(t in SECTIONS[fn] for t in args.only)]
    if args.only and not sections:
        ap.error(f"no section measures {args.only}; targets: {sorted(t for v in SECTIONS.values() for t in v)}")
    for fn in sections:
        t1 = time.time()
        try:
            results.update(fn())
        except Exception as exc:  # keep the other targets; report the failure
            traceback.print_exc()
            results[fn.__name__] = {"measured": None, "claim": "", "holds": False, "error": repr(exc)}
        print(f"  ({fn.__name__}: {time.time() - t1:.1f} s)")
    n_hold = sum(1 for v in results.values() if v.get("holds"))
    print(f"\n{n_hold} of {len(results)} targets hold; plots in {OUT}; total {time.time() - t0:.0f} s")
    print(json.dumps(dict(sorted(results.items()))))


if __name__ == "__main__":
    main()
