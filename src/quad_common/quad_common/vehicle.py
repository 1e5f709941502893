"""Vehicle physical parameters (one definition shared by simulator, controllers and reference).

The thesis (§4.3.1, §7.1, §1.2.2) gives the structure — single-rotor thrust ``F = k_n n^p``,
moment ``k_m F`` (eq. 4.38), the mixing matrix (4.39), thrust limits 2..14 N — but not
mass, inertia, k_n, k_m or the motor time constant. Defaults here are the Hummingbird
values from ``config/hummingbird.yaml`` (provenance documented there).

Rotor speed is normalised: ``n_i = omega_i / omega_max`` in [0, 1], so ``k_n`` is the
thrust of one rotor at ``n = 1`` (N). With ``p = 2`` and ``omega_max`` from the
thrust ceiling, ``k_n = k_eta * omega_max^2``.

Rotor layout ``plus`` is the thesis's (§4.3.1, §7.1): rotor 1 front (+x_B), 2 right (+y_B),
3 back, 4 left; 1 and 3 clockwise seen from above (yaw reaction -k_m F), 2 and 4
counter-clockwise (+k_m F). ``x`` puts rotor 1 front-right, 2 back-right... at 45 deg
(rotor i at angle 45 + 90 (i-1) deg measured from +x towards +y) with the same spin pattern.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .params import ParamSpec, validate

VEHICLE_PARAMS = [
    ParamSpec("mass", 0.5, "vehicle mass (kg)", 0.05, 20.0),
    ParamSpec("inertia", [3.65e-3, 3.68e-3, 7.03e-3], "principal inertia Ixx, Iyy, Izz about the reference point (kg m^2)", 1e-6, 10.0),
    ParamSpec("cg_offset", [0.0, 0.0, 0.0], "r_RG: reference point to CG in body FRD (m)", -0.5, 0.5),
    ParamSpec("arm_length", 0.17, "rotor arm / moment length R (m)", 0.02, 2.0),
    ParamSpec("rotor_layout", "plus", "rotor geometry", choices=("plus", "x")),
    ParamSpec("k_n", 3.5, "thrust of one rotor at normalised speed n=1 (N), eq. 4.38", 0.01, 200.0),
    ParamSpec("rotor_exponent", 2.0, "power index p in F = k_n n^p, eq. 4.38 (p <= 2)", 1.0, 2.0),
    ParamSpec("k_m", 0.024416, "rotor moment coefficient: yaw moment = k_m F (m), eq. 4.38", 1e-4, 0.5),
    ParamSpec("tau_motor", 0.03, "first-order rotor-speed time constant (s)", 0.001, 0.5),
    ParamSpec("omega_max", 792.7, "rotor speed at n = 1 (rad/s), for reporting and peer simulators", 10.0, 1e5),
    ParamSpec("thrust_min", 2.0, "minimum total thrust T_min (N), eq. 5.3", 0.0, 100.0),
    ParamSpec("thrust_max", 14.0, "maximum total thrust T_max (N), eq. 5.3", 0.1, 800.0),
    ParamSpec("drag_linear", [0.1, 0.1, 0.05], "rotor-induced linear drag per body axis (N/(m/s))", 0.0, 10.0),
    ParamSpec("drag_quadratic", [0.005, 0.005, 0.01], "quadratic body drag per body axis (N/(m/s)^2)", 0.0, 10.0),
    ParamSpec("gyro_range_dps", 400.0, "gyro measurement range (deg/s)", 10.0, 5000.0),
    ParamSpec("max_speed", 10.0, "maximum speed (m/s)", 0.1, 50.0),
]


@dataclass
class VehicleParams:
    mass: float = 0.5
    inertia: list = field(default_factory=lambda: [3.65e-3, 3.68e-3, 7.03e-3])
    cg_offset: list = field(default_factory=lambda: [0.0, 0.0, 0.0])
    arm_length: float = 0.17
    rotor_layout: str = "plus"
    k_n: float = 3.5
    rotor_exponent: float = 2.0
    k_m: float = 0.024416
    tau_motor: float = 0.03
    omega_max: float = 792.7
    thrust_min: float = 2.0
    thrust_max: float = 14.0
    drag_linear: list = field(default_factory=lambda: [0.1, 0.1, 0.05])
    drag_quadratic: list = field(default_factory=lambda: [0.005, 0.005, 0.01])
    gyro_range_dps: float = 400.0
    max_speed: float = 10.0

    @classmethod
    def from_dict(cls, values: dict, prefix: str = "vehicle.") -> "VehicleParams":
        """Build from a (flattened) parameter dict; keys may carry ``prefix``. Validates ranges."""
        d = validate(VEHICLE_PARAMS, values, prefix=prefix, allow_unknown=True)
        vp = cls(**d)
        if vp.thrust_min >= vp.thrust_max:
            raise ValueError("vehicle.thrust_min must be below vehicle.thrust_max")
        if vp.thrust_max > 4.0 * vp.k_n * 1.000001:
            raise ValueError(f"vehicle.thrust_max {vp.thrust_max} N exceeds 4 k_n = {4 * vp.k_n} N")
        lo = min_cg_inertia(vp.mass, vp.cg_offset, vp.inertia_matrix)
        if not lo > 0.0:
            raise ValueError(f"vehicle.inertia {list(vp.inertia)} about the reference point is below the parallel-axis "
                             f"part of vehicle.cg_offset {list(vp.cg_offset)} (m = {vp.mass} kg): the inertia about "
                             f"the CG would have the eigenvalue {lo:.3g} kg m^2; no body has that")
        return vp

    def replace(self, **kw) -> "VehicleParams":
        d = dict(self.__dict__)
        d.update(kw)
        return VehicleParams(**d)

    # ---- derived quantities -------------------------------------------------
    @property
    def inertia_matrix(self) -> np.ndarray:
        return np.diag(np.asarray(self.inertia, dtype=float))

    @property
    def rotor_positions(self) -> np.ndarray:
        """4x3 rotor positions in body FRD (m)."""
        R = self.arm_length
        off = 0.0 if self.rotor_layout == "plus" else math.pi / 4.0
        ang = [off + i * math.pi / 2.0 for i in range(4)]
        return np.array([[R * math.cos(a), R * math.sin(a), 0.0] for a in ang])

    @property
    def yaw_signs(self) -> np.ndarray:
        """Yaw reaction sign of each rotor (thesis 4.39 row N: -, +, -, +)."""
        return np.array([-1.0, 1.0, -1.0, 1.0])

    @property
    def hover_thrust(self) -> float:
        return self.mass * 9.81

    def rotor_force(self, n):
        """Single-rotor thrust F = k_n n^p (4.38); n clipped to [0, 1]."""
        n = np.clip(n, 0.0, 1.0)
        return self.k_n * n ** self.rotor_exponent

    def rotor_speed_for_force(self, f, out=None):
        """Inverse of :meth:`rotor_force`, n = (F/k_n)^(1/p) (5.1 with exponent 1/p, docs/thesis.md E-11), F
        clipped to [0, k_n]. ``out``: an array to write into (the allocator's, no allocation per call;
        in-place ufuncs, 2x faster than ``np.clip``)."""
        if out is None:
            out = np.empty(np.shape(f))
        np.maximum(f, 0.0, out=out)
        np.minimum(out, self.k_n, out=out)
        out /= self.k_n
        out **= 1.0 / self.rotor_exponent
        return out if out.ndim else float(out)

    def rotor_speeds4(self, f0: float, f1: float, f2: float, f3: float) -> tuple:
        """:meth:`rotor_speed_for_force` of four rotor forces (N) as a tuple of floats: the same operations
        on Python floats, for the allocator's per-sample path. For p = 2 the square root, which numpy's power
        takes for the exponent 1/2: the same bits; for other exponents libm's pow, within an ulp or two of
        numpy's (whose power may be vectorised, depending on the CPU)."""
        kn = self.k_n
        p = self.rotor_exponent
        out = []
        for f in (f0, f1, f2, f3):
            x = f if f > 0.0 else 0.0
            x = (x if x < kn else kn) / kn
            out.append(math.sqrt(x) if p == 2.0 else x ** (1.0 / p))
        return tuple(out)


