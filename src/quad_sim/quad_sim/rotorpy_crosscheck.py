"""Open-loop cross-check of the plant against rotorpy 3.0.0's ``Multirotor`` (third-party reference).

Frame and rotor mapping (rotorpy 3.0.0's conventions, as its ``Multirotor`` defines them):

* rotorpy: world z up, body x-y-z with rotors r1 = d(+,+), r2 = d(+,-), r3 = d(-,-), r4 = d(-,+)
  (45 deg X), rotor_directions [1, -1, 1, -1] (yaw moment +k_m w^2 about body +z, i.e. *up*),
  quaternion [x, y, z, w], rotor speeds in rad/s, thrust k_eta w^2.
* ours: NED / FRD, rotor i of the 'x' layout at 45 + 90 (i - 1) deg from +x towards +y, yaw
  signs [-1, +1, -1, +1] about body +z (*down*).

The permutation P = [[0, 1, 0], [1, 0, 0], [0, 0, -1]] (det +1, a proper rotation, the usual
ENU <-> NED swap) maps rotorpy world *and* body coordinates to ours: x_ours = P x_rp,
omega_ours = P omega_rp, M_WB,ours = P M_rp P^T, I_ours = P I_rp P^T = diag(Iyy, Ixx, Izz).
Under P, rotorpy rotor i lands exactly on our rotor i (r1 (+,+) -> 45 deg, r2 (+,-) -> 135 deg, ...)
and rotorpy's spin directions [1, -1, 1, -1] about "up" become [-1, +1, -1, +1] about "down",
which are our yaw signs: no renumbering is needed. (rotorpy's "nose" is our +y axis; the
physics is identical.) Rotor speeds map as n = omega / omega_max, with
k_n = k_eta omega_max^2, p = 2, k_m = k_m,rotorpy / k_eta, tau_motor = tau_m.

Drag (:func:`drag_from_rotorpy`, for a controller's model; the cross-check itself runs aero off):
rotorpy's rotor drag ("H force") of rotor i is ``-omega_i diag(k_d, k_d, k_z) v_air,i`` (body,
at the hub), so the four rotors together are a linear body drag ``D = diag(k_d, k_d, k_z) sum(omega_i)``,
taken at the hover speeds ``omega_i = sqrt(m g / (4 k_eta))``: 0.223 N/(m/s) in x-y (0.447 1/s for
0.5 kg) and 0.435 N/(m/s) along body z (induced inflow). It grows with sqrt(thrust) in flight
(+10 % at 1.2 g); the rotation-induced hub velocities (omega x r_i) and the flapping moment are not
in the linear model. The parasitic drag ``-|v| diag(c_Dx, c_Dy, c_Dz) v`` maps to
``drag_quadratic`` (x, y swapped by P).
"""
from __future__ import annotations

import math
import time

import numpy as np

from quad_common.vehicle import VehicleParams

P = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])

# parameters the cross-check needs from the simulator: everything except the plant off
CROSSCHECK_SIM_PARAMS = {"drag_enabled": False, "ground_enabled": False, "imu_enabled": False,
                         "vision_profile": "none", "gps_enabled": False, "baro_enabled": False,
                         "mag_enabled": False}


def rotorpy_params():
    from rotorpy.vehicles.hummingbird_params import quad_params
    return dict(quad_params)


def drag_from_rotorpy(qp: dict) -> tuple:
    """(drag_linear, drag_quadratic) of our FRD body axes from rotorpy's parameter dict (module docstring)."""
    w_hover = math.sqrt(float(qp["mass"]) * 9.81 / (4.0 * float(qp["k_eta"])))
    n_rot = len(qp["rotor_pos"])
    s = n_rot * w_hover
    lin_rp = np.array([qp.get("k_d", 0.0), qp.get("k_d", 0.0), qp.get("k_z", 0.0)], dtype=float) * s
    quad_rp = np.array([qp.get("c_Dx", 0.0), qp.get("c_Dy", 0.0), qp.get("c_Dz", 0.0)], dtype=float)
    # axis magnitudes map with |P|: x_ours = y_rp, y_ours = x_rp, z_ours = -z_rp
    perm = np.abs(P)
    return (perm @ lin_rp).tolist(), (perm @ quad_rp).tolist()


def vehicle_from_rotorpy(qp: dict, aero: bool = True) -> VehicleParams:
    """Our VehicleParams with the same forces for the same rotor speeds as rotorpy's parameter dict.

    ``aero``: include the drag model of :func:`drag_from_rotorpy` (else zero drag).
    """
    wmax = float(qp["rotor_speed_max"])
    k_n = float(qp["k_eta"]) * wmax * wmax
    arm = float(np.linalg.norm(qp["rotor_pos"]["r1"]))
    d_lin, d_quad = drag_from_rotorpy(qp) if aero else ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    return VehicleParams(mass=float(qp["mass"]), inertia=[float(qp["Iyy"]), float(qp["Ixx"]), float(qp["Izz"])],
                         cg_offset=[0.0, 0.0, 0.0], arm_length=arm, rotor_layout="x", k_n=k_n, rotor_exponent=2.0,
                         k_m=float(qp["k_m"]) / float(qp["k_eta"]), tau_motor=float(qp["tau_m"]), omega_max=wmax,
                         thrust_min=0.0, thrust_max=4.0 * k_n, drag_linear=d_lin, drag_quadratic=d_quad)


