"""Where one sim-loop flight spends its time: per-component CPU time per physics step, and a cProfile.

    ./quad env -- python bench/sim_loop_profile.py [--mission circle] [--sensors vicon] [--seed 1] [--cprofile]

Each component of :class:`quad_bringup.sim_loop.SimLoop` is timed by wrapping its entry point with a
``time.thread_time`` pair (CPU time of this thread, so other processes' load does not count; about 0.5 us of overhead per wrapped call, included in each component's
time): the plant (``Simulator.step``: dynamics, RK4, sensor models), the aiding samples
(``FlightStack.push``), navigation (``Navigation.push`` of the IMU sample + ``Navigation.estimate``),
the outer loop (``OuterLoop.step``: reference model + position design), the inner loop
(``InnerLoop.step``: supervisor, rate loop, L1, allocation), and the loop's accounting and recording
(``SimLoop._account``). The rest (loop bookkeeping, events, the stack's glue) is ``other``.
``--cprofile``: the top functions by own time of a second, profiled flight.

Last line: one JSON object with ``us_per_step`` (total and per component), ``sim_rtf`` (simulated
seconds per CPU second of the un-instrumented flight) and ``load_avg_1min``.
"""
import argparse
import cProfile
import io
import json
import os
import pstats
import sys
import time
from pathlib import Path


def _wrap(obj, name, acc, key):
    f = getattr(obj, name)
    pc = time.thread_time

    def timed(*a, **k):
        t0 = pc()
        try:
            return f(*a, **k)
        finally:
            acc[key] += pc() - t0
    setattr(obj, name, timed)


def instrumented_flight(args) -> dict:
    from quad_bringup import sim_loop

    acc = {"plant": 0.0, "aiding": 0.0, "nav_imu": 0.0, "nav_estimate": 0.0, "outer": 0.0, "inner": 0.0,
           "account": 0.0}

    def on_start(loop):
        _wrap(loop.sim, "step", acc, "plant")
        nav = loop.stack.nav
        _wrap(nav, "_push_imu", acc, "nav_imu")
        _wrap(nav, "estimate", acc, "nav_estimate")
        _wrap(loop.stack.outer, "step", acc, "outer")
        _wrap(loop.stack.inner, "step", acc, "inner")
        _wrap(loop, "_account", acc, "account")
        push = loop.stack.push
        stack = loop.stack

        def timed_push(s):
            t0 = time.thread_time()
            push(s)
            acc["aiding"] += time.thread_time() - t0
        stack.push = timed_push

    c0 = time.process_time()
    res = sim_loop.fly(args.mission, sensors=args.sensors, seed=args.seed, on_start=on_start)
    cpu = time.process_time() - c0
    steps = round(res.metrics["sim_time_s"] / 0.001)
    us = {k: 1e6 * v / steps for k, v in acc.items()}
    us["navigation"] = us["nav_imu"] + us["nav_estimate"] + us["aiding"]
    us["total"] = 1e6 * cpu / steps
    us["other"] = us["total"] - sum(acc.values()) * 1e6 / steps
    return {"us": us, "steps": steps, "cpu_s": cpu, "sim_s": res.metrics["sim_time_s"],
            "rmse_m": res.metrics["rmse_m"]}


def plain_flight(args) -> dict:
    from quad_bringup import sim_loop

    c0 = time.process_time()
    res = sim_loop.fly(args.mission, sensors=args.sensors, seed=args.seed)
    cpu = time.process_time() - c0
    return {"cpu_s": cpu, "sim_s": res.metrics["sim_time_s"], "rtf": res.metrics["sim_time_s"] / cpu,
            "rmse_m": res.metrics["rmse_m"]}


def cprofile_flight(args, top=25) -> list:
    from quad_bringup import sim_loop

    pr = cProfile.Profile()
    pr.enable()
    sim_loop.fly(args.mission, sensors=args.sensors, seed=args.seed)
    pr.disable()
    st = pstats.Stats(pr, stream=io.StringIO())
    total = sum(v[2] for v in st.stats.values())
    rows = sorted(((v[2], v[3], v[1], f"{Path(k[0]).name}:{k[1]}({k[2]})") for k, v in st.stats.items()),
                  reverse=True)[:top]
    return [{"fn": n, "own_s": round(o, 3), "cum_s": round(c, 3), "calls": calls,
             "share": round(o / total, 3) if total > 0 else None} for o, c, calls, n in rows]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mission", default="circle")
    ap.add_argument("--sensors", default="vicon")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--cprofile", action="store_true")
    a = ap.parse_args(argv)
    plain = plain_flight(a)
    ins = instrumented_flight(a)
    us = ins["us"]
    print(f"{a.mission} / {a.sensors} / seed {a.seed}: {ins['sim_s']:.1f} s simulated, {ins['steps']} steps; "
          f"un-instrumented flight {plain['cpu_s']:.2f} CPU s (RTF {plain['rtf']:.2f})", file=sys.stderr)
    print(f"{'component':<14}{'us/step':>10}{'share':>8}", file=sys.stderr)
    for k in ("plant", "aiding", "nav_imu", "nav_estimate", "outer", "inner", "account", "other", "total"):
        print(f"{k:<14}{us[k]:>10.1f}{100 * us[k] / us['total']:>7.1f}%", file=sys.stderr)
    line = {"mission": a.mission, "sensors": a.sensors, "seed": a.seed,
            "us_per_step": {k: round(v, 1) for k, v in us.items()},
            "sim_rtf": round(plain["rtf"], 3), "rmse_m": plain["rmse_m"],
            "load_avg_1min": os.getloadavg()[0]}
    if a.cprofile:
        prof = cprofile_flight(a)
        for p in prof:
            print(f"  {p['own_s']:8.3f} s own {p['cum_s']:8.3f} s cum {p['calls']:>8} {100 * (p['share'] or 0):5.1f} %"
                  f"  {p['fn']}", file=sys.stderr)
        line["cprofile_top"] = prof[:10]
    print(json.dumps(line))
    return 0


if __name__ == "__main__":
    sys.exit(main())
