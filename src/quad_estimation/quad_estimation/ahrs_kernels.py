"""Compiled kernel of the AHRS error-covariance propagation (:class:`quad_estimation.ahrs_eskf`), on a flat
float array.

``propagate_cov`` is the same arithmetic, in the same order, as ``AhrsEskf._propagate_cov``'s Python path:
the discrete propagation of the attitude / gyro-bias error covariance over the accumulated interval T
(thesis §5.2, the error dynamics of the quaternion integration eq. 4.5 driven by the gyro bias),
Phi = [[I, S], [0, I]] with S = -M_WB T:

    A' = A + S C^T + C S^T + S B S^T + q_a I,   C' = C + S B,   B' = B + q_b I

Compiled with numba when :mod:`quad_common.kernels` is enabled; the estimator keeps its Python path
otherwise and the two agree to rounding (``tests/test_estimator_kernels.py``).
"""
from __future__ import annotations

import numpy as np

from quad_common.kernels import njit


@njit
def propagate_cov(P, m, T, qa, qb, n):
    """In place on ``P`` (n x n row major, n = 3 or 6): the propagation above; ``m``: M_WB (9, row major)
    of the current attitude; ``qa`` / ``qb``: attitude / bias process noise of the interval."""
    if n == 6:
        S = np.empty(9)
        for i in range(9):
            S[i] = -m[i] * T
        A = np.empty(9)
        Cm = np.empty(9)
        B = np.empty(9)
        for i in range(3):
            for j in range(3):
                A[i * 3 + j] = P[i * 6 + j]
                Cm[i * 3 + j] = P[i * 6 + 3 + j]
                B[i * 3 + j] = P[(3 + i) * 6 + 3 + j]
        SB = np.empty(9)
        for i in range(3):
            for j in range(3):
                SB[i * 3 + j] = S[i * 3] * B[j] + S[i * 3 + 1] * B[3 + j] + S[i * 3 + 2] * B[6 + j]
        for i in range(3):
            si0 = S[i * 3]; si1 = S[i * 3 + 1]; si2 = S[i * 3 + 2]
            for j in range(3):
                cij = Cm[i * 3 + j] + SB[i * 3 + j]
                P[i * 6 + 3 + j] = cij
                P[(3 + j) * 6 + i] = cij
                if j < i:
                    continue
                sj0 = S[j * 3]; sj1 = S[j * 3 + 1]; sj2 = S[j * 3 + 2]
                v = (A[i * 3 + j] + (si0 * Cm[j * 3] + si1 * Cm[j * 3 + 1] + si2 * Cm[j * 3 + 2])
                     + (Cm[i * 3] * sj0 + Cm[i * 3 + 1] * sj1 + Cm[i * 3 + 2] * sj2)
                     + (SB[i * 3] * sj0 + SB[i * 3 + 1] * sj1 + SB[i * 3 + 2] * sj2))
                P[i * 6 + j] = v
                P[j * 6 + i] = v
        for i in range(3, 6):
            P[i * 6 + i] += qb
    for i in range(3):
        P[i * n + i] += qa


__all__ = ["propagate_cov"]