def excitation(t: float, w_hover: float, amp: float = 12.0):
    """Rotor speeds (rad/s, rotorpy numbering) at time t: hover + roll, pitch and yaw doublets."""
    w = np.full(4, w_hover)
    roll = np.array([1.0, -1.0, -1.0, 1.0])    # rotors on rotorpy +y (left) vs -y
    pitch = np.array([-1.0, -1.0, 1.0, 1.0])   # front vs back
    yaw = np.array([1.0, -1.0, 1.0, -1.0])     # rotor_directions
    for t0, pat, a, T in ((0.2, roll, amp, 0.1), (0.6, pitch, amp, 0.1), (1.0, yaw, 8.0 * amp, 0.15)):
        if t0 <= t < t0 + T:
            w = w + a * pat
        elif t0 + T <= t < t0 + 2.0 * T:
            w = w - a * pat
    if 1.5 <= t < 1.7:
        w = w + 0.5 * amp * (roll + pitch)
    return w


def run(duration: float = 2.0, dt: float = 0.001, integrator_kwargs=None, time_ours_repeats: int = 3) -> dict:
    """Run both models on the same excitation; returns the position errors and both speeds."""
    from rotorpy.vehicles.multirotor import Multirotor

    from .simulator import Simulator

    qp = rotorpy_params()
    vp = vehicle_from_rotorpy(qp)
    w_hover = math.sqrt(qp["mass"] * 9.81 / (4.0 * qp["k_eta"]))
    nsteps = int(round(duration / dt))
    cmds = [excitation(k * dt, w_hover) for k in range(nsteps)]  # command held over step k

    # ---- rotorpy
    veh = Multirotor(qp, control_abstraction="cmd_motor_speeds", aero=False, enable_ground=False,
                     integrator_kwargs=integrator_kwargs)
    s = {"x": np.zeros(3), "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]), "w": np.zeros(3),
         "wind": np.zeros(3), "rotor_speeds": np.full(4, w_hover)}
    x_rp = np.empty((nsteps, 3))
    q_rp = np.empty((nsteps, 4))
    t0 = time.perf_counter()
    for k in range(nsteps):
        s = veh.step(s, {"cmd_motor_speeds": cmds[k]}, dt)
        x_rp[k] = s["x"]
        q_rp[k] = s["q"]
    wall_rp = time.perf_counter() - t0

    # ---- ours
    sim = Simulator(vp, dict(CROSSCHECK_SIM_PARAMS, dt=dt))
    ncmds = [tuple(float(x) for x in c / qp["rotor_speed_max"]) for c in cmds]
    x_us = np.empty((nsteps, 3))
    q_us = np.empty((nsteps, 4))
    wall_us = math.inf
    for rep in range(max(1, time_ours_repeats)):
        sim.reset(r=(0.0, 0.0, 0.0), landed=False, n=[w_hover / qp["rotor_speed_max"]] * 4)
        t0 = time.perf_counter()
        step = sim.step
        if rep == 0:
            d = sim._dyn
            for k in range(nsteps):
                step(ncmds[k])
                x_us[k] = d.s[0:3]
                q_us[k] = d.s[6:10]
        else:
            for k in range(nsteps):
                step(ncmds[k])
        wall_us = min(wall_us, time.perf_counter() - t0)
    x_rp_ned = x_rp @ P.T
    err = np.linalg.norm(x_rp_ned - x_us, axis=1)
    # attitude: M_ours = P M_rp P^T; error = rotation angle of M_us^T P M_rp P^T
    from scipy.spatial.transform import Rotation
    M_rp = Rotation.from_quat(q_rp).as_matrix()
    M_us = Rotation.from_quat(q_us[:, [1, 2, 3, 0]]).as_matrix()
    M_map = np.einsum("ij,njk,lk->nil", P, M_rp, P)
    dR = np.einsum("nji,njk->nik", M_us, M_map)
    ang = np.arccos(np.clip((np.trace(dR, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0))
    tilt = np.arccos(np.clip(np.einsum("ni,ni->n", M_us[:, :, 2], np.array([0.0, 0.0, 1.0])[None, :]), -1, 1))
    return {"max_pos_err_m": float(err.max()), "final_pos_err_m": float(err[-1]),
            "max_excursion_m": float(np.linalg.norm(x_us, axis=1).max()),
            "max_att_err_rad": float(ang.max()), "max_tilt_rad": float(tilt.max()),
            "final_yaw_rad": float(math.atan2(M_us[-1, 1, 0], M_us[-1, 0, 0])),
            "rotorpy_rtf": duration / wall_rp, "ours_rtf": duration / wall_us,
            "rotorpy_us_per_step": wall_rp / nsteps * 1e6, "ours_us_per_step": wall_us / nsteps * 1e6,
            "w_hover_rad_s": w_hover, "vehicle": vp}
