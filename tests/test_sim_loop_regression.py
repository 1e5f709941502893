"""The sim loop's flights stay what they were: two short fixed-seed flights (VICON observer with wind,
turbulence and the thesis §7.3 arm mass; GPS EKF) reproduce the stored trajectories to 1e-9 relative.

The reference (``tests/data/sim_loop_reference.npz``) was flown by the code before the hot paths of the
flight stack and the plant were rewritten for speed; a rewrite that changes more than float round-off
(an equation, an order of operations with a threshold behind it, a random draw) fails here.
Regenerate only for an intended change of behaviour: ``./quad env -- python tests/test_sim_loop_regression.py``."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

REF = Path(__file__).parent / "data" / "sim_loop_reference.npz"
SERIES = ("t", "r", "v", "q", "r_est", "r_ref", "n", "pos_std")
RTOL = 1e-9

pytestmark = pytest.mark.slow          # two closed-loop flights (~40 simulated s): ./quad test --all


def _flights() -> dict:
    from quad_bringup.sim_loop import Event, fly

    vicon = fly("circle", sensors="vicon", design="b2", l1=True, seed=5, laps=1.0, record_every=20,
                sim_params={"wind_mean": [0.4, -0.3, 0.0], "turbulence_sigma": [0.1, 0.1, 0.05]},
                events=[Event(0.5, "attach_mass", {"mass_kg": 0.1, "rotor": 2})])
    gps = fly("hover", sensors="gps", design="b2", l1=True, seed=2, laps=0.2, record_every=20)
    return {"vicon": vicon, "gps": gps}


def _arrays(res) -> dict:
    return {k: np.asarray(getattr(res, k), dtype=float) for k in SERIES} | {"state": res.state.astype(float)}


@pytest.fixture(scope="module")
def flights():
    pytest.importorskip("quad_estimation.navigation")
    return _flights()


@pytest.mark.parametrize("name", ["vicon", "gps"])
def test_trajectory_unchanged(flights, name):
    ref = np.load(REF)
    res = flights[name]
    assert not res.metrics["crashed"], res.metrics["cause"]
    for k, a in _arrays(res).items():
        b = ref[f"{name}.{k}"]
        assert a.shape == b.shape, (name, k, a.shape, b.shape)
        fin = np.isfinite(b)
        assert np.array_equal(fin, np.isfinite(a)), (name, k, "NaN/inf pattern differs")
        scale = np.maximum(np.abs(b[fin]), 1e-3)       # relative, with an absolute floor near zero (1e-12)
        err = np.abs(a[fin] - b[fin]) / scale
        assert err.size == 0 or err.max() <= RTOL, f"{name}.{k}: max relative deviation {err.max():.3g}"


if __name__ == "__main__":
    out = {}
    for name, res in _flights().items():
        for k, a in _arrays(res).items():
            out[f"{name}.{k}"] = a
        print(name, res.metrics, file=sys.stderr)
    np.savez_compressed(REF, **out)
    print(f"wrote {REF}")
