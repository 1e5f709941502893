#!/usr/bin/env python3
"""Stability margins of every b2 loop as flown, per vehicle, and one margin checked in closed loop.

Vehicles: every vehicle file in config/ (a ``/**`` vehicle block: the Hummingbird, the Pelican) and a
rotorpy-parameter vehicle (``quad_bringup.adapters.vehicle_from_params`` of rotorpy's parameter set, 5 ms motor,
``thrust_min = 0``) with the loops the rotorpy adapter flies (``FlatOutputController``, default parameters).
The gains analysed are the ones that fly: the flight core's inner loop and position loop are built from the
nodes' parameter blocks exactly as ``./quad fly`` configures them (``quad_bringup.flight_stack.load_params``),
and their ``gains`` (one design, ``quad_control.gains.flight_gains``: both loops must hold the same values) and
loop elements are read back. The loop models are ``quad_control.margins`` (rate loop with L1, horizontal and
vertical RD3 loops;
1 kHz hold, one sample of computation delay, the position loop's hold, the accelerometer low-pass, the
VICON observer).

Closed-loop check (Hummingbird): a delay is injected into the gyro sample the rate loop uses
(in-process loop: plant ``quad_sim.simulator.Simulator`` with true states, the flown RD3 position loop at
its rate and RD1 + L1 rate loop at 1 kHz with the flown blocks, hover after a small rate kick) and raised
(bisection, 1 ms) until the oscillation grows; the model's prediction is the smallest gyro delay at which a
loop's phase margin reaches 0 (the in-process loop has no computation delay besides the hold). The ratio
model / sim is reported.

    ./quad bench margins [--quick]

Last line: JSON with min_phase_margin_deg, min_gain_margin_db (over every loop of every vehicle),
model_vs_sim_delay_margin_ratio and the per-vehicle / per-loop detail.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections import deque
from dataclasses import replace

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for _p in ("quad_common", "quad_sim", "quad_reference", "quad_control", "quad_estimation", "quad_bringup"):
    _d = os.path.join(_ROOT, "src", _p)
    if _d not in sys.path:
        sys.path.insert(0, _d)

import numpy as np  # noqa: E402

from quad_bringup.flight_stack import load_params  # noqa: E402
from quad_common.types import NavState, RefState  # noqa: E402
from quad_common.vehicle import VehicleParams  # noqa: E402
from quad_control.inner_loop import InnerLoop  # noqa: E402
from quad_control.margins import b2_margins  # noqa: E402
from quad_control.position_loop import PositionLoop  # noqa: E402
from quad_control.position_rd3 import PositionControllerRD3  # noqa: E402
from quad_control.rate_rd1 import RateController  # noqa: E402
from quad_sim.simulator import Simulator  # noqa: E402

PLANT = {"imu_enabled": False, "vision_profile": "none", "gps_enabled": False, "baro_enabled": False,
         "mag_enabled": False, "ground_enabled": False, "drag_enabled": False}


def vehicle_files() -> list:
    """Names of the vehicle parameter files in config/ (those with a ``/**`` vehicle block)."""
    import yaml
    out = []
    for f in sorted(os.listdir(os.path.join(_ROOT, "config"))):
        if f.endswith(".yaml"):
            with open(os.path.join(_ROOT, "config", f)) as fh:
                doc = yaml.safe_load(fh) or {}
            if ((doc.get("/**") or {}).get("ros__parameters") or {}).get("vehicle"):
                out.append(f[:-5])
    return out


def vehicle_config(name: str, vehicle: VehicleParams | None = None) -> dict:
    """The flight core as ``./quad fly`` configures it from config/<name>.yaml (``flight_stack.load_params``):
    the rate controller's inner loop and the position controller's position loop, built from their node
    parameter blocks exactly as the nodes build them; ``vehicle`` replaces the file's vehicle model."""
    vp, params = load_params(vehicle=name)
    vp = vehicle if vehicle is not None else vp
    return {"vehicle": vp, "inner": InnerLoop(vp, params["rate_controller"]),
            "position": PositionLoop(vp, params["position_controller"])}


def rotorpy_config() -> dict:
    """A rotorpy-parameter vehicle (5 ms motor, thrust_min = 0) as a user plugging the flight core into rotorpy
    flies it: the loops of ``quad_bringup.adapters.FlatOutputController`` with its default parameters
    (``vehicle_from_params``, the thrust range capped so the reference models can hover; the parameter
    layer's defaults, e.g. the vertical bandwidth from the motor rule, ``gains.pos_z_candidate = motor``)."""
    from quad_bringup.adapters import FlatOutputController
    from quad_sim.rotorpy_crosscheck import rotorpy_params
    ctrl = FlatOutputController(rotorpy_params())
    return {"vehicle": ctrl.vehicle, "inner": ctrl.inner, "position": ctrl.outer.position}


RATE_FIELDS = ("K_omega", "K_f", "yaw_kp", "l1_ksp", "l1_omega_c")


def flown_gains(cfg: dict):
    """(B2Gains, LoopElements) that fly: the gains the two loops were built with (``gains.flight_gains``, one
    design): the rate loop's from the inner loop, the position loops' from the position loop (the rate-loop
    gains the position loop's design assumed must be the inner loop's), and the position loop's elements
    (its accelerometer filter) with the inner loop's L1 block."""
    gi, gp = cfg["inner"].gains, cfg["position"].gains
    diff = [f for f in RATE_FIELDS if getattr(gi, f) != getattr(gp, f)]
    if diff:
        raise SystemExit(f"the position loop was designed around other rate-loop gains than the inner loop flies: "
                         f"{', '.join(f'{f} {getattr(gp, f)} / {getattr(gi, f)}' for f in diff)}")
    ep, ei = cfg["position"].loop_elements, cfg["inner"].loop_elements
    el = ep.with_(l1_enabled=ei.l1_enabled, l1_actuator_model=ei.l1_actuator_model, sample_time=ei.sample_time)
    return replace(gp, **{f: getattr(gi, f) for f in RATE_FIELDS}), el


# ---------------------------------------------------------------------------- closed-loop delay check

def _trial(vp, g, cfg, delay_steps: int, T: float = 4.0) -> float:
    """Growth ratio of the roll/pitch-rate envelope (last quarter / second quarter) with a gyro delay
    (inf: diverged, or an oscillation grown beyond 0.5 rad/s, where the rate limits bound it)."""
    sim = Simulator(vp, PLANT, seed=1)
    sim.reset(r=(0.0, 0.0, -5.0), landed=False, omega=(0.03, -0.02, 0.0))
    # the flown cores with the flown blocks and gains (the loops' own objects carry state: fresh ones per trial)
    ib, pb = cfg["inner"].blocks, cfg["position"].blocks
    rc = RateController(vp, ib["rate"], gains=g, l1_params=ib["l1"], allocation_params=ib["allocation"])
    pc = PositionControllerRD3(vp, pb["position"], gains=g, heading_params=pb["heading"])
    ref = RefState(r=np.array([0.0, 0.0, -5.0]))
    buf = deque()
    dt = sim.dt
    kp = max(1, int(round(cfg["position"].period / dt)))     # the position loop's rate (its sample hold)
    env = []
    for k in range(int(round(T / dt))):
        st = sim.state
        if k % kp == 0:
            nav = NavState(r=st.r, v=st.v, q=st.q, omega=st.omega, f_b=st.f_b, t=k * dt)
            rc.set_command(pc.step(nav, ref, kp * dt))
        buf.append(st.omega)
        w = buf.popleft() if len(buf) > delay_steps else buf[0]
        sim.step(rc.step(w, dt).n)
        if not np.all(np.isfinite(st.omega)) or abs(st.r[2] + 5.0) > 20.0:
            return math.inf
        env.append(float(np.abs(st.omega[:2]).max()))
    e = np.array(env)
    n = len(e)
    if e.max() > 0.5:        # 17x the kick: a grown (rate-limited) oscillation
        return math.inf
    return float(e[3 * n // 4:].max() / max(e[n // 4: n // 2].max(), 1e-12))


def sim_delay_margin(vp, g, cfg, lo: int = 2, hi: int = 80, T: float = 4.0) -> tuple:
    """Smallest injected gyro delay (ms, 1 kHz steps) at which the closed loop destabilises (bisection)."""
    trials = {}
    if _trial(vp, g, cfg, lo, T) > 1.0:
        return float(lo), trials
    while hi - lo > 1:
        mid = (lo + hi) // 2
        r = _trial(vp, g, cfg, mid, T)
        trials[mid] = round(r, 4) if math.isfinite(r) else None
        if r > 1.0:
            hi = mid
        else:
            lo = mid
    return float(hi), trials


def model_delay_margin(g, el, hi: float = 0.08) -> float:
    """Smallest gyro delay (s) at which some loop's phase margin reaches 0 (bisection, 0.05 ms)."""
    def stable(d):
        m = b2_margins(g, el.with_(compute_delay=0.0, gyro_delay=d))
        return min(v.pm for v in m.values()) > 0.0 and min(v.gm for v in m.values()) > 0.0
    lo = 0.0
    if stable(hi):
        return hi
    while hi - lo > 5e-5:
        mid = 0.5 * (lo + hi)
        if stable(mid):
            lo = mid
        else:
            hi = mid
    return hi


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="shorter closed-loop trials (3 s)")
    a = ap.parse_args(argv)
    cfgs = {name: vehicle_config(name) for name in vehicle_files()}
    cfgs["rotorpy"] = rotorpy_config()
    hb = cfgs["hummingbird"]
    detail = {}
    pm_all, gm_all = [], []
    print(f"{'vehicle':<12}{'loop':<12}{'w_c rad/s':>10}{'PM deg':>9}{'GM dB':>8}{'DM ms':>8}   gains")
    flown = {}
    for name, cfg in cfgs.items():
        g, el = flown_gains(cfg)
        flown[name] = (g, el)
        m = b2_margins(g, el)
        gains_txt = (f"K_omega {g.K_omega[0]:.3g}, omega_c {g.l1_omega_c:.3g}, omega_xy {g.K2[0] / 3:.3g}, "
                     f"omega_z {g.K2[2] / 3:.3g}, tau_m {1e3 * el.tau_motor:.3g} ms, accel lpf {el.accel_lpf_omega:g} "
                     f"({el.fz_source})")
        detail[name] = {"gains": {"rate_omega_xy": round(g.K_omega[0], 3), "l1_omega_c": round(g.l1_omega_c, 3),
                                  "pos_omega_xy": round(g.K2[0] / 3, 3), "pos_omega_z": round(g.K2[2] / 3, 3)},
                        "loops": {k: v.as_dict() for k, v in m.items()}}
        for i, (k, v) in enumerate(m.items()):
            pm_all.append(v.pm)
            gm_all.append(v.gm)
            print(f"{name if i == 0 else '':<12}{k:<12}{v.crossover_rad_s or float('nan'):>10.2f}{v.pm:>9.1f}"
                  f"{v.gm:>8.1f}{1e3 * (v.delay_margin_s or 0.0):>8.1f}   {gains_txt if i == 0 else ''}")
    # closed-loop check of the gyro-delay margin (Hummingbird)
    g, el = flown["hummingbird"]
    vp = hb["vehicle"]
    dm_model = model_delay_margin(g, el)
    dm_sim, trials = sim_delay_margin(vp, g, hb, T=3.0 if a.quick else 4.0)
    ratio = (1e3 * dm_model) / dm_sim if dm_sim > 0.0 else None
    print(f"gyro delay that destabilises the Hummingbird: model {1e3 * dm_model:.1f} ms, closed-loop simulation "
          f"{dm_sim:.0f} ms (growth ratio per trial {trials}); ratio {ratio:.3f}")
    out = {"min_phase_margin_deg": round(min(pm_all), 2), "min_gain_margin_db": round(min(gm_all), 2),
           "model_vs_sim_delay_margin_ratio": round(ratio, 3) if ratio is not None else None,
           "delay_margin_model_ms": round(1e3 * dm_model, 2), "delay_margin_sim_ms": dm_sim,
           "targets_met": bool(min(pm_all) >= 45.0 and min(gm_all) >= 6.0 and ratio is not None
                               and 0.8 <= ratio <= 1.25),
           "vehicles": detail}
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
