"""The kernels of quad_common.kernels give the results of the Python paths they replace, to 1e-12.

* The plant's RK4 step (quad_sim.plant_kernels.rk4_step) against QuadDynamics' derivative closure:
  hover and manoeuvre with wind and drag, ground contact, a CG offset (the 6x6 mass matrix of eq. 4.1),
  rotor exponent 1.5.
* The AHRS covariance propagation (quad_estimation.ahrs_kernels.propagate_cov) against AhrsEskf's.

In-process the kernel functions run as Python (the arithmetic, operation for operation); with numba
installed a subprocess with ``QUAD_KERNELS=1`` runs the same comparison with the compiled machine code
(marked slow: ``./quad test --all``).
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

TOL = 1e-12


def _plant_pair(offset: bool, p_exp: float, z0: float):
    from quad_common.vehicle import VehicleParams
    from quad_sim.dynamics import DYNAMICS_PARAMS, QuadDynamics

    cfg = {p.name: p.default for p in DYNAMICS_PARAMS}
    pair = []
    for compiled in (True, False):
        d = QuadDynamics(VehicleParams(rotor_exponent=p_exp), cfg)
        if offset:
            m, _, inertia = d.mass_properties()
            d.set_mass_properties(1.1 * m, [0.01, -0.02, 0.005], inertia)
        d.compiled = compiled
        d.s[2] = z0                         # -0.02: gear points in ground contact; -1: in flight
        d.n = [0.3, 0.3, 0.3, 0.3]
        pair.append(d)
    return pair


def plant_deviation(steps: int = 400) -> float:
    """Largest |kernel - Python| over state, rotor speeds, derivative and contact flag, all scenarios."""
    worst = 0.0
    contacts = set()
    for offset, p_exp, z0 in ((False, 2.0, -0.02), (True, 2.0, -1.0), (True, 1.5, -0.02), (False, 1.5, -1.0)):
        a, b = _plant_pair(offset, p_exp, z0)
        for k in range(steps):
            c = [min(1.0, max(0.0, 0.5 + 0.25 * math.sin(0.02 * k + i))) for i in range(4)]
            w, wn = (0.5, -0.3, 0.1 * math.sin(0.01 * k)), (0.5, -0.3, 0.1 * math.sin(0.01 * (k + 1)))
            a.step(*c, w, wn)
            b.step(*c, w, wn)
            assert a.contact == b.contact
            contacts.add(a.contact)
            worst = max(worst, max(abs(x - y) for x, y in zip(a.s + a.n + list(a.k1), b.s + b.n + list(b.k1))))
    assert contacts == {True, False}, "the scenarios must cover flight and ground contact"
    return worst


def ahrs_deviation(steps: int = 400) -> float:
    import quad_estimation.ahrs_eskf as ae

    saved = ae._COMPILED
    try:
        worst = 0.0
        for bias in (True, False):
            a, b = (ae.AhrsEskf({"estimate_gyro_bias": bias}) for _ in range(2))
            for k in range(steps):
                t = 0.001 * k
                g = (0.3 * math.sin(3.0 * t), -0.2 * math.cos(2.0 * t), 0.1 + 3.0 * (k == 30))
                for est, compiled in ((a, True), (b, False)):
                    ae._COMPILED = compiled
                    est.predict(t, g)
                    if k % 3 == 0:
                        est._propagate_cov()
                worst = max(worst, max(abs(x - y) for x, y in zip(a._P, b._P)))
            assert a._n == (6 if bias else 3)
        return worst
    finally:
        ae._COMPILED = saved


def test_plant_kernel_matches_python_path():
    assert plant_deviation(30) <= TOL


def test_ahrs_kernel_matches_python_path():
    assert ahrs_deviation(40) <= TOL


@pytest.mark.slow                   # a subprocess importing numba and loading (or compiling) the kernels
def test_compiled_kernels_match_python_path():
    pytest.importorskip("numba", reason="numba is not installed: the compiled kernels are not in use")
    env = dict(os.environ, QUAD_KERNELS="1")
    out = subprocess.run([sys.executable, str(Path(__file__).resolve())], env=env, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    enabled, plant, ahrs = out.stdout.split()[-3:]
    assert enabled == "True"
    assert float(plant) <= TOL and float(ahrs) <= TOL


if __name__ == "__main__":          # the compiled comparison (run by the last test with QUAD_KERNELS=1)
    from quad_common import kernels

    print(kernels.enabled(), plant_deviation(), ahrs_deviation())
