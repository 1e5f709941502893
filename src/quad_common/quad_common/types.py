"""Data exchanged between the pure cores (world NED, body FRD, SI units).

These are the in-process equivalents of the ROS messages: the nodes convert
messages <-> these objects at their boundary (through ``quad_common.frames``).
Arrays are numpy float arrays owned by the object; cores may update them in place.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def _v3():
    return np.zeros(3)


@dataclass
class NavState:
    """Estimated (or true) vehicle state fed to the position controllers."""
    r: np.ndarray = field(default_factory=_v3)          # position of the reference point, W (m)
    v: np.ndarray = field(default_factory=_v3)          # velocity, W (m/s)
    q: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))  # q_WB
    omega: np.ndarray = field(default_factory=_v3)      # body rates p, q, r, B (rad/s)
    f_b: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -9.81]))  # specific force, B (m/s^2)
    t: float = 0.0                                      # time of validity (s)
    # the accelerometer's specific force (B, m/s^2) when ``f_b`` is an estimator's filtered one (the position
    # loop's ``specific_force_source = observer``: vision corrections enter it); None: ``f_b`` is the accelerometer's
    f_imu: np.ndarray | None = None


@dataclass
class RefState:
    """Output of the 4th-order reference model (thesis §6.3): r, v, a, jerk, snap in W, plus heading."""
    r: np.ndarray = field(default_factory=_v3)
    v: np.ndarray = field(default_factory=_v3)
    a: np.ndarray = field(default_factory=_v3)
    j: np.ndarray = field(default_factory=_v3)
    s: np.ndarray = field(default_factory=_v3)
    yaw: float = 0.0        # azimuth Psi (rad, NED)
    yaw_rate: float = 0.0   # rad/s
    yaw_acc: float = 0.0    # rad/s^2
    t: float = 0.0


# inner-loop command modes (match quad_interfaces/msg/InnerLoopCommand)
MODE_RATES = 0        # body rates p, q, r + thrust (+ thrust rate): design b2 (RD3 + RD1)
MODE_GRAVITY = 1      # gravity-vector components g_xy (body) + thrust + yaw rate: designs b1/g1 with ch. 5 attitude
MODE_ATTITUDE = 2     # attitude quaternion + thrust: Euler b1 / pilot attitude mode
MODE_ANG_ACCEL = 3    # angular acceleration + thrust: designs a, g1, g2, h (moments computed in the rate node)


@dataclass
class InnerCommand:
    """Command from the position loop to the rate loop (thesis Fig. 6.3 / 6.5 interfaces)."""
    mode: int = MODE_RATES
    rates: np.ndarray = field(default_factory=_v3)        # omega_d, B (rad/s)
    rates_dot: np.ndarray = field(default_factory=_v3)    # feed-forward omega_dot_d, B (rad/s^2)
    thrust: float = 0.0                                   # total thrust T_d (N)
    thrust_rate: float = 0.0                              # T_dot_d (N/s)
    g_xy: np.ndarray = field(default_factory=lambda: np.zeros(2))   # g_x, g_y desired (m/s^2), with derivatives below
    g_xy_dot: np.ndarray = field(default_factory=lambda: np.zeros(2))
    g_xy_ddot: np.ndarray = field(default_factory=lambda: np.zeros(2))
    q: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))  # q_WB desired
    ang_accel: np.ndarray = field(default_factory=_v3)    # omega_dot_d, B (rad/s^2)
    yaw_rate: float = 0.0                                 # r_d for the gravity/attitude modes (rad/s)
    t: float = 0.0


@dataclass
class AllocationResult:
    """Output of control allocation (thesis §5.1)."""
    n: np.ndarray = field(default_factory=lambda: np.zeros(4))      # normalised rotor speeds in [0, 1]
    forces: np.ndarray = field(default_factory=lambda: np.zeros(4))  # rotor forces (N)
    achieved: np.ndarray = field(default_factory=lambda: np.zeros(4))  # achieved [L, M, N, T]
    sat_roll_pitch: bool = False
    sat_thrust: bool = False
    sat_yaw: bool = False


# ---------------------------------------------------------------------------- sensor records
# What a simulator or a driver delivers to the flight core (quad_sim.simulator.Simulator.measurements,
# the node boundary, adapters): vectors as numpy arrays, body FRD, world NED, SI units.
@dataclass(slots=True)
class ImuSample:
    t: float
    gyro: np.ndarray    # rad/s, FRD
    accel: np.ndarray   # specific force, m/s^2, FRD


@dataclass(slots=True)
class VisionSample:
    t_capture: float
    t_delivery: float
    r: np.ndarray       # NED position of the reference point (m)
    yaw: float          # azimuth Psi (rad)


@dataclass(slots=True)
class GpsSample:
    t_capture: float
    t_delivery: float
    lat_deg: float
    lon_deg: float
    alt_m: float
    v_ned: np.ndarray   # m/s
    h_acc_m: float      # reported 1-sigma horizontal (2-D RMS) accuracy
    v_acc_m: float      # reported 1-sigma vertical accuracy


@dataclass(slots=True)
class BaroSample:
    t: float
    pressure_pa: float


@dataclass(slots=True)
class MagSample:
    t: float
    field_b: np.ndarray  # tesla, FRD
