"""Benchmark of the reference models (thesis §6.3, R-10, R-11).

Run from /work/main:  .venv/bin/python bench/reference.py
Last line: one JSON object with fig612_max_abs, fig612_limits_ok, consistency_max_err_m,
naive_inconsistency, us_per_step (+ extras).
"""
import json
import math
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for pkg in ("quad_common", "quad_sim", "quad_reference", "quad_control", "quad_estimation"):
    sys.path.insert(0, os.path.join(ROOT, "src", pkg))

import numpy as np  # noqa: E402

from quad_reference import NaiveSecondOrderReference, ReferenceModel4, SecondOrderReference  # noqa: E402

FIG612 = dict(nonlinear_limits=False, v_max_xy=10.0, v_max_z=10.0, a_max_xy=15.0, a_max_z=15.0,
              j_max_xy=60.0, j_max_z=60.0, s_max_xy=400.0, s_max_z=400.0, speed_max=50.0, omega=8.0)
LIM612 = {"v": 10.0, "a": 15.0, "j": 60.0, "s": 400.0}


def integrate_snap(snaps, dt, r0=None):
    """Independent extended-precision integration of the held snap chain (exact polynomial)."""
    ld = np.longdouble
    r = np.zeros(3, ld) if r0 is None else np.array(r0, ld)
    v, a, j = np.zeros(3, ld), np.zeros(3, ld), np.zeros(3, ld)
    h = ld(dt)
    out = np.empty((len(snaps), 3), ld)
    for k, s in enumerate(snaps):
        s = s.astype(ld)
        r = r + v * h + a * h * h / 2 + j * h ** 3 / 6 + s * h ** 4 / 24
        v = v + a * h + j * h * h / 2 + s * h ** 3 / 6
        a = a + j * h + s * h * h / 2
        j = j + s * h
        out[k] = r
    return out


def fig612(params, t_end=10.0, dt=1e-3):
    rm = ReferenceModel4(params)
    rs, ss, mx = [], [], {"v": 0.0, "a": 0.0, "j": 0.0, "s": 0.0}
    for k in range(int(round(t_end / dt))):
        if k == int(round(1.0 / dt)):
            rm.set_goal([20.0, 0.0, 0.0])
        ss.append(rm.out.s.copy())      # the snap of this instant: the one the step holds
        o = rm.step(dt)
        rs.append(o.r.copy())
        for key, x in (("v", o.v), ("a", o.a), ("j", o.j), ("s", o.s)):
            mx[key] = max(mx[key], float(np.abs(x).max()))
    rs, ss = np.array(rs), np.array(ss)
    err = float(np.abs(integrate_snap(ss, dt) - rs).max())
    return mx, err, float(rs[-1, 0])


def consistency_3d(dt=2e-3):
    """Full nonlinear-limit model, 3-D steps with heading changes."""
    rm = ReferenceModel4({})
    goals = {0: ([8.0, -5.0, -4.0], 2.0), 2500: ([-6.0, 3.0, -1.0], -2.5), 5000: ([0.0, 0.0, -2.0], 0.0)}
    rs, ss = [], []
    for k in range(7500):
        if k in goals:
            rm.set_goal(*goals[k])
        ss.append(rm.out.s.copy())      # the snap of this instant: the one the step holds
        o = rm.step(dt)
        rs.append(o.r.copy())
    return float(np.abs(integrate_snap(np.array(ss), dt) - np.array(rs)).max())


def second_order(model_cls, dt=1e-3, t_end=4.0):
    """Fig. 6.9/6.10 case [A: w0 = 10, zeta = 1, 10 m step at t = 1 s], x' limit 5, x'' limit 100."""
    m = model_cls(10.0, 1.0, xdot_max=5.0, xddot_max=100.0)
    x = xd = 0.0
    worst = 0.0
    t_sat = None
    max_xdd_on_limit = 0.0
    for k in range(int(round(t_end / dt))):
        if k == int(round(1.0 / dt)):
            m.set_command(10.0)
        m.step(dt)
        a = m.xddot
        x += xd * dt + 0.5 * a * dt * dt
        xd += a * dt
        worst = max(worst, abs(m.x - x))
        if abs(m.xdot) >= 5.0 - 1e-9:
            if t_sat is None:
                t_sat = (k + 1) * dt
            max_xdd_on_limit = max(max_xdd_on_limit, abs(a))
    return worst, t_sat, max_xdd_on_limit


def timing(params, n=20000, dt=2e-3):
    rm = ReferenceModel4(params)
    goals = [([6.0, 4.0, -3.0], 1.5), ([-6.0, -2.0, -1.0], -2.0)]
    best = math.inf
    for _rep in range(3):
        t0 = time.perf_counter()
        for k in range(n):
            if k % 5000 == 0:
                rm.set_goal(*goals[(k // 5000) % 2])
            rm.step(dt)
        best = min(best, (time.perf_counter() - t0) / n * 1e6)
    return best


def main():
    mx, err, r_end = fig612(FIG612)
    ok = all(mx[k] <= LIM612[k] * (1 + 1e-9) for k in LIM612)
    mx_thesis, err_thesis, _ = fig612(dict(FIG612, strict_limits=False))
    ok_thesis = all(mx_thesis[k] <= LIM612[k] * (1 + 1e-9) for k in LIM612)
    err3d = consistency_3d()
    naive, t_sat_naive, xdd_naive = second_order(NaiveSecondOrderReference)
    cons2, _, xdd_cons = second_order(SecondOrderReference)
    us_nl = timing({})
    us_lin = timing({"nonlinear_limits": False})

    print("Fig. 6.12 case: 20 m step at t = 1 s, limits v 10, a 15, jerk 60, snap 400, omega = 8 rad/s")
    print(f"  strict limits (default):  max |v| {mx['v']:.4f}  |a| {mx['a']:.4f}  |j| {mx['j']:.4f}  "
          f"|s| {mx['s']:.4f}  limits ok: {ok}; final r {r_end:.6f} m")
    print(f"  thesis cascade verbatim: max |v| {mx_thesis['v']:.4f}  |a| {mx_thesis['a']:.4f}  |j| {mx_thesis['j']:.4f}  "
          f"|s| {mx_thesis['s']:.4f}  limits ok: {ok_thesis}")
    print(f"  consistency (r vs integrated snap, long double): {err:.3e} m; 3-D nonlinear run {err3d:.3e} m")
    print("Fig. 6.9/6.10 case (2nd order, x' limit 5, x'' limit 100):")
    print(f"  naive integrator limits: |x - double integral of x''| up to {naive:.3f} m; x' saturates at "
          f"t = {t_sat_naive:.3f} s with |x''| up to {xdd_naive:.1f} while saturated")
    print(f"  consistent structure (Fig. 6.8): {cons2:.3e} m")
    print(f"ReferenceModel4.step: {us_nl:.2f} us with nonlinear limits, {us_lin:.2f} us linear only")
    result = {
        "fig612_max_abs": {k: round(v, 6) for k, v in mx.items()},
        "fig612_limits_ok": bool(ok),
        "consistency_max_err_m": err,
        "consistency_3d_nonlinear_max_err_m": err3d,
        "naive_inconsistency": naive,
        "naive_t_saturation_s": t_sat_naive,
        "consistent_2nd_order_inconsistency": cons2,
        "fig612_thesis_verbatim_max_abs": {k: round(v, 6) for k, v in mx_thesis.items()},
        "fig612_thesis_verbatim_limits_ok": bool(ok_thesis),
        "us_per_step": round(us_nl, 3),
        "us_per_step_linear": round(us_lin, 3),
    }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
