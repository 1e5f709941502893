#!/usr/bin/env python3
"""Peer benchmark: our default flight controller against rotorpy's ``SE3Control`` inside rotorpy's plant.

Both controllers fly the **same** rotorpy 3.0.0 ``Multirotor`` (Hummingbird parameter set,
``aero=True``: parasitic drag, rotor drag, induced inflow and translational lift) commanding
motor speeds (``cmd_motor_speeds``, rad/s) at the same simulation rate (1 kHz, our T_s = 1 ms;
SE3 is stepped at 1 kHz too, so neither controller gets a rate advantage). Same cases, same
initial states, same wind sequences in one run.

Ours = the flight core behind rotorpy's controller interface, ``quad_bringup.adapters.FlatOutputController``
(``update(t, state, flat_output)``, the object a user plugs into rotorpy), design b2 + L1: the outer loop
(``quad_control.outer_loop``: reference generator with the 4th-order reference model, ``tracking.REF_PARAMS``,
fed with the flat output's r, v, a -> RD3 NDI position loop, here stepped at 1 kHz) and the inner loop
(``quad_control.inner_loop``: supervisor, RD1 rate loop + L1 + allocation), gains ``gains.flight_gains``
with default parameters, the flight core's one design: bandwidths from the model's motor time constant
lowered until every loop keeps 45 deg / 6 dB (for rotorpy's 5 ms motor a 60 rad/s rate loop,
horizontal position poles at 6 rad/s and vertical ones at 8.7 rad/s: the motor rule's 20 rad/s lowered to
the vertical loop's 45 deg; the thesis vehicle's ~30 ms motor gives the flight-tested 30 rad/s /
3 rad/s), the position loop's known linear drag (``position_rd3`` ``drag_compensation``, thesis 4.50); the
disturbance-force rate feed-forward (``quad_control.disturbance_rate``: the rate of the measured
specific-force residual, which holds the wind's drag, fed to the inversion 6.20) is on, as by default
(``disturbance_rate_gain`` 1; 0 is the thesis's law). Its vehicle model comes from rotorpy's
*parameter set* only (``quad_sim.rotorpy_crosscheck.vehicle_from_rotorpy``: mass, inertia, arm,
X layout, ``k_n = k_eta omega_max^2`` with omega_max = rotor_speed_max, ``k_m = k_m,rp / k_eta``,
``tau_motor = tau_m``, ``drag_linear = diag(k_d, k_d, k_z) sum(omega_hover)`` from the rotor-drag
and induced-inflow coefficients; the adapter's ``vehicle_from_params`` builds the same model), never from the
plant at run time. Navigation: rotorpy's true x, v, q, w (what its controller interface gives), mapped to
NED/FRD by the adapter (``quad_common.frames`` + the body map, which for this parameter set is the
permutation ``P`` of rotorpy_crosscheck: x_ours = P x_rp, omega_ours = P omega_rp; rotor i = rotor i); the
specific force the b2 loops feed back is the adapter's estimate from the velocity difference.

Variants of ours (both measured against the raw trajectory):

* ``ref`` (default stack, the headline number): the controller tracks the reference-model output;
  with feed-forward up to jerk the 4th-order model still lags a trajectory with non-zero snap
  (error transfer ``s^4 / (s + omega)^4``), measured separately as ``ref_lag_rmse_m``.
* ``direct``: the raw trajectory sample (r, v, a, j, s, yaw) goes to the position loop directly
  (no reference model: the adapter's ``reference_model=False``), i.e. the information SE3 gets (SE3
  uses x, v, a, yaw, yaw rate) plus the jerk. Flown on the no-wind cases by default (the lag does not depend on the wind), everywhere
  with ``--full``.
* ablation (``--ablation`` only, :data:`VARIANTS`): ``legacy`` = the previous headline (the
  Hummingbird's flight-tested gains sized for a ~30 ms motor, no drag model), ``hb_gains`` = those
  gains with the drag model, ``no_drag`` = the motor-derived gains without the drag model.

Peer: rotorpy's ``SE3Control(quad_params)`` (default gains kp_pos [6.5, 6.5, 15], kd_pos [4, 4, 9],
kp_att 544, kd_att 46.64 from the parameter set), true state. In the turbulence cases the peer also flies a
sweep of its position bandwidth (:data:`SE3_SWEEP`: ``kp_pos x s^2``, ``kd_pos x s``, s = 1 ... 5, same
damping, extended until the best scale is interior or SE3 diverges above it) and its best RMSE of the sweep is
the one ours is compared with; ours flies its default design, unswept (``--ours-sweep``: also the
margin-accepted settings of :data:`OURS_SWEEP`, its best compared, ``ratio_gust_max_ours_default`` = the default
alone; the faster settings are better in every turbulence case, 30-40 % below the default, except the fastest on
the 0.3 Hz circle at sigma 3, 1.2 g of turn plus the gusts, where its rotors sit at a limit and it is 15x worse than
the default: the margins the parameter layer checks are linear). There the comparison is one of
disturbance rejection with the same information: ours ``direct`` (the raw trajectory, like SE3) against the
peer's best (``ratio``); ``ratio_se3_default`` = ours direct against the peer's default gains,
``ratio_ref_vs_best`` = the default stack (with the reference model, whose lag does not depend on the wind)
against the peer's best.

Desired trajectories: rotorpy's own trajectory objects (ENU, mapped to NED for ours):
hover at (0, 0, 1); ``ThreeDCircularTraj`` r = 2 m at 0.1 / 0.2 / 0.3 Hz; ``TwoDLissajous``
A = B = 2, a = 1, b = 2 (rad/s), height 1; ``MinSnap`` through 5 waypoints (v_avg 1.5 m/s).
Each without wind, with ``ConstantWind(3, 0, 0)`` and with ``DrydenGust`` (mean (2, 0, 0),
sigma (1, 1, 0.5), as in the tool notes' SE3 baseline). Strong turbulence on the fast trajectories
(circle 0.3 Hz, lissajous): mean (2, 0, 0) + our simulator's Dryden model at 1 kHz with sigma 1, 2, 3 m/s
horizontal and half that vertical (``gusts.rotorpy_gust_sequence``: rotorpy's ``DrydenGust`` takes one
unit noise sample per call, which at 1 kHz gives far less than the requested intensity). The wind
sequence of a case is generated once (seeded) and replayed identically for every controller. Initial state
(:func:`initial_state`, identical for both): in trim on the trajectory -- position and velocity of the flat outputs,
thrust direction and rotor speeds that give the trajectory's acceleration in rotorpy's own aerodynamics and the
wind at t = 0, the flat outputs' body rates. ``--start untrimmed`` releases the vehicle on the trajectory untrimmed (thrust
direction of ``a + g``, zero body rates): on the lissajous, which starts at 4.5 m/s with 16 m/s^3 of jerk, that is
~2 m/s^2 of unbalanced drag and ~1.6 rad/s of missing body rate, a transient of 2-3 cm for either controller in the
first second that is then most of a 5 s run's error.

Error metric: RMSE over the whole run of |x(t) - x_des(t)| with x_des the raw rotorpy trajectory,
the same for every controller. ``ratio = ours_rmse / se3_rmse``. A case where both RMSEs are
below 1 mm (hover without wind: SE3 holds a perfectly initialised hover exactly, ours sees
IMU noise) gets ``ratio = null`` and is left out of the maxima.

Integration: rotorpy's ``Multirotor.step`` (scipy ``solve_ivp``) with
``{'method': 'RK23', 'first_step': dt}`` by default: 4 instead of 8 dynamics evaluations per 1 ms
step (about 2x faster than rotorpy's default RK45); on lissajous + Dryden (3 s) both give the same
RMSE and max to 1e-6 m for SE3 and ours. ``--integrator rk45`` uses rotorpy's default.

Timing: ``ours_us_per_step`` = median wall time of ``FlatOutputController.update`` (frame conversion,
reference model, position loop, supervisor, rate loop with L1 and allocation) per 1 kHz step;
``se3_us_per_step`` = median of ``SE3Control.update``. The plant step is not included in either.

The loss mechanism the two model terms remove (``legacy``: no wind, fast circles / lissajous):
rotorpy's rotor drag ``H = -k_d omega_i v_air`` is a body drag of about ``k_d sum(omega_i) / m ~
0.45 1/s``. The accelerometer feedback of b2 measures the drag *force* (through the 20 rad/s low
pass, i.e. late), but the jerk model (6.19) that the RD3 loop inverts has no drag *rate*, so on a
circle the unmodelled jerk ``~0.45 |a|`` leaves a position error of about ``0.45 |a| / K0`` (K0 = 27
for 3 rad/s poles): 0.05 m at 0.2 Hz and 0.12 m at 0.3 Hz, growing with omega^2. The drag model
feeds the drag forward at the acceleration level and inverts its rate at the jerk level; the
motor-derived gains (K0 = 216) shrink whatever model error is left. What remains against the raw
trajectory on the fast cases is mostly the reference model's lag (``ref_lag_rmse_m``, the
``direct`` variant does not have it).

Outputs: table on stdout, bench/out/peer/fastest.png (ours vs SE3 on the fastest nominal case),
bench/out/peer/results.json; last line one JSON object with ``cases`` ({name, ours_rmse_m,
se3_rmse_m, ratio, ...}), ``ratio_nominal_max``, ``ratio_wind_max`` (constant wind and rotorpy's
Dryden), ``ratio_gust_max`` (the turbulence cases, against the peer's best swept gain;
``ratio_gust_strongest_max``: the sigma 3 m/s cases), ``gust_saturation_pct``, ``ours_us_per_step``,
``se3_us_per_step`` (+ extras).

    .venv/bin/python bench/peer_rotorpy.py [--quick] [--full] [--ablation] [--jobs N] [--duration S]
                                           [--integrator rk23|rk45] [--seed N] [--only-gusts] [--sigmas S ...]
                                           [--sweep S ...] [--ours-sweep]

``--quick``: 5 s per case, no ``direct`` runs. ``--jobs``: worker processes (default 2; the runs are
independent, results do not depend on it).
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import statistics
import sys
import time
import types

_BENCH = os.path.dirname(os.path.abspath(__file__))
_ROOT = os.path.dirname(_BENCH)
for _p in ("quad_common", "quad_sim", "quad_reference", "quad_control", "quad_estimation"):
    _d = os.path.join(_ROOT, "src", _p)
    if _d not in sys.path:
        sys.path.insert(0, _d)
if _BENCH not in sys.path:
    sys.path.insert(0, _BENCH)

import numpy as np  # noqa: E402

for _p in ("quad_bringup",):
    _d = os.path.join(_ROOT, "src", _p)
    if _d not in sys.path:
        sys.path.insert(0, _d)

from quad_bringup.adapters import FlatOutputController  # noqa: E402
from quad_common.rotations import G0  # noqa: E402
from quad_common.types import RefState  # noqa: E402
from quad_control.designs import b2_bandwidth  # noqa: E402
from quad_reference.trajectories import Trajectory  # noqa: E402
from quad_sim.rotorpy_crosscheck import P, rotorpy_params, vehicle_from_rotorpy  # noqa: E402
from tracking import GAIN_PARAMS, POS_PARAMS, REF_PARAMS, peak_speed  # noqa: E402
import gusts  # noqa: E402  (turbulence cases: the simulator's Dryden series replayed to both controllers)

from rotorpy.controllers.quadrotor_control import SE3Control  # noqa: E402
from rotorpy.trajectories.circular_traj import ThreeDCircularTraj  # noqa: E402
from rotorpy.trajectories.hover_traj import HoverTraj  # noqa: E402
from rotorpy.trajectories.lissajous_traj import TwoDLissajous  # noqa: E402
from rotorpy.trajectories.minsnap import MinSnap  # noqa: E402
from rotorpy.vehicles.multirotor import Multirotor  # noqa: E402
from rotorpy.wind.default_winds import ConstantWind, NoWind  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402


def _import_dryden():
    """rotorpy.wind.dryden_winds with a temporary torch stub (its dryden_utils does a hard ``import torch``;
    the numpy DrydenGust never calls it, the stub only satisfies the import and the Batched* default args)."""
    if importlib.util.find_spec("torch") is not None:
        from rotorpy.wind.dryden_winds import DrydenGust
        return DrydenGust
    stub = types.ModuleType("torch")
    stub.tensor = lambda *a, **k: None
    stub.Tensor = type("Tensor", (), {})
    sys.modules["torch"] = stub
    try:
        from rotorpy.wind.dryden_winds import DrydenGust
    finally:
        del sys.modules["torch"]
    return DrydenGust


DrydenGust = _import_dryden()

DT = 0.001
Z_EPS = 1e-3          # both RMSEs below this: ratio not meaningful
OUT_DIR = os.path.join(_BENCH, "out", "peer")
MINSNAP_POINTS = np.array([[0.0, 0.0, 1.0], [3.0, 1.0, 1.5], [3.0, -3.0, 2.0], [-1.0, -2.0, 1.0], [0.0, 0.0, 1.0]])
WINDS = ("none", "const3", "dryden")
# heading: a rotation by psi about rotorpy's z maps to one about P e_z = P[2, 2] e_z of ours
_YAW_SIGN = float(P[2, 2])
# Variants of ours: (gain parameters for gains.design_b2, position-loop parameters on top of POS_PARAMS).
# 'ref' (headline) and 'direct': gains designed by gains.auto_bandwidths from the model's motor time constant
# (rotorpy's tau_m = 5 ms: rate loop 60 rad/s, position poles 6 rad/s), the parameter set's rotor drag in the
# position loop's model (position_rd3 drag_compensation, drag_linear from rotorpy_crosscheck.drag_from_rotorpy).
# Ablation (--ablation): 'legacy' = the previous headline (the Hummingbird's flight-tested gains sized for a
# ~30 ms motor, no drag model), 'hb_gains' = those gains + the drag model, 'no_drag' = own gains, no drag model.
THESIS_GAINS = {"rate_omega_xy": 30.0, "pos_omega_xy": 3.0, "pos_omega_z": 3.0}
# 'ref' / 'direct' also fly the accelerometer filter whose loops keep 45 deg / 6 dB (bench/margins.py, the
# f_z of the motor model plus the 60 rad/s low-passed model error: the 20 rad/s low-pass in the thrust channel
# leaves the 5 ms motor's vertical loop without phase margin)
VARIANTS = {"ref": ({}, dict(gusts.POS_PARAMS, drag_compensation=True)),
            "direct": ({}, dict(gusts.POS_PARAMS, drag_compensation=True)),
            "legacy": (THESIS_GAINS, {"drag_compensation": False}),
            "hb_gains": (THESIS_GAINS, {"drag_compensation": True}),
            "no_drag": ({}, {"drag_compensation": False})}
ABLATION = ("legacy", "hb_gains", "no_drag")
DRYDEN = {"avg_wind": np.array([2.0, 0.0, 0.0]), "sig_wind": np.array([1.0, 1.0, 0.5]), "altitude": 2.0}
# The peer's best gain in turbulence: SE3Control's position loop is a PD (no integral), so its disturbance
# rejection grows with its position gains until its attitude loop (sqrt(kp_att) = 23 rad/s) no longer keeps up.
# Sweep of its position bandwidth scale s: kp_pos = s^2 kp_pos,0 and kd_pos = s kd_pos,0 (the same damping ratio,
# natural frequency x s; the attitude gains of the parameter set unchanged), flown on every turbulence case; the
# peer's result in a case is its best over the sweep (s = 1 is rotorpy's default). The sweep extends until the
# best scale is interior in every case or SE3 diverges above it: on the 0.3 Hz circle the best is 2 (3 is worse
# or diverges), on the lissajous 4 (5 diverges: the position loop's natural frequency sqrt(kp_pos,xy) = 12.7 rad/s
# there is within a factor 2 of the attitude loop's).
# Ours flies its one default design (no sweep of ours).
SE3_SWEEP = (1.0, 2.0, 3.0, 4.0, 5.0)
# The same rule for ours (--ours-sweep): its default design plus explicit rate / horizontal position bandwidths
# that the parameter layer accepts for this vehicle (gains.flight_gains: time-scale separation and 45 deg / 6 dB in
# every loop, else refused and skipped), flown as 'direct' on every turbulence case; ours' result is its best.
OURS_SWEEP = ({}, {"rate_omega_xy": 80.0, "pos_omega_xy": 8.0}, {"rate_omega_xy": 100.0, "pos_omega_xy": 10.0})
DIVERGED_M = 50.0     # a run whose position error exceeds this is stopped and counts as diverged (RMSE inf)


# ---------------------------------------------------------------------------------------------
# trajectories
# ---------------------------------------------------------------------------------------------
def rotorpy_trajectory(kind: str):
    """A fresh rotorpy trajectory object (ENU) for a trajectory name."""
    if kind == "hover":
        return HoverTraj(x0=np.array([0.0, 0.0, 1.0]))
    if kind.startswith("circle"):
        f = float(kind.split("_")[1])
        return ThreeDCircularTraj(center=np.array([0.0, 0.0, 1.0]), radius=np.array([2.0, 2.0, 0.0]),
                                  freq=np.array([f, f, 0.0]))
    if kind == "lissajous":
        return TwoDLissajous(A=2.0, B=2.0, a=1.0, b=2.0, delta=0.0, height=1.0)
    if kind == "minsnap":
        return MinSnap(MINSNAP_POINTS, v_avg=1.5, verbose=False)
    raise ValueError(kind)


class RotorpyTrajectory(Trajectory):
    """Our ``Trajectory`` interface (NED RefState) over a rotorpy trajectory object (ENU flat outputs).

    r, v, a, j, s map with P (x_ours = P x_rp); the heading maps as psi_ours = -psi_rp (rotation
    about 'up' by psi is rotation about 'down' by -psi under P; rotorpy's yaw 0 = our yaw 0).
    """

    def __init__(self, rp_traj, duration: float):
        self.rp = rp_traj
        self.duration = float(duration)

    def sample(self, t, out=None):
        fl = self.rp.update(t)
        o = out if out is not None else RefState()
        for dst, key in ((o.r, "x"), (o.v, "x_dot"), (o.a, "x_ddot"), (o.j, "x_dddot"), (o.s, "x_ddddot")):
            dst[:] = P @ np.asarray(fl[key], dtype=float)
        o.yaw = _YAW_SIGN * float(fl["yaw"])
        o.yaw_rate = _YAW_SIGN * float(fl["yaw_dot"])
        o.yaw_acc = _YAW_SIGN * float(fl.get("yaw_ddot", 0.0))
        o.t = float(t)
        return o


START_MODES = ("trim", "untrimmed")
TRIM_ITERATIONS = 20


def initial_state(flat: dict, qp: dict, wind0=None, start: str = "trim") -> dict:
    """rotorpy state on the trajectory, identical for every controller of a case.

    ``trim`` (default): in trim on the trajectory in the plant's own aerodynamics and the wind of t = 0 --
    thrust direction and rotor speeds such that rotorpy's ``Multirotor.statedot`` gives the flat outputs'
    acceleration (fixed-point iteration ``f <- f + m (a - v_dot)`` from ``m (a + g e_z)``), heading of the flat
    output, body rates of the flat outputs' jerk (``h = m / |f| (j - (b3 . j) b3)``, ``p = -h . b2``,
    ``q = h . b1``, ``r = yaw_dot b3_z``). ``untrimmed``: attitude of ``a + g e_z`` (no drag, no wind), rotor
    speeds of its magnitude, zero body rates -- a start off the trajectory by the drag at the start speed
    (on the lissajous 4.5 m/s, ~2 m/s^2) and by its body rates (~1.6 rad/s), whose transient then dominates
    the first second of either controller's error."""
    if start not in START_MODES:
        raise ValueError(f"start must be one of {START_MODES}")
    m = float(qp["mass"])
    a = np.asarray(flat["x_ddot"], dtype=float)
    j = np.asarray(flat.get("x_dddot", np.zeros(3)), dtype=float)
    yaw = float(flat["yaw"])
    yaw_dot = float(flat.get("yaw_dot", 0.0))
    wind = np.zeros(3) if wind0 is None else np.asarray(wind0, dtype=float)
    f = m * (a + np.array([0.0, 0.0, G0]))
    veh = Multirotor(qp, control_abstraction="cmd_motor_speeds", aero=True, enable_ground=False) \
        if start == "trim" else None
    for it in range(TRIM_ITERATIONS if veh is not None else 1):
        fn = max(float(np.linalg.norm(f)), 1e-6)          # (a thrust of zero has no direction: up)
        b3 = f / fn if fn > 1e-6 else np.array([0.0, 0.0, 1.0])
        c1 = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        b2 = np.cross(b3, c1)
        nb2 = float(np.linalg.norm(b2))
        b2 = b2 / nb2 if nb2 > 1e-9 else np.cross(b3, np.array([-math.sin(yaw), math.cos(yaw), 0.0]))
        b1 = np.cross(b2, b3)
        q = Rotation.from_matrix(np.stack([b1, b2, b3]).T).as_quat()
        w_rot = math.sqrt(fn / (4.0 * qp["k_eta"]))
        if veh is None:
            w = np.zeros(3)
        else:
            h = m / fn * (j - float(b3 @ j) * b3)
            w = np.array([-float(h @ b2), float(h @ b1), yaw_dot * float(b3[2])])
        s = {"x": np.array(flat["x"], dtype=float), "v": np.array(flat["x_dot"], dtype=float), "q": q,
             "w": w, "wind": wind.copy(), "rotor_speeds": np.full(4, w_rot)}
        if veh is None:
            break
        v_dot = np.asarray(veh.statedot(s, {"cmd_motor_speeds": s["rotor_speeds"]}, DT)["vdot"], dtype=float)
        f = f + m * (a - v_dot)
    return s


