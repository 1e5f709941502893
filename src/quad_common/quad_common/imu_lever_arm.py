"""The accelerometer's lever arm: the terms a rigid body's rotation adds at a point off the centre of gravity,
and an online estimate of that point for an IMU mounted at an unknown offset.

Translational dynamics (thesis eq. 4.50) hold at the centre of gravity G. An accelerometer at ``l`` (body
FRD, m, from G) of a rigid body measures ``f_imu = f_G + omega_dot x l + omega x (omega x l)``
(:func:`lever_arm_force`). The designs with acceleration feedback (thesis §8.1.2.2) feed ``f`` back at the
jerk level through the inversion (6.20), and design b2's disturbance-rate feed-forward differentiates it once
more: the ``omega_dot x l`` term then turns an angular acceleration into a rate command, a feedback loop of
about ``K2 |l| / g`` around the attitude. With the IMU 2 cm below G the default b2 loop diverges on the
Hummingbird (docs/campaign.md, "What the stress campaign found"). A known offset is removed where the
samples enter (``quad_common.tf_tree.SensorMount``); a centre of gravity that moved (a battery, a payload) is
not known.

:class:`ImuLeverArm` estimates ``l`` in flight and removes its terms from every accelerometer sample the
design uses (``step`` returns the sample moved to G, ``correction`` what was removed; the designs take the
same terms off the observer's acceleration, which is of the same point). Estimate: the angular acceleration
is high-frequency and the forces at G a multirotor sees (thrust along body z, drag, gusts) are mostly not
correlated with it, so ``l`` is the least-squares fit of the band-passed specific force on the band-passed
angular acceleration, ``f_bp = [omega_dot_bp x] l + U_bp c``:

* ``U c``, the nuisances: the forces at G that do follow the manoeuvre, hence its angular accelerations, each as a
  given signal times an unknown factor per axis, fitted with ``l`` and eliminated from its normal equations (the
  designs give the body velocity on every axis, for the drag of eq. 4.50, and the motor-lag thrust model over
  the mass on z). Without them, on the simulator's truth-fed figure-eight without an offset, the fit settled at
  5-7 mm along z (drag, the body velocity following the pitch acceleration), and with the thrust alone taken
  out at 35-45 mm horizontally (the vertical drag); with both it stays within 3 mm;
* the same filter on both sides: a critically damped 2nd-order low pass at ``lpf_omega`` minus its
  first-order low pass at ``hp_tau``; the slow forces and the centripetal term (quadratic in the rates) stay
  out of the fit;
* the fit's samples are the means over every :data:`LEARN_PERIOD`: the mean specific force and the rate change
  over it (a box filter before the decimation); the correction uses the finite difference of successive
  bias-corrected rates, limited to :data:`WDOT_MAX`;
* the normal equations are summed per axis with exponential forgetting (``window``), each axis weighted by its
  own residual variance, the sample count reduced by the filter's correlation time (``~ pi / lpf_omega``);
  the estimate is the posterior mean with a Gaussian prior at ``initial`` of standard deviation ``prior_std``
  (ridge regression);
* a component is applied (``applied``) once its standard deviation is below ``std_use``, blended in linearly
  from twice that, and stays applied until its standard deviation exceeds :data:`USE_RELEASE` times
  ``std_use``; before, the configured one. So without angular accelerations (on the ground, a calm hover) the
  correction is the configured one;
* learning pauses while ``learn`` is False (ground contact: the ground's reaction through the landing gear does
  correlate with the rotation); each component is limited to +-``max``.

What is applied (``apply_axes``, default ``z_below``): the vertical component, and only where it puts the IMU
further below G than configured, and once it differs from the configured one by ``min_apply`` (4 mm) plus its
standard deviation (until it differs by less than half of ``min_apply``): a smaller offset leaves the loops stable and is the size of the estimate's
bias on a vehicle without one, so that such a vehicle flies exactly as with the estimate off. There the offset's terms, fed back, are a positive feedback around the attitude:
on the simulator's nominal Hummingbird with the estimate off, 1 cm of it diverges design b2's hover and
figure-eight (5 mm flies). Above G they are a negative feedback; removing them (with the true offset configured)
made flights with slow motors fail that flew with them (the stress campaign's runs 9 and 31, docs/campaign.md), as
did removing a horizontal offset's terms (run 31: 0.12 -> 1.0 m RMSE with the true offset configured; both fly
without the disturbance-rate feed-forward, which differentiates the corrected force). The horizontal components and
the vertical one above G are estimated and reported (status) all the same. With ``imu_offset_estimation`` false the
designs fly exactly as without this module (the configured ``imu_offset_initial``, zero by default, is applied).

Pure Python on floats, SI units, body FRD; no exception and no NaN for finite inputs (every division guarded,
non-finite samples counted in ``rejected`` and passed through uncorrected).
"""
from __future__ import annotations

