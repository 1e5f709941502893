"""The one frame-conversion module: thesis NED/FRD cores <-> REP-103 ENU/FLU topics.

Cores use world W = NED (x north, y east, z down) and body B = FRD. ROS topics use
``map``/``odom`` = ENU and ``base_link`` = FLU (REP-103/REP-105). Every node converts
at its boundary with these functions and nowhere else.

* world vectors:  ENU = (y, x, -z)_NED   (self-inverse permutation T_W)
* body vectors:   FLU = (x, -y, -z)_FRD  (self-inverse, T_B = diag(1, -1, -1))
* attitude:       q_ENU_FLU = q_ENU_NED ⊗ q_NED_FRD ⊗ q_FRD_FLU
* covariances:    P' = T P T^T with the matching block-diagonal T.
"""
from __future__ import annotations

import math

import numpy as np

from .rotations import components

_S = math.sqrt(0.5)
#: rotation NED -> ENU as a quaternion (q_ENU_NED), and FLU -> FRD (q_FRD_FLU)
Q_ENU_NED = np.array((0.0, _S, _S, 0.0))
Q_FRD_FLU = np.array((0.0, 1.0, 0.0, 0.0))
T_WORLD = np.array(((0.0, 1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, -1.0)))
T_BODY = np.diag((1.0, -1.0, -1.0))


def ned_to_enu_xyz(v) -> tuple:
    """World vector NED -> ENU as three numbers (what a message writer needs; no array built)."""
    x, y, z = components(v)
    return y, x, -z


def ned_to_enu(v):
    """World vector NED -> ENU."""
    return np.array(ned_to_enu_xyz(v), dtype=float)


enu_to_ned = ned_to_enu  # the permutation is its own inverse
enu_to_ned_xyz = ned_to_enu_xyz


def frd_to_flu_xyz(v) -> tuple:
    """Body vector FRD -> FLU as three numbers."""
    x, y, z = components(v)
    return x, -y, -z


def frd_to_flu(v):
    """Body vector FRD -> FLU."""
    return np.array(frd_to_flu_xyz(v), dtype=float)


flu_to_frd = frd_to_flu
flu_to_frd_xyz = frd_to_flu_xyz


def quat_ned_frd_to_enu_flu_wxyz(q) -> tuple:
    """Attitude q_NED_FRD (scalar first) -> q_ENU_FLU (scalar first) as four numbers: Q_ENU_NED ⊗ q ⊗
    Q_FRD_FLU written out (the two constant products reduce to sums of components times sqrt(1/2); 4x
    faster than two ``quat_mul``, checked against them in the tests)."""
    w, x, y, z = components(q)
    return -_S * (w + z), -_S * (x + y), _S * (y - x), _S * (z - w)


def quat_ned_frd_to_enu_flu(q):
    """Attitude q_NED_FRD (scalar first) -> q_ENU_FLU (scalar first)."""
    return np.array(quat_ned_frd_to_enu_flu_wxyz(q))


def quat_enu_flu_to_ned_frd_wxyz(q) -> tuple:
    """Attitude q_ENU_FLU (scalar first) -> q_NED_FRD (scalar first) as four numbers, with a non-negative
    scalar part. q_NED_ENU = conj(Q_ENU_NED) = Q_ENU_NED up to sign (180 deg rotation), the same for
    Q_FRD_FLU, so this is the product above up to sign."""
    w, x, y, z = components(q)
    s = -_S if w + z <= 0.0 else _S
    return s * (w + z), s * (x + y), -s * (y - x), -s * (z - w)


def quat_enu_flu_to_ned_frd(q):
    """Attitude q_ENU_FLU (scalar first) -> q_NED_FRD (scalar first), with a non-negative scalar part."""
    return np.array(quat_enu_flu_to_ned_frd_wxyz(q))


def yaw_ned_to_enu(psi):
    """Heading about NED z (from north, clockwise) -> yaw about ENU z (from east, counter-clockwise)."""
    return math.atan2(math.cos(psi), math.sin(psi))


yaw_enu_to_ned = yaw_ned_to_enu  # pi/2 - psi is self-inverse


#: T_BODY P T_BODY^T of a diagonal sign matrix is P times the signs' outer product (one operation)
_COV_SIGNS_BODY = np.outer(np.diag(T_BODY), np.diag(T_BODY))


def cov3_world(p):
    """Convert a 3x3 world-frame covariance NED <-> ENU: T_WORLD P T_WORLD^T (swap x/y, z's sign)."""
    p = np.asarray(p, dtype=float).reshape(3, 3)
    return T_WORLD @ p @ T_WORLD.T


def cov3_body(p):
    """Convert a 3x3 body-frame covariance FRD <-> FLU: T_BODY P T_BODY^T."""
    return np.asarray(p, dtype=float).reshape(3, 3) * _COV_SIGNS_BODY


def xyzw(q):
    """Scalar-first [w, x, y, z] -> ROS message order (x, y, z, w)."""
    return (float(q[1]), float(q[2]), float(q[3]), float(q[0]))


def wxyz(x, y, z, w):
    """ROS message order (x, y, z, w) -> scalar-first numpy [w, x, y, z]."""
    return np.array((w, x, y, z), dtype=float)
