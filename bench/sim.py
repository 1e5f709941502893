"""Benchmark of the quad_sim core: rotorpy cross-check, speed, hover trim.

Run from /work/main:  .venv/bin/python bench/sim.py
Last line: one JSON object with max_pos_err_vs_rotorpy_m, speedup_vs_rotorpy, rtf_1khz, hover_trim_err_pct.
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

from quad_common.vehicle import VehicleParams  # noqa: E402
from quad_sim import rotorpy_crosscheck as rc  # noqa: E402
from quad_sim.simulator import Simulator  # noqa: E402


def rtf_run(params, duration=10.0, landed=False, seed=0):
    """Real-time factor of Simulator.step at 1 kHz with a varying command; returns (rtf, us/step, counts)."""
    sim = Simulator(VehicleParams(), params, seed=seed)
    if landed:
        sim.reset(landed=True)
        n = np.zeros(4)
    else:
        sim.reset(r=(0.0, 0.0, -1.0), landed=False)
        n = sim.hover_rotor_speeds()
    steps = int(round(duration / sim.dt))
    cmds = [tuple(float(x) for x in n * (1.0 + 0.02 * math.sin(0.003 * k + i))) for k in range(steps)
            for i in (0,)]
    counts = {}
    step = sim.step
    t0 = time.perf_counter()
    for c in cmds:
        step(c)
        for m in sim.measurements:
            counts[type(m).__name__] = counts.get(type(m).__name__, 0) + 1
    wall = time.perf_counter() - t0
    return duration / wall, wall / steps * 1e6, counts


def hover_trim_error_pct():
    """Hover rotor speed found on the model (bisection on the simulated vertical acceleration with four
    equal rotor speeds) vs the analytic n = (m g / (4 k_n))^(1/p) (eq. 4.38); for p = 2 and p = 1.5."""
    worst = 0.0
    rows = []
    for vp in (VehicleParams(), rc.vehicle_from_rotorpy(rc.rotorpy_params()), VehicleParams(rotor_exponent=1.5)):
        sim = Simulator(vp, dict(rc.CROSSCHECK_SIM_PARAMS))
        lo, hi = 0.0, 1.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            sim.reset(r=(0.0, 0.0, -10.0), landed=False, n=[mid] * 4)
            if sim.state.acc[2] > 0.0:  # still sinking (NED)
                lo = mid
            else:
                hi = mid
        n_model = 0.5 * (lo + hi)
        n_analytic = (vp.mass * 9.81 / (4.0 * vp.k_n)) ** (1.0 / vp.rotor_exponent)
        err = abs(n_model / n_analytic - 1.0) * 100.0
        worst = max(worst, err)
        rows.append((vp.rotor_layout, vp.rotor_exponent, n_model, n_analytic, n_model * vp.omega_max, err))
    return worst, rows


def main():
    print("== open-loop cross-check against rotorpy 3.0.0 Multirotor (Hummingbird, aero off, 1 kHz, 2 s) ==")
    r = rc.run(duration=2.0, dt=0.001, time_ours_repeats=3)
    print(f"  excitation: hover {r['w_hover_rad_s']:.1f} rad/s + roll/pitch/yaw doublets; max excursion "
          f"{r['max_excursion_m']:.3f} m, max tilt {math.degrees(r['max_tilt_rad']):.1f} deg")
    print(f"  max |r_ours - P r_rotorpy| = {r['max_pos_err_m']:.3e} m, max attitude error "
          f"{r['max_att_err_rad']:.3e} rad")
    print(f"  rotorpy Multirotor.step: {r['rotorpy_us_per_step']:.0f} us/step (RTF {r['rotorpy_rtf']:.2f}); "
          f"ours (plant only): {r['ours_us_per_step']:.1f} us/step (RTF {r['ours_rtf']:.1f})")
    speedup = r["ours_rtf"] / r["rotorpy_rtf"]
    print(f"  speed-up {speedup:.1f}x")

    print("== real-time factor of the core at 1 kHz ==")
    all_on = {"imu_enabled": True, "imu_rate_hz": 1000.0, "vision_profile": "vicon", "gps_enabled": True,
              "baro_enabled": True, "mag_enabled": True, "turbulence_sigma": [1.0, 1.0, 0.5],
              "wind_mean": [2.0, 0.0, 0.0], "gyro_bandwidth_hz": 0.0,
              "vicon_volume": [200.0, 200.0, 100.0], "webcam_volume": [200.0, 200.0, 100.0]}  # never leave it
    rtf_all, us_all, counts = rtf_run(all_on, duration=10.0)
    print(f"  all sensors (IMU 1 kHz, VICON, GPS, baro, mag) + drag + wind/turbulence, flying: "
          f"{us_all:.1f} us/step, RTF {rtf_all:.1f}; records {counts}")
    rtf_plant, us_plant, _ = rtf_run(dict(rc.CROSSCHECK_SIM_PARAMS, drag_enabled=True), duration=5.0)
    print(f"  plant only (drag on): {us_plant:.1f} us/step, RTF {rtf_plant:.1f}")
    rtf_bw, us_bw, _ = rtf_run(dict(all_on, gyro_bandwidth_hz=100.0, accel_bandwidth_hz=50.0,
                                    imu_position=[0.01, 0.0, 0.02]), duration=5.0)
    print(f"  all sensors + IMU bandwidth filters + lever arm: {us_bw:.1f} us/step, RTF {rtf_bw:.1f}")
    rtf_gnd, us_gnd, _ = rtf_run(all_on, duration=5.0, landed=True)
    print(f"  all sensors, resting on the ground (4 contact points evaluated): {us_gnd:.1f} us/step, RTF {rtf_gnd:.1f}")
    wc = dict(all_on, vision_profile="webcam")
    rtf_wc, us_wc, _ = rtf_run(wc, duration=5.0)
    print(f"  all sensors with the webcam profile: {us_wc:.1f} us/step, RTF {rtf_wc:.1f}")

    print("== hover trim ==")
    trim_err, rows = hover_trim_error_pct()
    for layout, p, nm, na, w, e in rows:
        print(f"  layout {layout:4s} p={p}: model n={nm:.9f}, analytic n={na:.9f} ({w:.2f} rad/s), error {e:.2e} %")

    out = {"max_pos_err_vs_rotorpy_m": r["max_pos_err_m"], "max_att_err_vs_rotorpy_rad": r["max_att_err_rad"],
           "speedup_vs_rotorpy": speedup, "rotorpy_us_per_step": r["rotorpy_us_per_step"],
           "ours_plant_us_per_step": r["ours_us_per_step"], "rtf_1khz": rtf_all, "us_per_step_all_sensors": us_all,
           "rtf_1khz_on_ground": rtf_gnd, "rtf_1khz_plant_only": rtf_plant, "hover_trim_err_pct": trim_err}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
