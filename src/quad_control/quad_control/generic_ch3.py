"""Generic second-order comparison of NDI and Backstepping, thesis ch. 3 (R-01..R-03).

Plant (2.19):  x1_dot = f1(x1) + g1(x1) x2,   x2_dot = f2(x1, x2) + g2(x1, x2) u_a,
with the actuator G_A(s) = 1/(tau s + 1) between the law's u and the plant input u_a
(§3.3.2: 25/(s+25)). Companion form (2.21): x3 = x1_dot, x3_dot = f3 + g3 u with
f3 = f1' x1_dot... (f1_dot + g1_dot x2 + g1 f2) and g3 = g1 g2.

Designs (one function :func:`control_law` evaluates all of them):

=====  ==========================================================================
a      non-cascaded NDI, u = g3^-1 (v - f3), v = x1r_ddot + kd e_dot + kp e (2.33)
b, f   cascaded NDI / cascaded Backstepping (identical), (3.2)-(3.4) with the
       inner-loop filter x2des_hat_dot = kf (x2des - x2des_hat) (3.3)
c      NDI with the original model and the nonlinear reference (3.14)-(3.16), with
       the modification term g1^-1 g1_dot (x2r - x2) (3.20); ``c0`` is (3.13), i.e.
       without the term (error dynamics 3.19)
d      analytical Backstepping on the original model (3.22), error dynamics (3.24)
e      analytical Backstepping on the companion form (§3.2.2); equals a when
       k1 k2 + 1 = kp and k1 + k2 = kd (3.27)
g      Backstepping with command filter (3.29), z2_hat = x2des_hat - x2 (docs/thesis.md E-05)
h      command-filtered Backstepping (3.34), xi1 = g1/(s + k1) (x2des_hat - x2des)
=====  ==========================================================================

Table 3.1 gains are in :data:`TABLE_3_1`. Design c's printed gains (k1 = k2 = 10) give
e'' + 10 e' + 100 e = 0 (zeta = 0.5) under (3.21), contradicting the published grouping
a = c = d = e; k1 = 5, k2 = 20 reproduce it (docs/thesis.md E-34). Both are provided:
``c`` uses 5/20, ``c_table`` the printed 10/10.

Integration is explicit Euler with the same update order as ``checks/ch3_sim.py``
(law from the current states, then filters, actuator, plant, reference), so the
numbers of docs/thesis.md D-2 are reproduced exactly for the linear example.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

DESIGNS = ("a", "b", "c", "c0", "d", "e", "f", "g", "h")

# Table 3.1 (§3.3.2) plus the corrected design-c gains (docs/thesis.md E-34)
TABLE_3_1 = {
    "a": dict(kd=20.0, kp=100.0),
    "c": dict(k1=5.0, k2=20.0),          # corrected; reproduces the published grouping
    "c_table": dict(k1=10.0, k2=10.0),   # as printed in Table 3.1
    "d": dict(k1=9.0, k2=11.0),
    "e": dict(k1=9.0, k2=11.0),
    "b": dict(k1=5.0, k2=20.0, kf=20.0),
    "f": dict(k1=5.0, k2=20.0, kf=20.0),
    "g-I": dict(k1=5.0, k2=20.0, kf=20.0),
    "h-I": dict(k1=5.0, k2=20.0, kf=20.0),
    "g-II": dict(k1=9.0, k2=11.0, kf=20.0),
    "h-II": dict(k1=9.0, k2=11.0, kf=20.0),
}

# the three performance groups of Figs. 3.9/3.10
GROUPS = {
    "blue": ("a", "c", "d", "e"),
    "cyan": ("b", "f", "g-I", "h-I"),
    "yellow": ("g-II", "h-II"),
}


@dataclass
class GenericPlant:
    """Scalar strict-feedback plant (2.19); derivatives are w.r.t. x1 (f1, g1) or (x1, x2) (f2, g2).

    Defaults are the §3.3.2 example x1_dot = x2, x2_dot = u (g1 = 1).
    ``df2``/``dg2`` are not needed by any design (they enter only f3's derivative).
    """
    f1: Callable[[float], float] = lambda x1: 0.0
    df1: Callable[[float], float] = lambda x1: 0.0
    g1: Callable[[float], float] = lambda x1: 1.0
    dg1: Callable[[float], float] = lambda x1: 0.0
    f2: Callable[[float, float], float] = lambda x1, x2: 0.0
    g2: Callable[[float, float], float] = lambda x1, x2: 1.0


def design_of(name: str) -> str:
    """'g-I' -> 'g', 'c_table' -> 'c'."""
    base = name.split("-")[0].split("_")[0]
    if base not in DESIGNS:
        raise ValueError(f"unknown ch. 3 design {name!r}; known: {DESIGNS}")
    return base


@dataclass
class LawState:
    """Internal states of the filtered designs: x2des_hat (3.3) and xi1 (3.34)."""
    x2des_hat: float = 0.0
    xi1: float = 0.0


def control_law(design: str, gains: dict, plant: GenericPlant, x1: float, x2: float,
                xr: float, xr_d: float, xr_dd: float, st: LawState):
    """Evaluate design ``design`` at the current state. Returns (u, bs_term, derivs).

    ``bs_term`` is the additional Backstepping term of g/h (g1 z1, g1 (z1 + xi1)) for Fig. 3.11
    (R-02), else 0. ``derivs`` = (x2des_hat_dot, xi1_dot) for the filter states (0 for the
    unfiltered designs). The caller integrates the filter states.
    """
    d = design_of(design)
    f1, g1 = plant.f1(x1), plant.g1(x1)
    f2, g2 = plant.f2(x1, x2), plant.g2(x1, x2)
    x1_d = f1 + g1 * x2                       # measured x1_dot (= x3 of the companion form)
    f1_d = plant.df1(x1) * x1_d               # time derivatives along the trajectory
    g1_d = plant.dg1(x1) * x1_d
    e = xr - x1
    e_d = xr_d - x1_d
    bs = 0.0
    if d in ("a", "e"):
        f3 = f1_d + g1_d * x2 + g1 * f2       # (2.21): x3_dot = f3 + g3 u
        g3 = g1 * g2
        if d == "a":
            v = xr_dd + gains["kd"] * e_d + gains["kp"] * e            # (2.33)
        else:
            k1, k2 = gains["k1"], gains["k2"]
            x3des = xr_d + k1 * e                                        # step 1
            x3des_d = xr_dd + k1 * e_d
            z3 = x3des - x1_d
            v = x3des_d + e + k2 * z3                                    # step 2, (3.25)
        return (v - f3) / g3, 0.0, (0.0, 0.0)
    k1, k2 = gains["k1"], gains["k2"]
    x2des = (-f1 + xr_d + k1 * e) / g1                                   # (3.2) / (3.22)
    if d in ("c", "c0", "d"):
        x2r = (xr_d - f1) / g1                                           # (3.14)
        x2r_d = (xr_dd - f1_d - g1_d * x2r) / g1                         # (3.16)
        w = x2r_d + k2 * (x2des - x2)
        if d == "c":
            w += g1_d / g1 * (x2r - x2)                                  # (3.20) modification
        elif d == "d":
            w += k1 * e_d / g1 - g1_d * k1 * e / (g1 * g1) + g1 * e      # (3.22)
        return (-f2 + w) / g2, 0.0, (0.0, 0.0)
    # filtered designs b, f, g, h
    kf = gains["kf"]
    xh = st.x2des_hat
    xh_d = kf * (x2des - xh)                                             # (3.3)
    w = xh_d + k2 * (xh - x2)                                            # (3.4)
    xi_d = 0.0
    if d == "g":
        bs = g1 * e                                                      # (3.29)
    elif d == "h":
        bs = g1 * (e + st.xi1)                                           # §3.2.5
        xi_d = -k1 * st.xi1 + g1 * (xh - x2des)                          # (3.34)
    return (-f2 + w + bs) / g2, bs, (xh_d, xi_d)


@dataclass
class Ch3Result:
    name: str
    t: np.ndarray
    x1: np.ndarray
    xr: np.ndarray
    u: np.ndarray
    bs_term: np.ndarray
    error: np.ndarray = field(init=False)

    def __post_init__(self):
        self.error = self.xr - self.x1

    @property
    def max_error(self) -> float:
        return float(np.max(np.abs(self.error)))

    def overshoot(self, command: float = 1.0) -> float:
        """Peak of x1 above the command, as a fraction of the command."""
        return float(np.max(self.x1) - command) / command


def reference_step(omega: float, zeta: float, xr: float, xr_d: float, xc: float) -> float:
    """Second-order reference model (2.24/2.25, damping sign corrected, docs/thesis.md E-04): x_r''."""
    return omega * omega * (xc - xr) - 2.0 * zeta * omega * xr_d


def simulate(name: str, gains: dict | None = None, plant: GenericPlant | None = None, *,
             dt: float = 1e-4, t_end: float = 2.0, command: float = 1.0, omega: float = 10.0,
             zeta: float = 1.0, tau_act: float = 0.04) -> Ch3Result:
    """Closed-loop step response of one design (§3.3.2 set-up, no sensor errors).

    ``name`` is a design letter or a Table 3.1 key ('g-II', 'c_table', ...); ``gains``
    default to :data:`TABLE_3_1`.
    """
    if gains is None:
        key = name if name in TABLE_3_1 else design_of(name)
        gains = TABLE_3_1[key]
    plant = plant or GenericPlant()
    n = int(round(t_end / dt))
    t = np.arange(n) * dt
    out_x1 = np.empty(n)
    out_xr = np.empty(n)
    out_u = np.empty(n)
    out_bs = np.empty(n)
    xr = xr_d = 0.0
    x1 = x2 = ua = 0.0
    st = LawState()
    for i in range(n):
        xr_dd = reference_step(omega, zeta, xr, xr_d, command)
        u, bs, (xh_d, xi_d) = control_law(name, gains, plant, x1, x2, xr, xr_d, xr_dd, st)
        out_x1[i] = x1
        out_xr[i] = xr
        out_u[i] = u
        out_bs[i] = bs
        st.xi1 += dt * xi_d
        st.x2des_hat += dt * xh_d
        ua += dt * (u - ua) / tau_act                        # actuator 1/(tau s + 1)
        x1_d = plant.f1(x1) + plant.g1(x1) * x2
        x2_d = plant.f2(x1, x2) + plant.g2(x1, x2) * ua
        x1 += dt * x1_d
        x2 += dt * x2_d
        xr += dt * xr_d
        xr_d += dt * xr_dd
    return Ch3Result(name, t, out_x1, out_xr, out_u, out_bs)


def run_table_3_1(**kw) -> dict:
    """All Table 3.1 designs (plus the printed design-c gains): name -> Ch3Result."""
    return {name: simulate(name, **kw) for name in TABLE_3_1}


def tss_closed_loop(k1: float, k2: float):
    """Cascaded linear loop (3.8)/(3.9): returns (omega0, zeta, k2/k1) of k1 k2/(s^2 + k2 s + k1 k2).

    With (3.11) the ratio is k2/k1 = 4 zeta^2; the thesis's (3.12) prints 4 zeta (equal at zeta = 1).
    """
    w0 = float(np.sqrt(k1 * k2))
    return w0, k2 / (2.0 * w0), k2 / k1
