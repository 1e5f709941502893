"""Open-loop agreement with rotorpy 3.0.0's Multirotor (same Hummingbird, aero off, same rotor speeds)."""
import numpy as np
import pytest

pytest.importorskip("rotorpy")

from quad_common.vehicle import mixing_matrix  # noqa: E402
from quad_sim import rotorpy_crosscheck as rc  # noqa: E402


def test_mapped_vehicle_has_rotorpy_allocation():
    qp = rc.rotorpy_params()
    vp = rc.vehicle_from_rotorpy(qp)
    from rotorpy.vehicles.multirotor import Multirotor
    veh = Multirotor(qp, aero=False)
    # rotorpy's f_to_TM: [T, Mx, My, Mz] (body x-y-z up). Ours: [L, M, N, T] in FRD; moments map through P.
    B = mixing_matrix(vp)
    ours_moments = B[:3]                       # per unit rotor force, FRD
    rp_moments = veh.f_to_TM[1:4]              # per unit rotor force, rotorpy body
    assert np.allclose(rc.P @ rp_moments, ours_moments, atol=1e-12)
    assert np.allclose(veh.f_to_TM[0], B[3])


def test_open_loop_positions_agree_with_rotorpy():
    r = rc.run(duration=2.0, time_ours_repeats=1)
    assert r["max_excursion_m"] > 0.5 and r["max_tilt_rad"] > 0.3  # the excitation really moves the vehicle
    assert r["max_pos_err_m"] < 0.01
    assert r["max_att_err_rad"] < 1e-4
