"""Ideal simulation model: the control-design model of thesis §4.3 with first-order motors.

Used for the "ideal simulation without uncertainties" of §6.4.2 (Fig. 6.17, R-15), where the
actuator is the main limiting factor, and for fast closed-loop unit tests. No sensor errors,
no drag, no ground, CG at the reference point:

* translation (4.53)/(4.57): ``r_dot = v``, ``v_dot = M_WB [0, 0, -T/m] + g_W + F_ext,W / m``;
* rotation (4.40): ``omega_dot = I^-1 (M - omega x I omega)``;
* attitude (4.5): exact quaternion exponential;
* rotors: normalised speed ``n_i`` with a first-order lag ``tau_motor`` on the command, force
  ``F_i = k_n n_i^p`` (4.38), moments/thrust by the mixing matrix (4.39).

The interface mirrors ``quad_sim.simulator.Simulator`` (``reset``, ``step(n_cmd)``, ``state``
with ``r, v, q, omega, acc, f_b``, ``t``, ``dt``) so the same closed-loop harness drives both.
``ext_force_w`` / ``ext_moment_b`` add constant disturbances.

:func:`euler_trajectory` is a smooth, exactly consistent attitude/rate history used by the
finite-difference checks of the derivations (5.6), (5.17), (6.62).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from quad_common.rotations import G0, dcm_from_quat, quat_from_euler, quat_integrate
from quad_common.vehicle import VehicleParams, mixing_matrix


@dataclass
class IdealState:
    r: np.ndarray = field(default_factory=lambda: np.zeros(3))
    v: np.ndarray = field(default_factory=lambda: np.zeros(3))
    q: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    omega: np.ndarray = field(default_factory=lambda: np.zeros(3))
    acc: np.ndarray = field(default_factory=lambda: np.zeros(3))      # W, m/s^2
    f_b: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -G0]))
    n: np.ndarray = field(default_factory=lambda: np.zeros(4))        # rotor speeds (normalised)


class IdealQuad:
    """Rigid body + first-order rotors; ``step(n_cmd)`` advances ``dt`` (default 1 ms)."""

    def __init__(self, vehicle: VehicleParams | None = None, dt: float = 1e-3):
        self.vehicle = vehicle or VehicleParams()
        self.dt = dt
        self.B = mixing_matrix(self.vehicle)
        self.I = np.asarray(self.vehicle.inertia, dtype=float)
        self.ext_force_w = np.zeros(3)     # external disturbance force, W (N)
        self.ext_moment_b = np.zeros(3)    # external disturbance moment, B (N m)
        self.reset()

    def reset(self, r=(0.0, 0.0, -1.0), yaw: float = 0.0, v=(0.0, 0.0, 0.0), landed: bool = False) -> None:
        vp = self.vehicle
        self.t = 0.0
        self.state = IdealState()
        self.state.r[:] = r
        self.state.v[:] = v
        self.state.q[:] = quat_from_euler(0.0, 0.0, yaw)
        n_hover = float(vp.rotor_speed_for_force(vp.hover_thrust / 4.0))
        self.state.n[:] = 0.0 if landed else n_hover
        self._update_outputs()

    def _forces(self):
        return self.vehicle.rotor_force(self.state.n)

    def _update_outputs(self) -> None:
        s = self.state
        lmnt = self.B @ self._forces()
        m = self.vehicle.mass
        M = dcm_from_quat(s.q)
        f_b = np.array((0.0, 0.0, -lmnt[3] / m)) + M.T @ self.ext_force_w / m
        s.f_b[:] = f_b
        s.acc[:] = M @ f_b + np.array((0.0, 0.0, G0))
        self._lmnt = lmnt

    def step(self, n_cmd) -> None:
        vp, s, dt = self.vehicle, self.state, self.dt
        n_cmd = np.clip(np.asarray(n_cmd, dtype=float), 0.0, 1.0)
        if not np.all(np.isfinite(n_cmd)):
            raise ValueError("IdealQuad.step: non-finite rotor command")
        lmnt = self._lmnt
        mom = lmnt[:3] + self.ext_moment_b
        I, w = self.I, s.omega
        iw = I * w
        w_dot = (mom - np.cross(w, iw)) / I
        # translational (semi-implicit Euler), then rotational
        s.v += dt * s.acc
        s.r += dt * s.v
        s.q[:] = quat_integrate(s.q, w + 0.5 * dt * w_dot, dt)
        s.omega += dt * w_dot
        # first-order rotors (exact for a held command)
        a = 1.0 - math.exp(-dt / vp.tau_motor)
        s.n += a * (n_cmd - s.n)
        self.t += dt
        self._update_outputs()


def euler_trajectory(t: float, amp=(0.3, -0.25, 0.8), freq=(1.3, 0.9, 0.4), phase=(0.2, 1.0, -0.5)):
    """A smooth attitude history for derivation checks: Z-Y-X Euler angles
    ``e_i(t) = amp_i sin(freq_i t + phase_i)`` and the exactly consistent body rates (4.42 inverted).

    Returns ``(q, omega, euler, euler_dot, euler_ddot)`` (numpy arrays).
    """
    a, w, ph = np.asarray(amp), np.asarray(freq), np.asarray(phase)
    e = a * np.sin(w * t + ph)
    ed = a * w * np.cos(w * t + ph)
    edd = -a * w * w * np.sin(w * t + ph)
    phi, th, _ = e
    p = ed[0] - ed[2] * math.sin(th)
    q = ed[1] * math.cos(phi) + ed[2] * math.sin(phi) * math.cos(th)
    r = -ed[1] * math.sin(phi) + ed[2] * math.cos(phi) * math.cos(th)
    return quat_from_euler(*e), np.array((p, q, r)), e, ed, edd
