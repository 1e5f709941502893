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
    # the same model integrated by two integrators: 5e-8 m / 3e-8 rad (a 0.05 % mass mismatch moves the
    # position by 1 cm)
    assert r["max_pos_err_m"] < 1e-6, r["max_pos_err_m"]
    assert r["max_att_err_rad"] < 1e-6, r["max_att_err_rad"]


def test_drag_mapping_matches_rotorpy_rotor_drag_at_hover():
    """drag_from_rotorpy: rotorpy's summed rotor drag (H force) at the hover rotor speeds is -D v_B (FRD via P)."""
    from rotorpy.vehicles.multirotor import Multirotor
    qp = rc.rotorpy_params()
    d_lin, d_quad = rc.drag_from_rotorpy(qp)
    veh = Multirotor(qp, aero=True)
    w_h = np.sqrt(qp["mass"] * 9.81 / (4.0 * qp["k_eta"]))
    v_rp = np.array([0.3, -0.2, 0.1])                              # small airspeed, body frame (rotorpy)
    F_aero, _ = veh.compute_body_wrench(np.zeros(3), np.full(4, w_h), v_rp)
    F_noaero, _ = Multirotor(qp, aero=False).compute_body_wrench(np.zeros(3), np.full(4, w_h), v_rp)
    F = F_aero - F_noaero
    # remove the parasitic (quadratic) and the translational-lift parts, which are second order here
    F_par = -np.linalg.norm(v_rp) * np.diag([qp["c_Dx"], qp["c_Dy"], qp["c_Dz"]]) @ v_rp
    F_lift = np.array([0.0, 0.0, 4.0 * qp["k_h"] * (v_rp[0] ** 2 + v_rp[1] ** 2)])
    F_rotor = F - F_par - F_lift
    np.testing.assert_allclose(rc.P @ F_rotor, -np.array(d_lin) * (rc.P @ v_rp), rtol=1e-9, atol=1e-12)
    assert d_lin[0] == pytest.approx(0.2233, rel=1e-3) and d_lin[2] == pytest.approx(0.4354, rel=1e-3)
    assert rc.vehicle_from_rotorpy(qp).drag_linear == d_lin
    assert rc.vehicle_from_rotorpy(qp, aero=False).drag_linear == [0.0, 0.0, 0.0]
