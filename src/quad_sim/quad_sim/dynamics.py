"""Quadrotor rigid-body, rotor and ground-contact dynamics, integrated with fixed-step RK4.

Everything here follows thesis §4.1 (thesis §4.1, §4.3.1, §6.3.2.3):

* **Equations of motion about the reference point R** (thesis eq. 4.1, thesis §4.1).
  States: position r_W of R (NED), velocity v_B of R in body FRD, attitude q_WB (scalar
  first), body rates omega_B. The coupled linear system

      [ m I3        -m [r_RG x] ] [ dv_B/dt ]   [ sum F - m w x v - m w x (w x r_RG)       ]
      [ m [r_RG x]   I_R        ] [ dw/dt   ] = [ sum M_R - w x I_R w - m r_RG x (w x v)   ]

  is solved with the constant inverse of its 6x6 mass matrix (recomputed only when the mass
  properties change, e.g. :meth:`QuadDynamics.set_mass_properties` for the §7.3 arm mass).
  With r_RG = 0 it decouples and the 3x3 inverse inertia is used. Gravity m g_B acts at the
  CG, so its moment about R is r_RG x m g_B.
* **Kinematics:** dr_W/dt = M_WB v_B; dq/dt = 1/2 Xi(q) omega (eq. 4.4, the factor 1/2 restored,
  docs/thesis.md E-06). Instead of the gradient norm term of (4.5), q is renormalised exactly after
  every RK4 step (equivalent intent, no tuning gain).
* **Rotors** (eq. 4.38, 4.39): F_i = g_i k_n n_i^p with a per-rotor gain g_i (motor/propeller
  differences, thesis §7.1), yaw reaction h_i k_m F_i with a per-rotor moment gain h_i, moments from
  :func:`quad_common.vehicle.mixing_matrix` (not re-derived here). Each rotor speed follows a
  first-order lag dn/dt = (n_cmd - n)/tau_motor (thesis §4.3.1, §7.1), solved *exactly* over the step for
  the held command, so the RK4 stages see n(t), n(t + dt/2), n(t + dt) without stiffness.
* **Aerodynamics** (eq. 4.50, thesis §4.3.5, eq. (4.50) [A]): body force at R
  F_aero,B = -D_lin v_air,B - D_quad |v_air| v_air,B (per-axis coefficients from
  ``vehicle.drag_linear`` / ``vehicle.drag_quadratic``), v_air,B = v_B - M_BW w_W (wind w_W
  from :mod:`quad_sim.wind`, held over a step). The quadratic term uses the airspeed norm
  (parasitic drag along the airflow, as rotorpy does).
* **Ground contact** (thesis §4.1 "point contacts on a 2D half-plane with regularised friction"): four landing-gear points under the rotor arms, each a spring-damper in the
  world z direction (only compressive) with regularised Coulomb friction
  F_t = -mu N v_t / sqrt(|v_t|^2 + v_eps^2). Stiffness and damping are set from a vertical
  natural frequency and damping ratios. A linear unilateral spring-damper always rebounds a
  little (the force reaches zero while the body still moves up), so the damping is higher while
  decompressing (``ground_zeta_rebound``, an energy-absorbing gear): the overdamped return
  creeps to the static deflection and the gear never leaves the ground. Contact is only
  evaluated when a gear point can reach the ground within the step.

Hot path: the state is a flat list of 13 Python floats, the derivative is one closure built
from the current constants (cell variables, no attribute lookups), RK4 is fixed step.
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.params import ParamSpec
from quad_common.vehicle import VehicleParams, mixing_matrix

DYNAMICS_PARAMS = [
    ParamSpec("dt", 0.001, "physics step of the fixed-step RK4 integrator (s); 1 kHz like the flight code (thesis §7.2)",
              1e-5, 0.01),
    ParamSpec("gravity", 9.81, "gravitational acceleration, flat non-rotating Earth (m/s^2) [T]", 9.0, 10.5),
    ParamSpec("rotor_gain", [1.0, 1.0, 1.0, 1.0],
              "per-rotor thrust factor on k_n (motor/propeller differences, thesis §7.1) [A]", 0.5, 1.5),
    ParamSpec("rotor_moment_gain", [1.0, 1.0, 1.0, 1.0],
              "per-rotor factor on the yaw-moment constant k_m (eq. 4.38; propeller differences) [A]", 0.5, 1.5),
    ParamSpec("rotor_speed_limit", [1.0, 1.0, 1.0, 1.0],
              "highest normalised speed each rotor reaches (a weak motor or a sagging battery); the command "
              "is clipped to it, so rotor i gives at most k_n limit_i^p [A]", 0.3, 1.0),
    ParamSpec("drag_enabled", True, "apply the body drag of vehicle.drag_linear / drag_quadratic (eq. 4.50) [A]"),
    ParamSpec("ground_enabled", True, "ground plane z = 0 with point contacts (thesis §4.1)"),
    ParamSpec("ground_omega_n", 200.0,
              "natural frequency of the vertical ground-contact mode (rad/s); per-point stiffness m w^2 / 4 [A]",
              10.0, 2000.0),
    ParamSpec("ground_zeta", 1.0, "damping ratio of the vertical contact mode while compressing [A]", 0.1, 5.0),
    ParamSpec("ground_zeta_rebound", 3.0,
              "damping ratio while decompressing (energy-absorbing gear; > 1 lands without bounce) [A]", 0.1, 5.0),
    ParamSpec("ground_mu", 0.5, "Coulomb friction coefficient of the ground contacts [A]", 0.0, 2.0),
    ParamSpec("ground_v_eps", 0.02, "regularisation speed of the friction law (m/s) [A]", 1e-3, 1.0),
    ParamSpec("gear_height", 0.05, "contact points below the reference point, body z (m) [A]", 0.0, 0.5),
    ParamSpec("gear_radius", 0.15, "horizontal distance of the 4 contact points from R, along the rotor arms (m) [A]",
              0.01, 1.0),
]


class QuadDynamics:
    """Fixed-step RK4 integration of the quadrotor plant (no sensors, no wind model)."""

    N_STATE = 13  # x y z | u v w | q0 q1 q2 q3 | p q r

    def __init__(self, vehicle: VehicleParams, cfg: dict):
        self.vehicle = vehicle
        self.dt = float(cfg["dt"])
        self.g = float(cfg["gravity"])
        if not vehicle.tau_motor > 0.0:
            raise ValueError("vehicle.tau_motor must be > 0")
        if not vehicle.k_n > 0.0:
            raise ValueError("vehicle.k_n must be > 0")
        self.p_exp = float(vehicle.rotor_exponent)
        gains = [float(x) for x in cfg["rotor_gain"]]
        self.kn = [vehicle.k_n * gi for gi in gains]
        B = mixing_matrix(vehicle)
        B[2, :] *= [float(x) for x in cfg["rotor_moment_gain"]]     # yaw row: k_m per rotor
        self.mix = tuple(tuple(float(B[i, j]) for j in range(4)) for i in range(4))
        self.set_tau(vehicle.tau_motor)
        self.drag_enabled = bool(cfg["drag_enabled"])
        self.drag_lin = [float(x) for x in vehicle.drag_linear]
        self.drag_quad = [float(x) for x in vehicle.drag_quadratic]
        # ground contact
        self.ground_enabled = bool(cfg["ground_enabled"])
        pos = vehicle.rotor_positions
        rg = float(cfg["gear_radius"])
        hg = float(cfg["gear_height"])
        self.gear_height = hg
        pts = []
        for i in range(4):
            px, py = float(pos[i, 0]), float(pos[i, 1])
            d = math.hypot(px, py)
            pts.append((rg * px / d, rg * py / d, hg))
        self.contact_points = tuple(pts)
        self.contact_reach = math.sqrt(rg * rg + hg * hg)
        m0 = float(vehicle.mass)
        w = float(cfg["ground_omega_n"])
        zeta = float(cfg["ground_zeta"])
        zeta_r = float(cfg["ground_zeta_rebound"])
        self.k_contact = m0 * w * w / 4.0
        self.c_contact = 2.0 * zeta * m0 * w / 4.0
        self.c_rebound = 2.0 * zeta_r * m0 * w / 4.0
        self.mu = float(cfg["ground_mu"])
        self.v_eps = float(cfg["ground_v_eps"])
        self._check_contact_stability(w, max(zeta, zeta_r))
        # mass properties about R
        I = vehicle.inertia_matrix
        self.nominal_mass = (m0, [float(x) for x in vehicle.cg_offset], [[float(I[i, j]) for j in range(3)] for i in range(3)])
        self.s = [0.0] * 13
        self.s[6] = 1.0
        self.n = [0.0, 0.0, 0.0, 0.0]
        self.k1 = None
        self.contact = False
        #: steps whose RK4 result was not finite or beyond the integrable body rate / any speed (held
        #: instead, see :meth:`step`)
        self.diverged = 0
        #: the squared body rate RK4 still integrates at this dt: |omega dt| up to 2.8, inside its
        #: imaginary-axis limit 2.83 (the omega x v and omega x I omega terms)
        self._w2_hold = (2.8 / self.dt) ** 2
        self.set_mass_properties(*self.nominal_mass)

    # ------------------------------------------------------------------ configuration
    def set_tau(self, tau: float) -> None:
        self.tau = float(tau)
        self._e1 = math.exp(-self.dt / self.tau)
        self._eh = math.exp(-0.5 * self.dt / self.tau)

    def _check_contact_stability(self, w: float, zeta: float) -> None:
        """RK4's real-axis stability limit is |lambda dt| < 2.78; keep a margin on the contact modes."""
        if not self.ground_enabled:
            return
        vp = self.vehicle
        lam = w * (zeta + math.sqrt(zeta * zeta + 1.0))  # bound on the fastest eigenvalue, any zeta
        r2 = max(p[0] ** 2 + p[1] ** 2 for p in self.contact_points)
        ix = min(vp.inertia[0], vp.inertia[1])
        w_rot = w * math.sqrt(vp.mass * r2 / (2.0 * ix))
        lam = max(lam, w_rot * (zeta + math.sqrt(zeta * zeta + 1.0)))
        lam = max(lam, self.mu * self.g / self.v_eps,
                  self.mu * self.g * vp.mass * r2 / (self.v_eps * vp.inertia[2]))
        if lam * self.dt > 2.5:
            from quad_common.params import ParamError
            raise ParamError(
                f"ground contact too stiff for dt = {self.dt}: |lambda dt| = {lam * self.dt:.2f} > 2 "
                "(lower ground_omega_n / ground_zeta / ground_mu, raise ground_v_eps, or lower dt)")

    def set_mass_properties(self, mass: float, r_rg, inertia_r) -> None:
        """Mass m, CG offset r_RG (body, from R) and 3x3 inertia about R; rebuilds the derivative."""
        self.mass = float(mass)
        self.r_rg = [float(x) for x in r_rg]
        self.I_r = [[float(inertia_r[i][j]) for j in range(3)] for i in range(3)]
        self._f = self._build()
        self.k1 = None

    def mass_properties(self):
        return self.mass, list(self.r_rg), [row[:] for row in self.I_r]

    # ------------------------------------------------------------------ rotor model
    def wrench(self, n):
        """(T, L, M, N) about R from actual rotor speeds n (eq. 4.38 / 4.39)."""
        k = self.kn
        pe = self.p_exp
        if pe == 2.0:
            f0 = k[0] * n[0] * n[0]
            f1 = k[1] * n[1] * n[1]
            f2 = k[2] * n[2] * n[2]
            f3 = k[3] * n[3] * n[3]
        else:
            f0 = k[0] * n[0] ** pe
            f1 = k[1] * n[1] ** pe
            f2 = k[2] * n[2] ** pe
            f3 = k[3] * n[3] ** pe
        bL, bM, bN, _ = self.mix
        return (f0 + f1 + f2 + f3,
                bL[0] * f0 + bL[1] * f1 + bL[2] * f2 + bL[3] * f3,
                bM[0] * f0 + bM[1] * f1 + bM[2] * f2 + bM[3] * f3,
                bN[0] * f0 + bN[1] * f1 + bN[2] * f2 + bN[3] * f3)

    def rotor_forces(self, n):
        pe = self.p_exp
        return [self.kn[i] * max(0.0, n[i]) ** pe for i in range(4)]

    # ------------------------------------------------------------------ derivative
    def _build(self):
        """Return f(s, T, L, M, N, wx, wy, wz, contact) -> ds/dt (13 floats) for the current constants."""
        m = self.mass
        g = self.g
        rx, ry, rz = self.r_rg
        (I00, I01, I02), (I10, I11, I12), (I20, I21, I22) = self.I_r
        offset = (rx != 0.0 or ry != 0.0 or rz != 0.0)
        mg = m * g
        if offset:
            S = np.array([[0.0, -rz, ry], [rz, 0.0, -rx], [-ry, rx, 0.0]])
            A = np.zeros((6, 6))
            A[:3, :3] = m * np.eye(3)
            A[:3, 3:] = -m * S
            A[3:, :3] = m * S
            A[3:, 3:] = np.array(self.I_r)
            Ai = np.linalg.inv(A)
            Ai[np.abs(Ai) < 1e-300] = 0.0
            (a00, a01, a02, a03, a04, a05), (a10, a11, a12, a13, a14, a15), (a20, a21, a22, a23, a24, a25), \
                (a30, a31, a32, a33, a34, a35), (a40, a41, a42, a43, a44, a45), (a50, a51, a52, a53, a54, a55) = \
                [[float(x) for x in row] for row in Ai]
            j00 = j01 = j02 = j10 = j11 = j12 = j20 = j21 = j22 = 0.0
        else:
            Ji = np.linalg.inv(np.array(self.I_r))
            (j00, j01, j02), (j10, j11, j12), (j20, j21, j22) = [[float(x) for x in row] for row in Ji]
            a00 = a01 = a02 = a03 = a04 = a05 = a10 = a11 = a12 = a13 = a14 = a15 = 0.0
            a20 = a21 = a22 = a23 = a24 = a25 = a30 = a31 = a32 = a33 = a34 = a35 = 0.0
            a40 = a41 = a42 = a43 = a44 = a45 = a50 = a51 = a52 = a53 = a54 = a55 = 0.0
        inv_m = 1.0 / m
        drag = self.drag_enabled and (any(self.drag_lin) or any(self.drag_quad))
        dl0, dl1, dl2 = self.drag_lin
        dq0, dq1, dq2 = self.drag_quad
        kc = self.k_contact
        cc = self.c_contact
        cr = self.c_rebound
        mu = self.mu
        veps2 = self.v_eps * self.v_eps
        cps = self.contact_points
        sqrt = math.sqrt

        def f(s, T, L, M, N, wx, wy, wz, contact):
            x, y, z, u, v, w, e0, e1, e2, e3, p, q, r = s
            # M_WB (eq. 4.51 via the quaternion)
            e00 = e0 * e0; e11 = e1 * e1; e22 = e2 * e2; e33 = e3 * e3
            e01 = e0 * e1; e02 = e0 * e2; e03 = e0 * e3
            e12 = e1 * e2; e13 = e1 * e3; e23 = e2 * e3
            m00 = e00 + e11 - e22 - e33; m01 = 2.0 * (e12 - e03); m02 = 2.0 * (e13 + e02)
            m10 = 2.0 * (e12 + e03); m11 = e00 - e11 + e22 - e33; m12 = 2.0 * (e23 - e01)
            m20 = 2.0 * (e13 - e02); m21 = 2.0 * (e23 + e01); m22 = e00 - e11 - e22 + e33
            # position kinematics
            xd = m00 * u + m01 * v + m02 * w
            yd = m10 * u + m11 * v + m12 * w
            zd = m20 * u + m21 * v + m22 * w
            # forces in B: gravity (eq. 4.44) + thrust (4.52)
            Fx = mg * m20
            Fy = mg * m21
            Fz = mg * m22 - T
            Mx = L; My = M; Mz = N
            if drag:
                ua = u - (m00 * wx + m10 * wy + m20 * wz)
                va = v - (m01 * wx + m11 * wy + m21 * wz)
                wa = w - (m02 * wx + m12 * wy + m22 * wz)
                sp = sqrt(ua * ua + va * va + wa * wa)
                Fx -= (dl0 + dq0 * sp) * ua
                Fy -= (dl1 + dq1 * sp) * va
                Fz -= (dl2 + dq2 * sp) * wa
            if contact:
                # per point: world offset d = M p, world velocity v_W + w_W x d; forces and moments
                # about R are summed in W and rotated to B once
                owx = m00 * p + m01 * q + m02 * r
                owy = m10 * p + m11 * q + m12 * r
                owz = m20 * p + m21 * q + m22 * r
                FWx = FWy = FWz = MWx = MWy = MWz = 0.0
                hit = False
                for px, py, pz in cps:
                    dz = m20 * px + m21 * py + m22 * pz
                    zi = z + dz
                    if zi > 0.0:
                        dx = m00 * px + m01 * py + m02 * pz
                        dy = m10 * px + m11 * py + m12 * pz
                        vzi = zd + owx * dy - owy * dx
                        Nn = kc * zi + (cc if vzi > 0.0 else cr) * vzi
                        if Nn > 0.0:
                            vxi = xd + owy * dz - owz * dy
                            vyi = yd + owz * dx - owx * dz
                            k = -mu * Nn / sqrt(vxi * vxi + vyi * vyi + veps2)
                            ftx = k * vxi
                            fty = k * vyi
                            FWx += ftx; FWy += fty; FWz -= Nn
                            MWx -= dy * Nn + dz * fty
                            MWy += dz * ftx + dx * Nn
                            MWz += dx * fty - dy * ftx
                            hit = True
                if hit:
                    Fx += m00 * FWx + m10 * FWy + m20 * FWz
                    Fy += m01 * FWx + m11 * FWy + m21 * FWz
                    Fz += m02 * FWx + m12 * FWy + m22 * FWz
                    Mx += m00 * MWx + m10 * MWy + m20 * MWz
                    My += m01 * MWx + m11 * MWy + m21 * MWz
                    Mz += m02 * MWx + m12 * MWy + m22 * MWz
            # w x v
            cx = q * w - r * v
            cy = r * u - p * w
            cz = p * v - q * u
            # I_R w and w x I_R w
            hx = I00 * p + I01 * q + I02 * r
            hy = I10 * p + I11 * q + I12 * r
            hz = I20 * p + I21 * q + I22 * r
            Mx -= q * hz - r * hy
            My -= r * hx - p * hz
            Mz -= p * hy - q * hx
            if offset:
                # gravity moment about R and the coupling terms of (4.1)
                Mx += mg * (ry * m22 - rz * m21)
                My += mg * (rz * m20 - rx * m22)
                Mz += mg * (rx * m21 - ry * m20)
                ox = q * rz - r * ry
                oy = r * rx - p * rz
                oz = p * ry - q * rx
                b0 = Fx - m * (cx + q * oz - r * oy)
                b1 = Fy - m * (cy + r * ox - p * oz)
                b2 = Fz - m * (cz + p * oy - q * ox)
                b3 = Mx - m * (ry * cz - rz * cy)
                b4 = My - m * (rz * cx - rx * cz)
                b5 = Mz - m * (rx * cy - ry * cx)
                ud = a00 * b0 + a01 * b1 + a02 * b2 + a03 * b3 + a04 * b4 + a05 * b5
                vd = a10 * b0 + a11 * b1 + a12 * b2 + a13 * b3 + a14 * b4 + a15 * b5
                wd = a20 * b0 + a21 * b1 + a22 * b2 + a23 * b3 + a24 * b4 + a25 * b5
                pd = a30 * b0 + a31 * b1 + a32 * b2 + a33 * b3 + a34 * b4 + a35 * b5
                qd = a40 * b0 + a41 * b1 + a42 * b2 + a43 * b3 + a44 * b4 + a45 * b5
                rd = a50 * b0 + a51 * b1 + a52 * b2 + a53 * b3 + a54 * b4 + a55 * b5
            else:
                ud = Fx * inv_m - cx
                vd = Fy * inv_m - cy
                wd = Fz * inv_m - cz
                pd = j00 * Mx + j01 * My + j02 * Mz
                qd = j10 * Mx + j11 * My + j12 * Mz
                rd = j20 * Mx + j21 * My + j22 * Mz
            # quaternion kinematics (eq. 4.4 with the 1/2)
            return (xd, yd, zd, ud, vd, wd,
                    0.5 * (-e1 * p - e2 * q - e3 * r),
                    0.5 * (e0 * p - e3 * q + e2 * r),
                    0.5 * (e3 * p + e0 * q - e1 * r),
                    0.5 * (-e2 * p + e1 * q + e0 * r),
                    pd, qd, rd)

        return f

    # ------------------------------------------------------------------ integration
    def contact_possible(self) -> bool:
        """Can a gear point touch the ground during the next step (cheap bounding-sphere test)?"""
        if not self.ground_enabled:
            return False
        s = self.s
        speed = abs(s[3]) + abs(s[4]) + abs(s[5])
        return s[2] + self.contact_reach + 2.0 * speed * self.dt + 1e-3 > 0.0

    def eval_k1(self, wind) -> tuple:
        """Derivative at the current state (also the accelerations reported by the simulator)."""
        self.contact = self.contact_possible()
        T, L, M, N = self.wrench(self.n)
        self.k1 = self._f(self.s, T, L, M, N, wind[0], wind[1], wind[2], self.contact)
        return self.k1

    def step(self, c0: float, c1: float, c2: float, c3: float, wind, wind_next=None) -> None:
        """Advance one dt with the rotor-speed commands held (already clipped to [0, 1]).

        ``wind`` is the wind of this step (zero-order hold); ``wind_next`` (default: the same)
        is used for the derivative at the new state, which becomes the next step's k1.
        """
        f = self._f
        h = self.dt
        hh = 0.5 * h
        s = self.s
        k1 = self.k1
        if k1 is None:
            k1 = self.eval_k1(wind)
        n0, n1, n2, n3 = self.n
        eh = self._eh
        e1 = self._e1
        nm = (c0 + (n0 - c0) * eh, c1 + (n1 - c1) * eh, c2 + (n2 - c2) * eh, c3 + (n3 - c3) * eh)
        ne = [c0 + (n0 - c0) * e1, c1 + (n1 - c1) * e1, c2 + (n2 - c2) * e1, c3 + (n3 - c3) * e1]
        Tm, Lm, Mm, Nm = self.wrench(nm)
        Te, Le, Me, Ne = self.wrench(ne)
        wx, wy, wz = wind
        ct = self.contact
        k2 = f(_axpy(s, hh, k1), Tm, Lm, Mm, Nm, wx, wy, wz, ct)
        k3 = f(_axpy(s, hh, k2), Tm, Lm, Mm, Nm, wx, wy, wz, ct)
        k4 = f(_axpy(s, h, k3), Te, Le, Me, Ne, wx, wy, wz, ct)
        s = _rk4_sum(s, h / 6.0, k1, k2, k3, k4)
        e0, e1q, e2, e3 = s[6], s[7], s[8], s[9]
        n2 = e0 * e0 + e1q * e1q + e2 * e2 + e3 * e3
        if not (n2 > 0.0 and math.isfinite(n2 + sum(s))) or \
                s[10] * s[10] + s[11] * s[11] + s[12] * s[12] > self._w2_hold or \
                s[3] * s[3] + s[4] * s[4] + s[5] * s[5] > _V2_HOLD:
            # RK4 left its stability region (a body rate or a drag stiffness far beyond any vehicle's at
            # this dt, |lambda dt| > 2.8: the state grows every step, then overflows): the state is held
            # and counted (``diverged``) once the body rate or the speed passes what RK4 integrates at this
            # dt / what any vehicle flies, so that nothing derived from it (accelerations, sensor records)
            # overflows either
            self.diverged += 1
            self.n = ne
            self.k1 = k1               # the held state's derivative (the sensors read it)
            return
        qn = 1.0 / math.sqrt(n2)
        s[6] = e0 * qn; s[7] = e1q * qn; s[8] = e2 * qn; s[9] = e3 * qn
        self.s = s
        self.n = ne
        if wind_next is not None:
            wx, wy, wz = wind_next
        self.contact = ct = self.contact_possible()
        self.k1 = f(s, Te, Le, Me, Ne, wx, wy, wz, ct)

    # ------------------------------------------------------------------ state helpers
    def dcm(self):
        """M_WB of the current state as a tuple of 9 floats (row major)."""
        e0, e1, e2, e3 = self.s[6:10]
        return (e0 * e0 + e1 * e1 - e2 * e2 - e3 * e3, 2.0 * (e1 * e2 - e0 * e3), 2.0 * (e1 * e3 + e0 * e2),
                2.0 * (e1 * e2 + e0 * e3), e0 * e0 - e1 * e1 + e2 * e2 - e3 * e3, 2.0 * (e2 * e3 - e0 * e1),
                2.0 * (e1 * e3 - e0 * e2), 2.0 * (e2 * e3 + e0 * e1), e0 * e0 - e1 * e1 - e2 * e2 + e3 * e3)

    def gear_penetration(self) -> float:
        """Largest gear-point height below the ground plane (m, > 0 means in contact)."""
        s = self.s
        m = self.dcm()
        return max(s[2] + m[6] * px + m[7] * py + m[8] * pz for px, py, pz in self.contact_points)

    def rest_height(self) -> float:
        """z of R when resting level on the ground (static spring deflection included)."""
        return self.mass * self.g / (4.0 * self.k_contact) - self.gear_height


#: the squared body-frame speed beyond which the plant is held as diverged ((1e8 m/s)^2: nothing flies it,
#: and its squares and products stay far from overflow)
_V2_HOLD = 1e16


def _axpy(s, h, k):
    """s + h k for the 13-element state, written out (twice as fast as a zip comprehension)."""
    s0, s1, s2, s3, s4, s5, s6, s7, s8, s9, s10, s11, s12 = s
    k0, k1, k2, k3, k4, k5, k6, k7, k8, k9, k10, k11, k12 = k
    return [s0 + h * k0, s1 + h * k1, s2 + h * k2, s3 + h * k3, s4 + h * k4, s5 + h * k5, s6 + h * k6,
            s7 + h * k7, s8 + h * k8, s9 + h * k9, s10 + h * k10, s11 + h * k11, s12 + h * k12]


def _rk4_sum(s, h6, a, b, c, d):
    """s + h6 (a + 2 (b + c) + d) for the 13-element state in one pass (the RK4 update: the same
    operations as the weighted sum followed by :func:`_axpy`, without the intermediate list)."""
    return [x + h6 * (p + 2.0 * (q + r) + w) for x, p, q, r, w in zip(s, a, b, c, d)]
