"""Plant/controller parameter mismatch (thesis §7.1 §7.1, thesis §4.3.1 "uncertainty sources").

The controllers use the nominal :class:`quad_common.vehicle.VehicleParams`; a test gives the
simulator a perturbed copy so the plant differs from the model the controller inverts.
"""
from __future__ import annotations

from quad_common.vehicle import VehicleParams


def perturb_vehicle(vp: VehicleParams, mass: float = 1.0, inertia=1.0, k_n: float = 1.0, k_m: float = 1.0,
                    p: float | None = None) -> VehicleParams:
    """Copy of ``vp`` with mass, inertia (scalar or per-axis factors), k_n and k_m scaled.

    ``p`` (if given) replaces the rotor exponent of F = k_n n^p (eq. 4.38); k_n stays the thrust
    at n = 1, so the thrust curve changes shape but not its end point. Thrust limits and geometry
    are kept (they belong to the controller's allocation, thesis ch. 7).
    """
    for name, val in (("mass", mass), ("k_n", k_n), ("k_m", k_m)):
        if not float(val) > 0.0:
            raise ValueError(f"perturb_vehicle: {name} factor must be > 0, got {val!r}")
    if isinstance(inertia, (int, float)):
        fi = [float(inertia)] * 3
    else:
        fi = [float(x) for x in inertia]
        if len(fi) != 3:
            raise ValueError("perturb_vehicle: inertia factor must be a scalar or 3 values")
    if not all(x > 0.0 for x in fi):
        raise ValueError("perturb_vehicle: inertia factors must be > 0")
    kw = dict(mass=vp.mass * float(mass),
              inertia=[vp.inertia[i] * fi[i] for i in range(3)],
              k_n=vp.k_n * float(k_n),
              k_m=vp.k_m * float(k_m))
    if p is not None:
        if not 0.5 <= float(p) <= 3.0:
            raise ValueError(f"perturb_vehicle: exponent p = {p!r} outside [0.5, 3]")
        kw["rotor_exponent"] = float(p)
    return vp.replace(**kw)