def wind_sequence(kind: str, n: int, seed: int) -> np.ndarray:
    """(n, 3) wind in rotorpy's world frame (ENU), one row per step, generated once per case."""
    if kind == "none":
        prof = NoWind()
    elif kind == "const3":
        prof = ConstantWind(3.0, 0.0, 0.0)
    elif kind == "dryden":
        np.random.seed(seed)   # the Dryden filters draw from numpy's global generator
        prof = DrydenGust(dt=DT, **DRYDEN)
    elif kind.startswith("gust"):   # gust<sigma>: mean (2, 0, 0) + the simulator's Dryden at 1 kHz
        return gusts.rotorpy_gust_sequence(float(kind[4:]), n, DT, seed)
    else:
        raise ValueError(kind)
    x = np.zeros(3)
    return np.array([np.asarray(prof.update(k * DT, x), dtype=float) for k in range(n)])


# ---------------------------------------------------------------------------------------------
# our stack on rotorpy's state
# ---------------------------------------------------------------------------------------------
def ours_params(variant: str) -> dict:
    """The flight core's parameters (nested by node) for a variant of ours: the gains in both loops (the
    position design and the rate loop derive from the same ``design_b2``), the position-loop options, the
    reference model of ``tracking.REF_PARAMS``, the position loop at the 1 kHz of the plant. ``direct@k``: the
    direct variant with the gains of ``OURS_SWEEP[k]``."""
    if variant.startswith("direct@"):
        gp, pp = OURS_SWEEP[int(variant[7:])], VARIANTS["direct"][1]
    else:
        gp, pp = VARIANTS[variant]
    gains = dict(GAIN_PARAMS, **gp)
    return {"reference_model": dict(REF_PARAMS),
            "position_controller": {"rate_hz": 1.0 / DT, "gains": gains, "position": dict(POS_PARAMS, **pp)},
            "rate_controller": {"gains": gains}}