import math

from .params import ParamSpec, validate

#: largest angular acceleration used (rad/s^2): the finite difference of two noisy rate samples can be large
WDOT_MAX = 200.0

IMU_LEVER_ARM_PARAMS = [
    ParamSpec("imu_offset_estimation", True, "estimate the accelerometer's position relative to the centre of "
              "gravity in flight and remove its rotational terms from the acceleration feedback "
              "(quad_common.imu_lever_arm; what of it is applied: imu_offset_apply_axes); false: the configured "
              "imu_offset_initial only"),
    ParamSpec("imu_offset_initial", [0.0, 0.0, 0.0], "accelerometer position relative to the centre of gravity "
              "the design assumes (m, body FRD; z positive below G), the estimate's prior mean"),
    ParamSpec("imu_offset_apply_axes", "z_below", "what of the estimate is applied (the rest stays configured): "
              "'z_below' the vertical component where it puts the IMU further below the centre of gravity than "
              "configured (there the offset's terms close a positive feedback around the attitude; above, a negative "
              "one that slow motors can need), 'z' the vertical component, 'xyz' all three",
              choices=("z_below", "z", "xyz")),
    ParamSpec("imu_offset_min_apply", 0.004, "a component of the estimate is applied once it differs from the "
              "configured one by at least this plus its standard deviation (m), and until it differs by less than "
              "half of this: smaller offsets "
              "leave the loops stable (5 mm on the simulated Hummingbird; 1 cm diverges b2) and are the size of the "
              "estimate's bias on a vehicle without an offset (up to 3 mm on the simulator)", 0.0, 0.1),
    ParamSpec("imu_offset_prior_std", 0.03, "standard deviation of that prior per axis (m): how far the data "
              "must carry the estimate", 1e-4, 1.0),
    ParamSpec("imu_offset_std_use", 0.003, "a component of the estimate is applied once its standard deviation is "
              "below this (m), blended in from twice this, and until it exceeds four times this; otherwise the "
              "configured one", 1e-4, 0.5),
    ParamSpec("imu_offset_max", 0.15, "limit on each component of the estimate (m)", 1e-3, 1.0),
    ParamSpec("imu_offset_window", 10.0, "forgetting time constant of the fit (s)", 0.5, 600.0),
    ParamSpec("imu_offset_lpf_omega", 30.0, "bandwidth of the fit's low pass (rad/s), on the specific force and "
              "the angular acceleration alike", 5.0, 300.0),
    ParamSpec("imu_offset_hp_tau", 0.5, "time constant of the fit's high pass (s): forces slower than it (drag, "
              "wind, thrust changes) stay out of the fit", 0.02, 10.0),
]

#: a component in use stops being used when its standard deviation exceeds this multiple of ``std_use``
USE_RELEASE = 4.0

_SOLVE_EVERY = 10          # fit samples between two solutions of the 3x3 normal equations

#: period of the fit's samples (s): its band (~lpf_omega) is far below their Nyquist rate, and one in two of a
#: 500 Hz position loop halves its cost; the correction itself runs on every sample
LEARN_PERIOD = 0.004


def lever_arm_force(wd, w, l) -> tuple:
    """``omega_dot x l + omega x (omega x l)`` (m/s^2, body): what a rigid body's rotation adds to the specific
    force at ``l`` from the point whose specific force is wanted."""
    l0, l1, l2 = l
    p, q, r = w
    a0, a1, a2 = wd
    o0 = q * l2 - r * l1
    o1 = r * l0 - p * l2
    o2 = p * l1 - q * l0
    return (a1 * l2 - a2 * l1 + q * o2 - r * o1,
            a2 * l0 - a0 * l2 + r * o0 - p * o2,
            a0 * l1 - a1 * l0 + p * o1 - q * o0)


