"""Control allocation with saturation priorities (thesis §5.1, eqs. 5.1-5.4, R-28).

Inverse mixing (5.1): ``F = B^-1 [L, M, N, T]`` with ``B = quad_common.vehicle.mixing_matrix``
(thesis 4.39 for the ``plus`` layout, generalised to ``x``), then the force-to-rotor-speed map
``n_i = (F_i / k_n)^(1/p)`` (5.1 with the exponent read as 1/p, docs/thesis.md E-11) through
:meth:`VehicleParams.rotor_speed_for_force`. The controller's ``p`` (thesis flight code:
p = 1.5, §8.1.2.2 / ) is a controller-model parameter: ``rotor_exponent`` here
overrides the vehicle's (0 keeps it).

Saturation priorities (§5.1): roll/pitch first, then total thrust, then yaw. Eqs. (5.2)-(5.4)
are exactly per-rotor bounds; they are generalised here to
``F_min = T_min/4 <= F_i <= F_max = T_max/4`` for any layout whose mixing matrix inverts:

1. (5.2) (L, M) alone must fit in the rotor force span ``F_max - F_min``. Each axis is first
   clipped to its own maximum (for ``plus`` this is exactly ``L_max = M_max = (T_max/4 - T_min/4) R``);
   if the pair still does not fit (``x`` layout, both axes large), both are scaled by the same
   factor (direction kept).
2. (5.3) T is clipped so that every ``F_LM,i + T/4`` lies in the rotor range (this is the
   dynamic thrust limit ``max(|2L/R|, |2M/R|) < T < T_max - ...`` of (5.3) with F_min added).
3. (5.4) N is clipped so that every ``F_LM,i + T/4 + N c_i`` lies in the rotor range, and to
   ``|N| <= yaw_moment_max``.

So no rotor force is ever outside ``[F_min, F_max]`` (R-28). The allocation report
(:class:`quad_common.types.AllocationResult`) carries the achieved ``[L, M, N, T]`` and the
three saturation flags for pseudo-control hedging.

Hot path: plain float arithmetic, ``rotor_speeds4`` (the float form of ``rotor_speed_for_force``), and the
result arrays are updated in place (the same :class:`AllocationResult` is returned on every
call; copy it if you keep it).
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.params import ParamSpec, validate
from quad_common.types import AllocationResult
from quad_common.vehicle import VehicleParams, mixing_matrix

ALLOCATION_PARAMS = [
    ParamSpec("rotor_exponent", 0.0, "controller-model power index p in F = k_n n^p (thesis flight code 1.5); 0 = vehicle's", 0.0, 2.0),
    ParamSpec("k_n", 0.0, "controller-model rotor thrust at n = 1 (N); 0 = vehicle's (re-fit together with rotor_exponent)", 0.0, 200.0),
    ParamSpec("yaw_moment_max", 0.1, "yaw moment limit N_max (N m), thesis §6.3.2.1: about 0.1 N m", 0.0, 10.0),
    ParamSpec("thrust_min", 0.0, "minimum total thrust T_min (N); 0 = vehicle's (rotor minimum T_min/4)", 0.0, 100.0),
    ParamSpec("thrust_max", 0.0, "maximum total thrust T_max (N); 0 = vehicle's (rotor maximum T_max/4)", 0.0, 800.0),
]


class ControlAllocator:
    """Moments and thrust -> normalised rotor speeds, with priorities (5.1)-(5.4).

    ``vehicle`` is the controller's model of the vehicle (it may differ from the plant).
    """

    def __init__(self, vehicle: VehicleParams, params: dict | None = None):
        p = validate(ALLOCATION_PARAMS, params or {}, allow_unknown=True)
        kw = {}
        if p["rotor_exponent"] > 0.0:
            if p["rotor_exponent"] < 1.0:
                raise ValueError(f"allocation rotor_exponent must be in [1, 2] (or 0), got {p['rotor_exponent']}")
            kw["rotor_exponent"] = p["rotor_exponent"]
        if p["k_n"] > 0.0:
            kw["k_n"] = p["k_n"]
        self.vehicle = vehicle.replace(**kw) if kw else vehicle
        t_min = p["thrust_min"] or self.vehicle.thrust_min
        t_max = p["thrust_max"] or self.vehicle.thrust_max
        if not t_min < t_max:
            raise ValueError(f"allocation: thrust_min {t_min} must be below thrust_max {t_max}")
        if t_max > 4.0 * self.vehicle.k_n * (1.0 + 1e-9):
            raise ValueError(f"allocation: thrust_max {t_max} N exceeds 4 k_n = {4 * self.vehicle.k_n} N")
        self.thrust_min, self.thrust_max = float(t_min), float(t_max)
        self.f_min, self.f_max = self.thrust_min / 4.0, self.thrust_max / 4.0
        self.yaw_moment_max = float(p["yaw_moment_max"]) if p["yaw_moment_max"] > 0.0 else math.inf
        B = mixing_matrix(self.vehicle)
        if abs(np.linalg.det(B)) < 1e-12:
            raise ValueError("allocation: the mixing matrix is singular for this rotor layout")
        self.B = B
        Bi = np.linalg.inv(B)
        self.B_inv = Bi
        # columns of B^-1 as float tuples: F = L aL + M aM + N aN + T aT
        self._aL = tuple(Bi[:, 0].tolist())
        self._aM = tuple(Bi[:, 1].tolist())
        self._aN = tuple(Bi[:, 2].tolist())
        self._aT = tuple(Bi[:, 3].tolist())
        if min(self._aT) <= 0.0:
            raise ValueError("allocation: every rotor must contribute positively to the thrust")
        self._B = tuple(tuple(row) for row in B.tolist())
        span = self.f_max - self.f_min
        # per-axis solo limits (5.2): span of the L (M) column times |L| must fit
        sL = max(self._aL) - min(self._aL)
        sM = max(self._aM) - min(self._aM)
        self.roll_moment_max = span / sL if sL > 0.0 else math.inf
        self.pitch_moment_max = span / sM if sM > 0.0 else math.inf
        self._span = span
        self.result = AllocationResult()
        self._forces = self.result.forces

    @property
    def moment_limits(self) -> tuple:
        """(L_max, M_max, N_max) of step 1 / step 3 alone (N m)."""
        return self.roll_moment_max, self.pitch_moment_max, self.yaw_moment_max

    def allocate(self, L: float, M: float, N: float, T: float) -> AllocationResult:
        """Allocate moments ``L, M, N`` (N m, FRD) and total thrust ``T`` (N).

        Raises ``ValueError`` for a non-finite input (callers hold their last good output).
        """
        L = float(L); M = float(M); N = float(N); T = float(T)
        if not (math.isfinite(L) and math.isfinite(M) and math.isfinite(N) and math.isfinite(T)):
            raise ValueError(f"allocate: non-finite demand L={L} M={M} N={N} T={T}")
        aL, aM, aN, aT = self._aL, self._aM, self._aN, self._aT
        f_min, f_max, span = self.f_min, self.f_max, self._span
        res = self.result
        # ---- step 1 (5.2): roll / pitch alone
        sat_rp = False
        Lm, Mm = self.roll_moment_max, self.pitch_moment_max
        if L > Lm:
            L = Lm; sat_rp = True
        elif L < -Lm:
            L = -Lm; sat_rp = True
        if M > Mm:
            M = Mm; sat_rp = True
        elif M < -Mm:
            M = -Mm; sat_rp = True
        f0 = L * aL[0] + M * aM[0]
        f1 = L * aL[1] + M * aM[1]
        f2 = L * aL[2] + M * aM[2]
        f3 = L * aL[3] + M * aM[3]
        hi = max(f0, f1, f2, f3)
        lo = min(f0, f1, f2, f3)
        s = hi - lo
        if s > span:
            k = span / s
            L *= k; M *= k; f0 *= k; f1 *= k; f2 *= k; f3 *= k
            hi *= k; lo *= k
            sat_rp = True
        # ---- step 2 (5.3): thrust within what the rotors have left
        t_lo = max((f_min - f0) / aT[0], (f_min - f1) / aT[1], (f_min - f2) / aT[2], (f_min - f3) / aT[3])
        t_hi = min((f_max - f0) / aT[0], (f_max - f1) / aT[1], (f_max - f2) / aT[2], (f_max - f3) / aT[3])
        if t_lo > t_hi:           # only by round-off after step 1
            t_lo = t_hi = 0.5 * (t_lo + t_hi)
        sat_t = False
        if T < t_lo:
            T = t_lo; sat_t = True
        elif T > t_hi:
            T = t_hi; sat_t = True
        f0 += T * aT[0]; f1 += T * aT[1]; f2 += T * aT[2]; f3 += T * aT[3]
        # ---- step 3 (5.4): yaw with what is left
        n_lo = -self.yaw_moment_max
        n_hi = self.yaw_moment_max
        for fi, ci in ((f0, aN[0]), (f1, aN[1]), (f2, aN[2]), (f3, aN[3])):
            if ci > 0.0:
                a = (f_min - fi) / ci; b = (f_max - fi) / ci
            elif ci < 0.0:
                a = (f_max - fi) / ci; b = (f_min - fi) / ci
            else:
                continue
            if a > n_lo:
                n_lo = a
            if b < n_hi:
                n_hi = b
        if n_lo > n_hi:
            n_lo = n_hi = 0.0
        sat_y = False
        if N < n_lo:
            N = n_lo; sat_y = True
        elif N > n_hi:
            N = n_hi; sat_y = True
        f0 += N * aN[0]; f1 += N * aN[1]; f2 += N * aN[2]; f3 += N * aN[3]
        # round-off guard: never outside the rotor range
        f0 = f_min if f0 < f_min else f_max if f0 > f_max else f0
        f1 = f_min if f1 < f_min else f_max if f1 > f_max else f1
        f2 = f_min if f2 < f_min else f_max if f2 > f_max else f2
        f3 = f_min if f3 < f_min else f_max if f3 > f_max else f3
        F = self._forces
        F[0] = f0; F[1] = f1; F[2] = f2; F[3] = f3
        B = self._B
        ach = res.achieved
        for i in range(4):
            r = B[i]
            ach[i] = r[0] * f0 + r[1] * f1 + r[2] * f2 + r[3] * f3
        nn = res.n
        nn[0], nn[1], nn[2], nn[3] = self.vehicle.rotor_speeds4(f0, f1, f2, f3)
        res.sat_roll_pitch = sat_rp
        res.sat_thrust = sat_t
        res.sat_yaw = sat_y
        return res

    def forces_to_rotor_speeds(self, forces) -> np.ndarray:
        """n = (F / k_n)^(1/p) with the controller model (5.1, docs/thesis.md E-11)."""
        return self.vehicle.rotor_speed_for_force(np.asarray(forces, dtype=float))

    def idle(self) -> AllocationResult:
        """Motors stopped (n = 0): for the disarmed / landed states (no thrust, no moments)."""
        res = self.result
        res.n[:] = 0.0
        res.forces[:] = 0.0
        res.achieved[:] = 0.0
        res.sat_roll_pitch = res.sat_thrust = res.sat_yaw = False
        return res