def ours_controller(qp: dict, variant: str = "ref") -> FlatOutputController:
    """Ours: the flight core behind rotorpy's controller interface (module doc)."""
    return FlatOutputController(qp, params=ours_params(variant), reference_model=not variant.startswith("direct"))


# ---------------------------------------------------------------------------------------------
# one run
# ---------------------------------------------------------------------------------------------
def integrator_kwargs(name: str):
    if name == "rk45":
        return None                      # rotorpy's default: {'method': 'RK45'}
    return {"method": "RK23", "first_step": DT}


def run(job: dict) -> dict:
    """One controller on one case. job: case, traj, wind, ctrl ('se3' or a key of VARIANTS), duration, seed, integrator."""
    qp = rotorpy_params()
    n = int(round(job["duration"] / DT))
    rp_traj = rotorpy_trajectory(job["traj"])
    traj = RotorpyTrajectory(rp_traj, job["duration"])
    wind = wind_sequence(job["wind"], n + 1, job["seed"])
    veh = Multirotor(qp, control_abstraction="cmd_motor_speeds", aero=True, enable_ground=False,
                     integrator_kwargs=integrator_kwargs(job["integrator"]))
    flat0 = rp_traj.update(0.0)
    s = initial_state(flat0, qp, wind[0], job.get("start", "trim"))
    ctrl = job["ctrl"]
    err = np.empty(n)
    err_ref = np.empty(n) if not ctrl.startswith(("se3", "direct")) else None
    lag = np.empty(n) if err_ref is not None else None
    dec = 10
    trace = {"t": [], "x": [], "x_des": []}
    t_ctrl = []
    perf = time.perf_counter_ns
    rotor_nan = False
    sat_count = 0
    diverged = False
    if ctrl.startswith("se3"):
        se3 = SE3Control(qp)
        scale = float(ctrl[4:]) if ctrl.startswith("se3@") else 1.0     # SE3_SWEEP: position bandwidth x scale
        se3.kp_pos = se3.kp_pos * scale * scale
        se3.kd_pos = se3.kd_pos * scale
        for k in range(n):
            t = k * DT
            flat = rp_traj.update(t)
            t0 = perf()
            u = se3.update(t, s, flat)
            t_ctrl.append(perf() - t0)
            x = s["x"]
            err[k] = math.sqrt(float(np.sum((x - flat["x"]) ** 2)))
            if not err[k] < DIVERGED_M:          # (also NaN)
                diverged = True
                err = err[:k + 1]
                break
            if k % dec == 0:
                trace["t"].append(t); trace["x"].append(x.tolist()); trace["x_des"].append(list(map(float, flat["x"])))
            s = veh.step(s, {"cmd_motor_speeds": u["cmd_motor_speeds"]}, DT)
            s["wind"] = wind[k + 1]
    else:
        ours = ours_controller(qp, ctrl)
        for k in range(n):
            t = k * DT
            flat = rp_traj.update(t)
            t0 = perf()
            u = ours.update(t, s, flat)
            t_ctrl.append(perf() - t0)
            w_cmd = u["cmd_motor_speeds"]
            if not np.all(np.isfinite(w_cmd)):
                rotor_nan = True
            st = ours.inner.ctrl.status()
            if st["sat_roll_pitch"] or st["sat_thrust"]:
                sat_count += 1
            x = s["x"]
            e = x - np.asarray(flat["x"], dtype=float)
            err[k] = math.sqrt(float(e @ e))
            if err_ref is not None:
                ref = ours.outer.reference.ref
                r_used = P @ ref.r if ref is not None else x            # NED -> rotorpy world (P = P^T)
                d = x - r_used
                err_ref[k] = math.sqrt(float(d @ d))
                d = r_used - np.asarray(flat["x"], dtype=float)
                lag[k] = math.sqrt(float(d @ d))
            if k % dec == 0:
                trace["t"].append(t); trace["x"].append(x.tolist()); trace["x_des"].append(list(map(float, flat["x"])))
            s = veh.step(s, {"cmd_motor_speeds": w_cmd}, DT)
            s["wind"] = wind[k + 1]
    rmse = math.inf if diverged else float(math.sqrt(np.mean(err ** 2)))
    out = {"case": job["case"], "ctrl": ctrl, "rmse": rmse, "max": float(np.nanmax(err)) if not diverged else math.inf,
           "diverged": diverged,
           "ctrl_us": statistics.median(t_ctrl) / 1e3, "rotor_nan": rotor_nan, "sat_steps": sat_count,
           "trace": trace}
    if err_ref is not None:
        out["rmse_vs_ref"] = float(math.sqrt(np.mean(err_ref ** 2)))
        out["ref_lag_rmse"] = float(math.sqrt(np.mean(lag ** 2)))
    return out


