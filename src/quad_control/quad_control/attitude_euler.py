"""Classical NDI attitude control with Euler angles, thesis §5.2.

State ``Psi_bar = [Phi, Theta, Psi]`` (Z-Y-X), relative degree 2. Euler rates from the measured
body rates by (4.42); the desired angular acceleration from the pseudo-control
``Psi_bar_ddot_v`` by the inverse kinematics (5.6):

    p_dot_d = Phi_v'' - Psi_v'' sin(Th) - Th' Psi' cos(Th)
    q_dot_d = Th_v'' cos(Ph) + Psi_v'' sin(Ph) cos(Th) + Psi' Ph' cos(Ph) cos(Th)
              - Th' Ph' sin(Ph) - Th' Psi' sin(Ph) sin(Th)
    r_dot_d = -Th_v'' sin(Ph) + Psi_v'' cos(Ph) cos(Th) - Psi' Ph' sin(Ph) cos(Th)
              - Th' Ph' cos(Ph) - Th' Psi' cos(Ph) sin(Th)

Reference model (5.8, damping sign corrected) per axis with a diagonal omega0 (yaw slower),
PD law (5.9): ``Psi_v'' = Psi_r'' + K_d (Psi_r' - Psi') + K_p (Psi_r - Psi)`` with
``K_d = 2 zeta w``, ``K_p = w^2``. The command (MODE_ATTITUDE) is the desired attitude
quaternion ``cmd.q``; its Euler angles are the reference-model input. Heading errors are
wrapped to +-pi. Singular at Theta = +-90 deg: cos(Theta) is bounded by ``cos_theta_min``.
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.filters import SecondOrderLowPass
from quad_common.params import ParamSpec, validate
from quad_common.rotations import euler_from_quat, wrap_pi
from quad_common.types import InnerCommand

ATTITUDE_EULER_PARAMS = [
    ParamSpec("omega0", 16.0, "roll/pitch reference-model natural frequency (rad/s), (5.8) [T]", 0.5, 100.0),
    ParamSpec("omega0_yaw", 4.0, "yaw reference-model natural frequency (rad/s) (thesis: 'much slower') [A]",
              0.1, 100.0),
    ParamSpec("zeta", 1.0, "relative damping of reference model and PD law [T]", 0.3, 3.0),
    ParamSpec("omega_fb", 0.0, "roll/pitch feedback-gain frequency (rad/s); 0 = omega0", 0.0, 100.0),
    ParamSpec("omega_fb_yaw", 0.0, "yaw feedback-gain frequency (rad/s); 0 = omega0_yaw", 0.0, 100.0),
    ParamSpec("cos_theta_min", 0.1, "lower bound of cos(Theta) in (4.42) (singularity guard)", 0.01, 0.9),
]


class EulerNDI:
    """Design a with Euler angles (§5.2.1); ``angular_accel(cmd, q, omega, dt)`` for MODE_ATTITUDE."""

    design = "euler"

    def __init__(self, params: dict | None = None):
        self.params = p = validate(ATTITUDE_EULER_PARAMS, params or {})
        self.zeta = p["zeta"]
        self.w = (p["omega0"], p["omega0"], p["omega0_yaw"])
        wf = p["omega_fb"] if p["omega_fb"] > 0.0 else p["omega0"]
        wfy = p["omega_fb_yaw"] if p["omega_fb_yaw"] > 0.0 else p["omega0_yaw"]
        self.kd = (2.0 * self.zeta * wf, 2.0 * self.zeta * wf, 2.0 * self.zeta * wfy)
        self.kp = (wf * wf, wf * wf, wfy * wfy)
        self.cth_min = p["cos_theta_min"]
        self._rm_rp = SecondOrderLowPass(p["omega0"], self.zeta, dim=2)
        self._rm_y = SecondOrderLowPass(p["omega0_yaw"], self.zeta, dim=1)
        self._started = False
        self.last_terms: dict = {}

    def reset(self, q=None, omega=None) -> None:
        if q is None:
            self._started = False
            return
        ph, th, ps = euler_from_quat(q)
        self._rm_rp.reset([ph, th])
        self._rm_y.reset([ps])
        self._started = True

    def angular_accel(self, cmd: InnerCommand, q, omega, dt: float) -> np.ndarray:
        p, qq, r = float(omega[0]), float(omega[1]), float(omega[2])
        vals = [p, qq, r, dt] + [float(x) for x in q] + [float(x) for x in cmd.q]
        if not all(math.isfinite(x) for x in vals):
            raise ValueError("Euler attitude law: non-finite command, attitude or rate")
        ph, th, ps = euler_from_quat(q)
        phc, thc, psc = euler_from_quat(cmd.q)
        if not self._started:
            self._rm_rp.reset([ph, th])
            self._rm_y.reset([ps])
            self._started = True
        sph, cph = math.sin(ph), math.cos(ph)
        sth, cth = math.sin(th), math.cos(th)
        cth_g = cth if cth > self.cth_min else self.cth_min
        tth = sth / cth_g
        # (4.42): Euler rates from body rates
        ph_d = p + sph * tth * qq + cph * tth * r
        th_d = cph * qq - sph * r
        ps_d = (sph * qq + cph * r) / cth_g
        # reference model (5.8); yaw takes the short way round
        rm, rmy = self._rm_rp, self._rm_y
        phr, thr = float(rm.y[0]), float(rm.y[1])
        phr_d, thr_d = float(rm.ydot[0]), float(rm.ydot[1])
        psr, psr_d = float(rmy.y[0]), float(rmy.ydot[0])
        psc_u = psr + wrap_pi(psc - psr)
        w0, w1, w2 = self.w
        z2 = 2.0 * self.zeta
        phr_dd = w0 * w0 * (phc - phr) - z2 * w0 * phr_d
        thr_dd = w1 * w1 * (thc - thr) - z2 * w1 * thr_d
        psr_dd = w2 * w2 * (psc_u - psr) - z2 * w2 * psr_d
        rm.step(np.array((phc, thc)), dt)
        rmy.step(np.array((psc_u,)), dt)
        if psr > math.pi or psr < -math.pi:          # keep the yaw reference bounded
            rmy.y[0] = wrap_pi(psr)
        kd, kp = self.kd, self.kp
        phv = phr_dd + kd[0] * (phr_d - ph_d) + kp[0] * (phr - ph)                 # (5.9)
        thv = thr_dd + kd[1] * (thr_d - th_d) + kp[1] * (thr - th)
        psv = psr_dd + kd[2] * (psr_d - ps_d) + kp[2] * wrap_pi(psr - ps)
        pd, qd, rd = euler_inverse_kinematics(sph, cph, sth, cth, ph_d, th_d, ps_d, phv, thv, psv)
        self.last_terms = {"euler_ref": (phr, thr, psr), "pseudo": (phv, thv, psv)}
        return np.array((pd, qd, rd))


def euler_inverse_kinematics(sph, cph, sth, cth, ph_d, th_d, ps_d, phv, thv, psv):
    """Inverse Euler kinematics (5.6): omega_dot_d (3 floats) from the pseudo-control Psi_bar_v''.

    Arguments are sin/cos of Phi and Theta, the measured Euler rates and the pseudo-control.
    """
    return (phv - psv * sth - th_d * ps_d * cth,
            thv * cph + psv * sph * cth + ps_d * ph_d * cph * cth - th_d * ph_d * sph - th_d * ps_d * sph * sth,
            -thv * sph + psv * cph * cth - ps_d * ph_d * sph * cth - th_d * ph_d * cph - th_d * ps_d * cph * sth)