def _clip(x: float, lim: float) -> float:
    return lim if x > lim else -lim if x < -lim else x


class ImuLeverArm:
    """Online estimate of the accelerometer's position ``l`` relative to the centre of gravity (module doc);
    :meth:`step` returns the sample moved to G with the current estimate."""

    def __init__(self, params: dict | None = None):
        p = self.params = validate(IMU_LEVER_ARM_PARAMS, params or {}, allow_unknown=True)
        init = [float(x) for x in p["imu_offset_initial"]]
        if len(init) != 3 or not all(math.isfinite(x) for x in init):
            raise ValueError(f"imu_offset_initial must be 3 finite numbers (m), got {p['imu_offset_initial']!r}")
        self.max = float(p["imu_offset_max"])
        self.std_use = float(p["imu_offset_std_use"])
        self.min_apply = float(p["imu_offset_min_apply"])
        self.initial = tuple(_clip(x, self.max) for x in init)
        self.learning = bool(p["imu_offset_estimation"])
        #: whether :meth:`step` can change a sample: estimating, or a configured offset other than zero
        self.active = self.learning or any(self.initial)
        self.prior_var = float(p["imu_offset_prior_std"]) ** 2
        self.window = float(p["imu_offset_window"])
        self.w_f = float(p["imu_offset_lpf_omega"])
        self.hp_tau = float(p["imu_offset_hp_tau"])
        #: the components the estimate replaces the configured offset in (the others stay configured)
        mode = p["imu_offset_apply_axes"]
        self.axes = (True, True, True) if mode == "xyz" else (False, False, True)
        self.one_sided = mode == "z_below"
        self.rejected = 0
        self.reset()

    def reset(self) -> None:
        """Forget the fit (the estimate returns to ``initial``)."""
        self.estimate = self.initial
        self.applied = self.initial
        self.correction = (0.0, 0.0, 0.0)
        self._in_use = [False, False, False]
        self._gate = [False, False, False]        # per component: the estimate differs enough to be applied
        self.std = (math.sqrt(self.prior_var),) * 3
        self.restart()
        self._A = [0.0] * 9                 # per axis: the 2x2 block of S_i^T S_i (jj, jk, kk), S = [a x]
        self._b = [0.0] * 6                 # per axis: S_i^T y_i (j, k)
        self._yy = [0.0, 0.0, 0.0]          # per axis: sum of y_i^2
        self._U = [0.0] * 27                # per axis: sums of u u^T (3), u S_i (2x2) and u y_i (2)
        self._n = 0.0                       # forgotten sample count
        self._k = 0

    def restart(self) -> None:
        """A gap in the samples (arming, an in-air restart): the rate difference and the fit's filters start
        again at the next samples; the fit and the estimate are kept."""
        self._w_prev = None
        self._t_prev = None
        self._wd = (0.0, 0.0, 0.0)
        self._z = None                      # filter state: 2 cascaded low passes and the slow one, 6 channels
        self._t_learn = None
        self._w_learn = (0.0, 0.0, 0.0)
        self._fsum = [0.0] * 10             # since the last fit sample: sum of the specific force, count, sum of u
        self._dt = 0.0
        self._gains = (0.0, 0.0, 1.0)

    def step(self, f, w, t: float, learn: bool = True, u=None) -> tuple:
        """One accelerometer sample ``f`` (m/s^2, body) with the body rates ``w`` (rad/s, bias-corrected) at
        ``t`` (s): returns the specific force at the centre of gravity (a tuple of floats); :attr:`correction`
        is what was removed (zeros for a refused sample, which is returned as it is, or zeros if not finite).
        ``u``: six signals, ``u[i]`` and ``u[3 + i]`` two that the force at G on body axis ``i`` follows with
        unknown factors (the designs give the body velocity on each axis, for the drag, and on z also the
        motor-lag thrust over the mass); their band-passed part is taken out of that axis's fit (module doc).
        None: zeros; a non-finite or malformed entry: no nuisance over that fit sample's period."""
        try:
            f0, f1, f2 = float(f[0]), float(f[1]), float(f[2])
            p, q, r = float(w[0]), float(w[1]), float(w[2])
            t = float(t)
        except (TypeError, ValueError, IndexError):
            f0 = f1 = f2 = p = q = r = t = math.nan
        isfinite = math.isfinite
        if not (isfinite(f0) and isfinite(f1) and isfinite(f2) and isfinite(t)
                and -1e3 < p < 1e3 and -1e3 < q < 1e3 and -1e3 < r < 1e3):
            self.rejected += 1
            self.correction = (0.0, 0.0, 0.0)
            return (f0, f1, f2) if isfinite(f0) and isfinite(f1) and isfinite(f2) else (0.0, 0.0, 0.0)
        dt = t - self._t_prev if self._t_prev is not None else 0.0
        if self._w_prev is not None and 1e-5 < dt < 0.1:
            wp = self._w_prev
            self._wd = (_clip((p - wp[0]) / dt, WDOT_MAX), _clip((q - wp[1]) / dt, WDOT_MAX),
                        _clip((r - wp[2]) / dt, WDOT_MAX))
            if self.learning and learn:
                # the fit's samples: the mean specific force and the rate change over each LEARN_PERIOD (a box
                # filter before the decimation, so that the noise above the fit's rate does not fold into its band)
                tl = self._t_learn
                sm = self._fsum
                if tl is None or not 0.0 < t - tl < 0.1:
                    self._t_learn, self._w_learn = t, (p, q, r)
                    for i in range(10):
                        sm[i] = 0.0
                else:
                    sm[0] += f0; sm[1] += f1; sm[2] += f2; sm[3] += 1.0
                    if u is not None:
                        # summed as given; the period's means are checked once, where the fit takes them
                        try:
                            sm[4] += u[0]; sm[5] += u[1]; sm[6] += u[2]; sm[7] += u[3]; sm[8] += u[4]; sm[9] += u[5]
                        except (TypeError, ValueError, IndexError):
                            sm[4] = math.nan
                    h = t - tl
                    if h >= LEARN_PERIOD - 1e-9:
                        wl = self._w_learn
                        nn = sm[3]
                        um = [float(x) / nn for x in sm[4:10]]
                        if not all(-1e4 < x < 1e4 for x in um):        # non-finite or absurd: no nuisance
                            um = [0.0] * 6
                        self._learn(sm[0] / nn, sm[1] / nn, sm[2] / nn,
                                    (_clip((p - wl[0]) / h, WDOT_MAX), _clip((q - wl[1]) / h, WDOT_MAX),
                                     _clip((r - wl[2]) / h, WDOT_MAX)), h, um)
                        self._t_learn, self._w_learn = t, (p, q, r)
                        for i in range(10):
                            sm[i] = 0.0
            else:
                self._t_learn = None
        self._w_prev = (p, q, r)
        self._t_prev = t
        c0, c1, c2 = self.correction = lever_arm_force(self._wd, (p, q, r), self.applied)
        return (f0 - c0, f1 - c1, f2 - c2)

    # ---- the fit ---------------------------------------------------------------------------------------
    def _learn(self, f0: float, f1: float, f2: float, wd, dt: float, u=(0.0,) * 6) -> None:
        a0, a1, a2 = wd
        z = self._z
        if z is None:
            self._z = [f0, f1, f2, a0, a1, a2, *u] * 3   # two cascaded low passes and the slow one, 12 channels
            return
        if dt != self._dt:                 # the gains for this dt (the rate is steady: computed once)
            self._dt = dt
            self._gains = (1.0 - math.exp(-self.w_f * dt), 1.0 - math.exp(-dt / self.hp_tau),
                           math.exp(-dt / self.window))
        k, ks, lam = self._gains
        bp = []
        for i, x in enumerate((f0, f1, f2, a0, a1, a2, *u)):
            y1 = z[i] + k * (x - z[i])
            y2 = z[12 + i] + k * (y1 - z[12 + i])
            ys = z[24 + i] + ks * (y2 - z[24 + i])
            z[i] = y1; z[12 + i] = y2; z[24 + i] = ys
            bp.append(y2 - ys)
        y0, y1, y2, a0, a1, a2 = bp[:6]
        # rows of S = [a x]: (0, -a2, a1), (a2, 0, -a0), (-a1, a0, 0); per axis i the sums of S_i^T S_i (its
        # 2x2 block), S_i^T y_i and y_i^2, so that each axis gets its own residual variance as weight
        A = self._A
        A[0] = lam * A[0] + a2 * a2; A[1] = lam * A[1] - a2 * a1; A[2] = lam * A[2] + a1 * a1    # x: l1, l2
        A[3] = lam * A[3] + a2 * a2; A[4] = lam * A[4] - a2 * a0; A[5] = lam * A[5] + a0 * a0    # y: l0, l2
        A[6] = lam * A[6] + a1 * a1; A[7] = lam * A[7] - a1 * a0; A[8] = lam * A[8] + a0 * a0    # z: l0, l1
        b = self._b
        b[0] = lam * b[0] - a2 * y0; b[1] = lam * b[1] + a1 * y0        # x: l1, l2
        b[2] = lam * b[2] + a2 * y1; b[3] = lam * b[3] - a0 * y1        # y: l0, l2
        b[4] = lam * b[4] - a1 * y2; b[5] = lam * b[5] + a0 * y2        # z: l0, l1
        yy = self._yy
        yy[0] = lam * yy[0] + y0 * y0; yy[1] = lam * yy[1] + y1 * y1; yy[2] = lam * yy[2] + y2 * y2
        # the two nuisances (p, q) of each axis: sums of p p, p q, q q; p S_ij, p S_ik, q S_ij, q S_ik; p y_i, q y_i
        U = self._U
        for i, sj, sk, yi in ((0, -a2, a1, y0), (1, a2, -a0, y1), (2, -a1, a0, y2)):
            up, uq = bp[6 + i], bp[9 + i]
            o = 9 * i
            for m, val in enumerate((up * up, up * uq, uq * uq, up * sj, up * sk, uq * sj, uq * sk, up * yi, uq * yi)):
                U[o + m] = lam * U[o + m] + val
        self._n = lam * self._n + 1.0
        self._k += 1
        if self._k >= _SOLVE_EVERY:
            self._k = 0
            self._solve()

    # the unknowns each axis's row of S involves: x -> (l1, l2), y -> (l0, l2), z -> (l0, l1)
    _PAIRS = ((1, 2), (0, 2), (0, 1))

    def _solve(self) -> None:
        """Posterior mean and standard deviation of ``l``: least squares with each axis weighted by its own
        residual variance, ridge toward ``initial``."""
        n = self._n
        if not n > 10.0:
            return
        A, b, yy, l0 = self._A, self._b, self._yy, self.initial
        e = self.estimate
        # samples filtered at w_f are correlated over ~pi / w_f: fewer independent ones than n
        corr = max(1.0, math.pi / (self.w_f * max(self._dt, 1e-6)))
        M = [[0.0] * 3 for _ in range(3)]
        r = [0.0, 0.0, 0.0]
        U = self._U
        for i, (j, k) in enumerate(self._PAIRS):
            ajj, ajk, akk = A[3 * i], A[3 * i + 1], A[3 * i + 2]
            bj, bk = b[2 * i], b[2 * i + 1]
            yyi = yy[i]
            # the axis's two nuisance factors eliminated (their least-squares values for any l): the sums
            # projected onto the complement of the nuisances, with G^-1 of their 2x2 Gram matrix under a small
            # ridge (a nuisance that is zero drops out: its sums are zero too)
            gpp, gpq, gqq, pj, pk, qj, qk, py, qy = U[9 * i:9 * i + 9]
            gpp = gpp * (1.0 + 1e-9) + 1e-12
            gqq = gqq * (1.0 + 1e-9) + 1e-12
            dg = gpp * gqq - gpq * gpq
            if dg > 0.0 and math.isfinite(dg):
                i00, i01, i11 = gqq / dg, -gpq / dg, gpp / dg
                # M = [[pj, pk], [qj, qk]]: A -= M^T G^-1 M, b -= M^T G^-1 (py, qy), yy -= (py, qy) G^-1 (py, qy)
                hj0, hj1 = i00 * pj + i01 * qj, i01 * pj + i11 * qj          # G^-1 M[:, j]
                hk0, hk1 = i00 * pk + i01 * qk, i01 * pk + i11 * qk          # G^-1 M[:, k]
                ajj -= pj * hj0 + qj * hj1
                ajk -= pk * hj0 + qk * hj1
                akk -= pk * hk0 + qk * hk1
                bj -= py * hj0 + qy * hj1
                bk -= py * hk0 + qy * hk1
                yyi -= py * (i00 * py + i01 * qy) + qy * (i01 * py + i11 * qy)
            # residual of this axis with the current estimate: yy - 2 l.b + l.A.l
            J = yyi - 2.0 * (e[j] * bj + e[k] * bk) + ajj * e[j] * e[j] + 2.0 * ajk * e[j] * e[k] + akk * e[k] * e[k]
            s2 = max(J / n, 1e-9 * yy[i] / n, 1e-12)       # per sample
            wgt = 1.0 / (s2 * corr)
            M[j][j] += wgt * ajj; M[j][k] += wgt * ajk; M[k][j] += wgt * ajk; M[k][k] += wgt * akk
            r[j] += wgt * bj; r[k] += wgt * bk
        pw = 1.0 / self.prior_var
        for i in range(3):
            M[i][i] += pw
            r[i] += pw * l0[i]
        (m00, m01, m02), (_, m11, m12), (_, _, m22) = M
        # inverse of the symmetric positive definite 3x3 by its adjugate (det >= pw^3 > 0)
        c00 = m11 * m22 - m12 * m12
        c01 = m02 * m12 - m01 * m22
        c02 = m01 * m12 - m02 * m11
        c11 = m00 * m22 - m02 * m02
        c12 = m01 * m02 - m00 * m12
        c22 = m00 * m11 - m01 * m01
        det = m00 * c00 + m01 * c01 + m02 * c02
        if not (det > 0.0 and math.isfinite(det)):
            return
        inv = 1.0 / det
        r0, r1, r2 = r
        est = ((c00 * r0 + c01 * r1 + c02 * r2) * inv,
               (c01 * r0 + c11 * r1 + c12 * r2) * inv,
               (c02 * r0 + c12 * r1 + c22 * r2) * inv)
        if not all(math.isfinite(x) for x in est):
            return
        mx = self.max
        self.estimate = tuple(_clip(x, mx) for x in est)
        self.std = tuple(math.sqrt(max(c * inv, 0.0)) for c in (c00, c11, c22))
        # applied: the configured offset, blended into the estimate as its std falls from 2 std_use to std_use;
        # a component in use stays in use until its std exceeds USE_RELEASE std_use (an aggressive manoeuvre
        # widens the fit's residual for a while; falling back to the prior then would bring back the loop
        # the offset closes)
        su = self.std_use
        use = self._in_use
        app = []
        for i in range(3):
            sd = self.std[i]
            if not self.axes[i]:
                app.append(l0[i])
                continue
            if sd < su:
                use[i] = True
            elif sd > USE_RELEASE * su:
                use[i] = False
            w = 1.0 if use[i] else min(1.0, max(0.0, 2.0 - sd / su))
            d = self.estimate[i] - l0[i]
            if self.one_sided:
                d = max(d, 0.0)
            gate = self._gate
            ad = abs(d)
            gate[i] = ad >= 0.5 * self.min_apply if gate[i] else (w > 0.0 and ad - sd >= self.min_apply)
            app.append(l0[i] + w * d if gate[i] else l0[i])
        self.applied = tuple(app)

    def status(self) -> dict:
        return {"imu_offset_m": list(self.applied), "imu_offset_estimate_m": list(self.estimate),
                "imu_offset_std_m": list(self.std),
                "imu_offset_learning": self.learning, "imu_offset_rejected": self.rejected}


__all__ = ["ImuLeverArm", "IMU_LEVER_ARM_PARAMS", "lever_arm_force", "WDOT_MAX"]