# ---------------------------------------------------------------------------------------------
def ours_accepts(k: int) -> bool:
    """Whether the parameter layer accepts OURS_SWEEP[k] for rotorpy's vehicle (margins and time-scale rules)."""
    try:
        ours_controller(rotorpy_params(), f"direct@{k}")
    except ValueError as e:
        print(f"ours sweep {OURS_SWEEP[k]} refused: {e}")
        return False
    return True


def make_jobs(a) -> tuple:
    trajs = ["hover", "circle_0.1", "circle_0.2", "circle_0.3", "lissajous", "minsnap"]
    cases, jobs = [], []
    for ti, tr in enumerate(trajs):
        for wi, w in enumerate(WINDS):
            name = tr + {"none": "", "const3": "+wind3", "dryden": "+dryden"}[w]
            cases.append((name, tr, w))
            ctrls = ["se3", "ref"]
            if (w == "none" and not a.quick) or a.full:
                ctrls.append("direct")
            if a.ablation:
                ctrls.extend(ABLATION)
            for c in ctrls:
                jobs.append({"case": name, "traj": tr, "wind": w, "ctrl": c, "duration": a.duration,
                             "seed": a.seed + 100 * ti + 10 * wi, "integrator": a.integrator,
                             "start": a.start})
    if a.only_gusts:
        cases, jobs = [], []
    # strong turbulence (sigma 1, 2, 3 m/s horizontal, half vertical) on the fast trajectories
    for ti, tr in ((3, "circle_0.3"), (4, "lissajous")):
        for si, sg in enumerate(gusts.GUST_SIGMAS):
            if a.sigmas and sg not in a.sigmas:
                continue
            w = f"gust{sg:g}"
            name = f"{tr}+{w}"
            cases.append((name, tr, w))
            ours = [f"direct@{k}" for k in range(1, len(OURS_SWEEP)) if a.ours_sweep and ours_accepts(k)]
            for c in ["se3", "ref", "direct"] + [f"se3@{x:g}" for x in a.sweep if x != 1.0] + ours:
                jobs.append({"case": name, "traj": tr, "wind": w, "ctrl": c, "duration": a.duration,
                             "seed": a.seed + 100 * ti + 50 + si, "integrator": a.integrator,
                             "start": a.start})
    return cases, jobs