def inertia_about_cg(mass: float, r_rg, inertia_r) -> np.ndarray:
    """The 3x3 inertia about the CG, ``I_R - m (|r|^2 E - r r^T)`` (parallel-axis theorem; ``r``: reference
    point to CG; ``inertia_r``: 3x3, or the principal values), symmetrised (kg m^2)."""
    r = np.asarray(r_rg, dtype=float)
    i_r = np.asarray(inertia_r, dtype=float)
    i_r = np.diag(i_r) if i_r.ndim == 1 else i_r
    i_cg = i_r - float(mass) * (float(r @ r) * np.eye(3) - np.outer(r, r))
    return 0.5 * (i_cg + i_cg.T)


def min_cg_inertia(mass: float, r_rg, inertia_r) -> float:
    """Smallest eigenvalue of :func:`inertia_about_cg`: positive for every physical body (kg m^2)."""
    return float(np.linalg.eigvalsh(inertia_about_cg(mass, r_rg, inertia_r))[0])


def mixing_matrix(vp: VehicleParams) -> np.ndarray:
    """B such that [L, M, N, T]^T = B [F1..F4]^T (thesis 4.39, generalised to the layout).

    Rotor i at r_i (FRD) with thrust (0, 0, -F_i) gives moment r_i x F = (-y_i F, x_i F, 0)
    plus the yaw reaction s_i k_m F_i. For ``plus`` this is exactly (4.39).
    """
    pos = vp.rotor_positions
    B = np.empty((4, 4))
    B[0, :] = -pos[:, 1]
    B[1, :] = pos[:, 0]
    B[2, :] = vp.yaw_signs * vp.k_m
    B[3, :] = 1.0
    B[np.abs(B) < 1e-15] = 0.0
    return B