def plot_fastest(name: str, by: dict, path: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(12, 5))
    des = np.array(by[(name, "se3")]["trace"]["x_des"])
    ax[0].plot(des[:, 0], des[:, 1], "k--", lw=1.2, label="desired (rotorpy trajectory)")
    styles = {"se3": ("tab:red", "rotorpy SE3Control"), "ref": ("tab:blue", "ours b2+L1 (reference model)"),
              "direct": ("tab:green", "ours b2+L1 (raw trajectory)"),
              "legacy": ("tab:purple", "ours, previous default (gains for a 30 ms motor, no drag model)")}
    for c, (col, lab) in styles.items():
        r = by.get((name, c))
        if r is None:
            continue
        x = np.array(r["trace"]["x"])
        t = np.array(r["trace"]["t"])
        xd = np.array(r["trace"]["x_des"])
        ax[0].plot(x[:, 0], x[:, 1], color=col, lw=1.0, label=f"{lab}")
        ax[1].plot(t, np.linalg.norm(x - xd, axis=1), color=col, lw=1.0, label=f"{lab}: RMSE {r['rmse']:.3f} m")
    ax[0].set_xlabel("x (m, rotorpy world)"); ax[0].set_ylabel("y (m)"); ax[0].axis("equal"); ax[0].grid(True)
    ax[0].legend(fontsize=8, loc="best"); ax[0].set_title(f"{name}: path (top view)")
    ax[1].set_xlabel("t (s)"); ax[1].set_ylabel("|x - x_des| (m)"); ax[1].grid(True); ax[1].legend(fontsize=8)
    ax[1].set_title("position error against the raw trajectory")
    fig.suptitle("rotorpy 3.0.0 Multirotor (Hummingbird, aero on, 1 kHz, cmd_motor_speeds)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _ratio(x, se3):
    if x is None:
        return None
    return x / se3 if max(x, se3) >= Z_EPS else None


def _max(v):
    v = [x for x in v if x is not None]
    return round(max(v), 4) if v else None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="5 s per case instead of 10 s, no 'direct' runs")
    ap.add_argument("--start", choices=START_MODES, default="trim",
                    help="initial state of every case: in trim on the trajectory in the plant's aerodynamics and "
                         "the wind at t = 0 (default), or 'untrimmed' (thrust direction of a + g, zero body rates)")
    ap.add_argument("--duration", type=float, default=None, help="simulated seconds per case (default 10, quick 5)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--full", action="store_true", help="also fly the 'direct' variant in the wind cases")
    ap.add_argument("--ablation", action="store_true",
                    help="also fly the variants " + ", ".join(ABLATION) + " (gains / drag model switched separately)")
    ap.add_argument("--integrator", choices=("rk23", "rk45"), default="rk23",
                    help="solve_ivp method of Multirotor.step: rk23 with first_step = dt (default) or rotorpy's RK45")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--only-gusts", action="store_true", help="only the turbulence cases (ours, ours direct, the "
                    "SE3 gain sweep); the other keys are then null")
    ap.add_argument("--sigmas", type=float, nargs="+", default=None,
                    help=f"turbulence intensities flown (default all of {list(gusts.GUST_SIGMAS)})")
    ap.add_argument("--ours-sweep", action="store_true", help="also fly ours at the accepted settings of "
                    f"OURS_SWEEP {list(OURS_SWEEP[1:])} in the turbulence cases (its best is compared)")
    ap.add_argument("--sweep", type=float, nargs="+", default=list(SE3_SWEEP),
                    help=f"SE3 position-bandwidth scales flown in the turbulence cases (default {list(SE3_SWEEP)})")
    a = ap.parse_args(argv)
    if 1.0 not in a.sweep:
        a.sweep = [1.0] + list(a.sweep)
    if a.duration is None:
        a.duration = 5.0 if a.quick else 10.0
    wall0 = time.time()
    cases, jobs = make_jobs(a)
    qp = rotorpy_params()
    vp = vehicle_from_rotorpy(qp)
    print(f"rotorpy peer benchmark: {len(cases)} cases x {a.duration:g} s at {1 / DT:.0f} Hz, {len(jobs)} runs, "
          f"{a.jobs} worker(s), integrator {a.integrator}")
    print(f"our model from rotorpy's parameter set: m {vp.mass} kg, I {vp.inertia} (FRD), arm {vp.arm_length:.3f} m, "
          f"layout {vp.rotor_layout}, k_n {vp.k_n:.4f} N (omega_max {vp.omega_max:g} rad/s), k_m {vp.k_m:.5f} m, "
          f"tau {vp.tau_motor} s")
    if a.jobs > 1:
        import multiprocessing as mp
        with mp.get_context("fork").Pool(a.jobs) as pool:
            results = list(pool.imap_unordered(run, jobs))
    else:
        results = [run(j) for j in jobs]
    by = {(r["case"], r["ctrl"]): r for r in results}

    rows = []
    extra = [c for c in ABLATION if a.ablation]
    hdr = (f"{'case':<22}{'vmax':>6}{'SE3':>8}{'ours':>8}{'ratio':>7}{'SE3 max':>9}{'ours max':>9}"
           f"{'vs ref':>8}{'lag':>7}{'direct':>8}{'ratio':>7}")
    for c in extra:
        hdr += f"{c:>9}{'ratio':>7}"
    print("\nRMSE of |x - x_des| (m) against the raw rotorpy trajectory\n" + hdr)
    f = lambda v, p=4: "-" if v is None else f"{v:.{p}f}"  # noqa: E731
    rnd = lambda v, n=5: None if v is None else round(v, n)  # noqa: E731
    for name, tr, w in cases:
        se3, ours = by[(name, "se3")], by[(name, "ref")]
        d = by.get((name, "direct"))
        vmax = peak_speed(RotorpyTrajectory(rotorpy_trajectory(tr), a.duration), a.duration)
        ratio = _ratio(ours["rmse"], se3["rmse"])
        d_rmse = None if d is None else d["rmse"]
        ratio_d = _ratio(d_rmse, se3["rmse"])
        row = {"name": name, "ours_rmse_m": rnd(ours["rmse"]), "se3_rmse_m": rnd(se3["rmse"]), "ratio": rnd(ratio, 4),
               "wind": w, "v_max_m_s": round(vmax, 2), "ours_max_m": rnd(ours["max"]), "se3_max_m": rnd(se3["max"]),
               "ours_rmse_vs_ref_model_m": rnd(ours["rmse_vs_ref"]), "ref_lag_rmse_m": rnd(ours["ref_lag_rmse"]),
               "direct_rmse_m": rnd(d_rmse), "direct_ratio": rnd(ratio_d, 4), "ours_sat_steps": ours["sat_steps"]}
        line = (f"{name:<22}{vmax:>6.2f}{se3['rmse']:>8.4f}{ours['rmse']:>8.4f}{f(ratio, 3):>7}{se3['max']:>9.4f}"
                f"{ours['max']:>9.4f}{ours['rmse_vs_ref']:>8.4f}{ours['ref_lag_rmse']:>7.4f}{f(d_rmse):>8}{f(ratio_d, 3):>7}")
        for c in extra:
            x = by[(name, c)]["rmse"]
            row[f"{c}_rmse_m"] = rnd(x)
            row[f"{c}_ratio"] = rnd(_ratio(x, se3["rmse"]), 4)
            line += f"{x:>9.4f}{f(row[c + '_ratio'], 3):>7}"
        if w.startswith("gust"):
            # disturbance rejection, the peer at its best gain of the sweep (SE3_SWEEP), both given the raw
            # trajectory (ours 'direct': the reference model's lag does not depend on the wind and is measured
            # on the nominal cases; 'ref' against the same best is reported too)
            sweep = {x: by[(name, "se3" if x == 1.0 else f"se3@{x:g}")]["rmse"] for x in a.sweep}
            best = min(sweep, key=lambda x: sweep[x])
            row["se3_sweep_rmse_m"] = {f"{x:g}": (rnd(v) if math.isfinite(v) else None) for x, v in sweep.items()}
            row["se3_best_scale"] = best
            row["se3_best_rmse_m"] = rnd(sweep[best])
            row["ratio_se3_default"] = ratio_d
            row["ratio_ref_vs_best"] = rnd(_ratio(ours["rmse"], sweep[best]), 4)
            # ours at its best accepted setting of OURS_SWEEP (--ours-sweep; else its default only)
            mine = {0: d_rmse} | {k: by[(name, f"direct@{k}")]["rmse"] for k in range(1, len(OURS_SWEEP))
                                  if (name, f"direct@{k}") in by}
            kbest = min(mine, key=lambda k: mine[k])
            row["ours_sweep_rmse_m"] = {str(k): rnd(v) for k, v in mine.items()}
            row["ours_best_setting"] = OURS_SWEEP[kbest] or "default"
            row["ratio_default_vs_best"] = rnd(_ratio(d_rmse, sweep[best]), 4)
            row["ratio"] = rnd(_ratio(mine[kbest], sweep[best]), 4)
            line += (f"   SE3 best: scale {best:g} {sweep[best]:.4f}; direct / best {f(row['ratio'], 3)}, "
                     f"ref / best {f(row['ratio_ref_vs_best'], 3)}")
        rows.append(row)
        print(line)
    nominal = [r for r in rows if r["wind"] == "none"]
    windy = [r for r in rows if r["wind"] in ("const3", "dryden")]
    gusty = [r for r in rows if r["wind"].startswith("gust")]
    us = {c: [r["ctrl_us"] for r in results if r["ctrl"] == c] for c in ("se3", "ref", "direct") + ABLATION}
    med = {c: (round(statistics.median(v), 2) if v else None) for c, v in us.items()}
    fastest = max(nominal or rows, key=lambda r: r["v_max_m_s"])["name"]
    os.makedirs(OUT_DIR, exist_ok=True)
    png = os.path.join(OUT_DIR, "fastest.png")
    plot_fastest(fastest, by, png)
    nan_any = any(r.get("rotor_nan") for r in results)
    sat_steps = sum(r.get("sat_steps", 0) for r in results)
    g = ours_controller(qp).inner.gains
    out = {"cases": rows,
           "ratio_nominal_max": _max(r["ratio"] for r in nominal), "ratio_wind_max": _max(r["ratio"] for r in windy),
           "ours_us_per_step": med["ref"], "se3_us_per_step": med["se3"],
           "direct_ratio_nominal_max": _max(r["direct_ratio"] for r in nominal),
           "direct_ratio_wind_max": _max(r["direct_ratio"] for r in windy),
           "direct_us_per_step": med["direct"],
           "ours_gains": {"rate_omega_xy": g.K_omega[0], "pos_omega_xy": round(b2_bandwidth(g, 0), 4),
                          "pos_omega_z": round(b2_bandwidth(g, 2), 4)},
           "ours_drag_linear": [round(x, 5) for x in vp.drag_linear],
           "ratio_gust_max": _max(r["ratio"] for r in gusty),
           "ratio_gust_max_se3_default": _max(r["ratio_se3_default"] for r in gusty),
           "ratio_gust_max_ref": _max(r["ratio_ref_vs_best"] for r in gusty),
           "ratio_gust_max_ours_default": _max(r["ratio_default_vs_best"] for r in gusty),
           "ours_sweep": [x or "default" for x in (OURS_SWEEP if a.ours_sweep else OURS_SWEEP[:1])],
           "ratio_gust_strongest_max": _max(r["ratio"] for r in gusty
                                            if r["wind"] == f"gust{max(gusts.GUST_SIGMAS):g}"),
           "se3_sweep_scales": list(a.sweep),
           "gust_saturation_pct": round(max((100.0 * by[(r["name"], "ref")]["sat_steps"] / round(a.duration / DT)
                                             for r in gusty), default=0.0), 3)}
    for c in extra:
        out[f"{c}_ratio_nominal_max"] = _max(r[f"{c}_ratio"] for r in nominal)
        out[f"{c}_ratio_wind_max"] = _max(r[f"{c}_ratio"] for r in windy)
    out.update({"sim_rate_hz": round(1.0 / DT), "duration_s": a.duration, "start": a.start, "integrator": a.integrator,
                "error_reference": "raw rotorpy trajectory (same for both)", "ours_tracks": "reference model output",
                "fastest_case": fastest, "rotor_nan": nan_any, "quick": a.quick})
    print("\nratio = ours / SE3; ours = default stack tracking its reference-model output; 'vs ref' = ours against "
          "that output; 'lag' = reference model vs raw trajectory; 'direct' = ours fed the raw trajectory"
          + ("; ablation: " + ", ".join(f"{c} = {VARIANTS[c]}" for c in extra) if extra else ""))
    print(f"ours: gains {out['ours_gains']} (gains.auto_bandwidths, tau_m {vp.tau_motor} s), drag model "
          f"{out['ours_drag_linear']} N/(m/s)")
    print(f"ratio_nominal_max {out['ratio_nominal_max']} (target <= 0.5), ratio_wind_max {out['ratio_wind_max']} "
          f"(target <= 0.35); direct {out['direct_ratio_nominal_max']} / {out['direct_ratio_wind_max']}"
          + "".join(f"; {c} {out[c + '_ratio_nominal_max']} / {out[c + '_ratio_wind_max']}" for c in extra))
    print(f"turbulence (sigma 1-3 m/s, fast trajectories): ratio_gust_max {out['ratio_gust_max']} (ours on the raw "
          f"trajectory at its best accepted setting of {out['ours_sweep']} against SE3's best position-gain scale of "
          f"{list(a.sweep)} per case; ours' default alone {out['ratio_gust_max_ours_default']}; target <= 0.3; against its "
          f"default gains {out['ratio_gust_max_se3_default']}; ours with the reference model "
          f"{out['ratio_gust_max_ref']}), "
          f"ours at an allocation limit {out['gust_saturation_pct']} % of the steps (worst case, target < 2)")
    print(f"median controller time per step: ours {med['ref']} us (reference model + position + rate/L1/allocation), "
          f"direct {med['direct']} us, SE3Control.update {med['se3']} us")
    print(f"rotor NaN: {nan_any}; steps with allocation saturation (roll/pitch or thrust), all runs of ours: "
          f"{sat_steps}")
    print(f"plot: {os.path.relpath(png, _ROOT)} ({fastest}); wall {time.time() - wall0:.1f} s")
    with open(os.path.join(OUT_DIR, "results.json"), "w") as fh:
        json.dump(out, fh, indent=1)
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
