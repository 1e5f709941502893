"""quad_common.imu_lever_arm: the rotational terms at an offset accelerometer, and their online estimate."""
from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from quad_common.imu_lever_arm import IMU_LEVER_ARM_PARAMS, WDOT_MAX, ImuLeverArm, lever_arm_force
from quad_common.rotations import G0


def test_lever_arm_force_is_the_rigid_body_acceleration_difference():
    rng = np.random.default_rng(3)
    for _ in range(20):
        wd, w, l = rng.normal(size=3) * 10, rng.normal(size=3) * 3, rng.normal(size=3) * 0.1
        want = np.cross(wd, l) + np.cross(w, np.cross(w, l))
        assert np.allclose(lever_arm_force(wd, w, l), want, atol=1e-12)


def _flight(l_true, seconds=12.0, dt=0.001, seed=1, slow_force=True, rotate=True):
    """Samples (t, f_imu, w, f_G) of a rigid body turning with a few sinusoids of 1-6 Hz (what attitude control
    activity and turbulence give), its specific force at G along body z plus a slow horizontal drift (wind,
    drag), white accelerometer and gyro noise."""
    rng = np.random.default_rng(seed)
    n = int(seconds / dt)
    t = np.arange(1, n + 1) * dt
    amp = rng.uniform(0.05, 0.2, size=(3, 3)) if rotate else np.zeros((3, 3))
    freq = rng.uniform(1.0, 6.0, size=(3, 3)) * 2 * math.pi
    ph = rng.uniform(0, 2 * math.pi, size=(3, 3))
    w = np.stack([(amp[i][:, None] * np.sin(freq[i][:, None] * t + ph[i][:, None])).sum(0) for i in range(3)], 1)
    wd = np.stack([(amp[i][:, None] * freq[i][:, None] * np.cos(freq[i][:, None] * t + ph[i][:, None])).sum(0)
                   for i in range(3)], 1)
    f_g = np.zeros((n, 3))
    f_g[:, 2] = -G0 + (0.3 * np.sin(0.5 * t) if slow_force else 0.0)
    if slow_force:
        f_g[:, 0] = 0.4 * np.sin(0.3 * t)
        f_g[:, 1] = -0.2 + 0.1 * t / seconds
    lever = np.cross(wd, l_true) + np.cross(w, np.cross(w, l_true))
    f_imu = f_g + lever + rng.normal(size=(n, 3)) * 0.05
    w_meas = w + rng.normal(size=(n, 3)) * 0.002
    return t, f_imu, w_meas, f_g


def test_the_estimate_finds_the_offset_and_the_correction_removes_its_terms():
    l_true = np.array([0.01, -0.015, 0.03])
    est = ImuLeverArm({"imu_offset_estimation": True, "imu_offset_apply_axes": "xyz"})
    vertical = ImuLeverArm({"imu_offset_estimation": True, "imu_offset_apply_axes": "z"})
    t, f, w, f_g = _flight(l_true)
    out = np.array([est.step(f[k], w[k], t[k]) for k in range(t.size)])
    for k in range(t.size):
        vertical.step(f[k], w[k], t[k])
    assert np.all(np.abs(np.array(est.estimate) - l_true) < 0.002), est.estimate
    assert est.applied == est.estimate
    assert vertical.estimate == est.estimate and vertical.applied == (0.0, 0.0, est.estimate[2])
    # the default applies the vertical component where the IMU is below G (l_z > 0) only: above, the offset's
    # terms are a negative feedback around the attitude and stay
    for lz in (0.03, -0.03):
        one = ImuLeverArm({"imu_offset_estimation": True})
        t, f, w, _ = _flight(np.array([0.01, 0.0, lz]))
        for k in range(t.size):
            one.step(f[k], w[k], t[k])
        assert abs(one.estimate[2] - lz) < 0.002 and abs(one.estimate[0] - 0.01) < 0.002, one.estimate
        assert one.applied == (0.0, 0.0, one.estimate[2] if lz > 0 else 0.0), one.applied
    assert all(s < 0.002 for s in est.std)
    # the corrected samples are the specific force at G: over the last seconds, averaged over 20 ms as the
    # designs' low pass does (the rate difference is noisy per sample), a fifth of the raw error is left
    last = slice(t.size - 3000, None)

    def err(x):
        e = x[last] - f_g[last]
        k = np.ones(20) / 20
        return np.sqrt(np.mean([np.convolve(e[:, i], k, mode="valid") ** 2 for i in range(3)]))
    assert err(out) < 0.2 * err(f), (err(out), err(f))


def test_forces_at_g_that_follow_a_given_signal_do_not_bias_the_estimate():
    # drag-like forces at G that move with the angular acceleration (a manoeuvre's velocity follows its angular
    # accelerations): the plain fit takes them for an offset; given the signals they follow (the body
    # velocity), with unknown factors, the fit takes them out
    l_true = np.array([0.0, 0.0, 0.01])
    t, f, w, _ = _flight(l_true, slow_force=False)
    dt = t[1] - t[0]
    wd = np.gradient(w, dt, axis=0)
    k = np.ones(31) / 31
    vx = np.convolve(wd[:, 1], k, mode="same") * 0.2 + 0.05 * np.sin(2.0 * t)      # what the drag follows
    vz = np.convolve(wd[:, 0], k, mode="same") * 0.1
    f = f.copy()
    f[:, 0] += -0.8 * vx            # drag, 0.8 1/s
    f[:, 2] += -0.5 * vz
    plain = ImuLeverArm({"imu_offset_estimation": True})
    given = ImuLeverArm({"imu_offset_estimation": True})
    for j in range(t.size):
        plain.step(f[j], w[j], t[j])
        given.step(f[j], w[j], t[j], u=(vx[j], 0.0, vz[j], 0.0, 0.0, 0.0))
    assert np.max(np.abs(np.array(plain.estimate) - l_true)) > 0.01, plain.estimate    # the plain fit is biased ...
    assert np.all(np.abs(np.array(given.estimate) - l_true) < 0.002), given.estimate     # ... this one is not
    assert all(s < 0.003 for s in given.std)
    # a zero or refused nuisance leaves the fit as without one
    zero = ImuLeverArm({"imu_offset_estimation": True})
    bad = ImuLeverArm({"imu_offset_estimation": True})
    for j in range(t.size):
        zero.step(f[j], w[j], t[j], u=(0.0,) * 6)
        bad.step(f[j], w[j], t[j], u=(math.nan,) * 6)
    assert zero.estimate == bad.estimate == plain.estimate


def test_without_rotation_or_learning_the_estimate_stays_at_the_configured_offset():
    init = [0.0, 0.0, -0.02]
    still = ImuLeverArm({"imu_offset_initial": init, "imu_offset_estimation": True})
    t, f, w, _ = _flight(np.array([0.0, 0.0, 0.05]), seconds=4.0, rotate=False)
    for k in range(t.size):
        still.step(f[k], w[k], t[k])
    assert still.applied == tuple(init) and min(still.std) > 2 * still.std_use
    paused = ImuLeverArm({"imu_offset_initial": init, "imu_offset_estimation": True})
    t, f, w, _ = _flight(np.array([0.0, 0.0, 0.05]), seconds=4.0)
    for k in range(t.size):
        paused.step(f[k], w[k], t[k], learn=False)
    assert paused.estimate == paused.applied == tuple(init)
    off = ImuLeverArm({"imu_offset_initial": init, "imu_offset_estimation": False})
    for k in range(t.size):
        off.step(f[k], w[k], t[k])
    assert off.applied == tuple(init)
    assert ImuLeverArm().learning is True         # on by default


def test_an_offset_below_min_apply_is_estimated_but_not_applied():
    for lz, applied in ((0.002, False), (0.008, True)):
        est = ImuLeverArm({"imu_offset_estimation": True})
        t, f, w, _ = _flight(np.array([0.0, 0.0, lz]))
        for k in range(t.size):
            est.step(f[k], w[k], t[k])
        assert abs(est.estimate[2] - lz) < 0.0015 and est.std[2] < est.std_use, (est.estimate, est.std)
        assert est.applied[2] == (est.estimate[2] if applied else 0.0), (lz, est.applied)


def test_a_restart_keeps_the_fit_and_a_reset_forgets_it():
    est = ImuLeverArm({"imu_offset_estimation": True})
    t, f, w, _ = _flight(np.array([0.0, 0.0, 0.03]))
    for k in range(t.size):
        est.step(f[k], w[k], t[k])
    learned = (est.estimate, est.applied)
    assert abs(learned[0][2] - 0.03) < 0.003
    est.restart()
    assert (est.estimate, est.applied) == learned
    est.reset()
    assert est.applied == est.estimate == (0.0, 0.0, 0.0)


def _stream(rng, n, w_amp, l_true=(0.0, 0.0, 0.0), p_refused=0.0, p_wild_f=0.0, p_gap=0.0, u_mode="none",
            learn_off=False):
    """``n`` samples (f, w, dt, learn, u) as :meth:`ImuLeverArm.step` takes them: the body turns with three
    sinusoids of 0.5-8 Hz per axis (``|w_i| <= w_amp``, rad/s), its specific force at G is ``-g`` on z plus
    noise, the accelerometer at ``l_true`` adds the lever-arm terms; sample intervals of 0.5-10 ms. A fraction
    ``p_refused`` of the samples carries a rate of 1e3 rad/s or more on one axis, ``p_wild_f`` a specific force
    anywhere in +-1e6 m/s^2, ``p_gap`` an interval outside the rate difference's range (1-10 us, 0.1-0.2 s);
    ``u_mode``: no nuisance signals ("none"), plausible ones ("plausible"), some absurd or NaN ("wild");
    ``learn_off``: a stretch in the middle with learning paused."""
    dt = rng.uniform(5e-4, 0.01, n)
    gaps = rng.random(n) < p_gap
    dt[gaps] = np.where(rng.random(n) < 0.5, rng.uniform(1e-6, 1e-5, n), rng.uniform(0.1, 0.2, n))[gaps]
    t = np.cumsum(dt)
    amp = rng.uniform(0.0, w_amp / 3.0, size=(3, 3))
    freq = rng.uniform(0.5, 8.0, size=(3, 3)) * 2 * math.pi
    ph = rng.uniform(0, 2 * math.pi, size=(3, 3))
    arg = freq[:, :, None] * t + ph[:, :, None]                       # axis, component, sample
    w = (amp[:, :, None] * np.sin(arg)).sum(1).T
    wd = (amp[:, :, None] * freq[:, :, None] * np.cos(arg)).sum(1).T
    l_true = np.asarray(l_true, dtype=float)
    f_g = rng.normal(size=(n, 3)) * 0.3
    f_g[:, 2] -= G0
    f = f_g + np.cross(wd, l_true) + np.cross(w, np.cross(w, l_true)) + rng.normal(size=(n, 3)) * 0.05
    w = w + rng.normal(size=(n, 3)) * 0.002
    wild_f = rng.random(n) < p_wild_f
    f[wild_f] = rng.uniform(-1e6, 1e6, size=(int(wild_f.sum()), 3))
    refused = np.flatnonzero(rng.random(n) < p_refused)
    mag = 10.0 ** rng.uniform(3.0, 6.0, refused.size)
    mag[rng.random(refused.size) < 0.2] = 1e3                        # the limit itself is refused
    w[refused, rng.integers(0, 3, refused.size)] = mag * rng.choice([-1.0, 1.0], refused.size)
    learn = np.ones(n, dtype=bool)
    if learn_off:
        learn[n // 3: n // 2] = False
    out = []
    for k in range(n):
        if u_mode == "none":
            u = None
        else:
            u = tuple(float(x) for x in rng.normal(size=6) * 2.0)
            if u_mode == "wild" and rng.random() < 0.3:
                u = tuple(rng.choice([math.nan, 1e6, -1e6, x]) for x in u)
        out.append((tuple(float(x) for x in f[k]), tuple(float(x) for x in w[k]), float(dt[k]), bool(learn[k]), u))
    return out


def _check_step(est, sample, t, state):
    """One :meth:`ImuLeverArm.step` against its definition: a sample with a rate of 1e3 rad/s or more is
    returned as it is with a zero correction; any other has its lever-arm terms at ``applied`` removed, with
    the angular acceleration the finite difference of the last two accepted rates (interval 10 us - 0.1 s,
    otherwise the previous one held), each component limited to WDOT_MAX; the correction is not zero where
    ``applied`` is not, and is bounded by ``imu_offset_max`` and WDOT_MAX. ``state``: the previous accepted
    rates, their time and the angular acceleration. Returns the new state and whether the sample was refused."""
    f, w, _, learn, u = sample
    out = est.step(f, w, t, learn, u=u)
    assert len(out) == 3 and all(isinstance(x, float) and math.isfinite(x) for x in out), out
    c = est.correction
    if max(abs(x) for x in w) >= 1e3:
        assert out == f and c == (0.0, 0.0, 0.0), (w, out, c)
        return state, True
    w_prev, t_prev, wd = state
    if w_prev is not None and 1e-5 < t - t_prev < 0.1:
        wd = tuple(min(max((a - b) / (t - t_prev), -WDOT_MAX), WDOT_MAX) for a, b in zip(w, w_prev))
    l = np.array(est.applied)
    want = np.cross(wd, l) + np.cross(w, np.cross(w, l))
    scale = (np.abs(wd).sum() + np.abs(w).sum() ** 2) * np.abs(l).max()       # no squares of l: they underflow
    assert np.allclose(c, want, rtol=0.0, atol=1e-12 * scale + 1e-300), (c, want, wd, w, est.applied)
    assert out == tuple(a - b for a, b in zip(f, c)), (out, f, c)
    if np.abs(l).max() > 1e-9:
        assert any(c), (w, wd, est.applied)         # the rates (noisy) are never parallel to the offset
    # |l| <= sqrt(3) max, |w_dot| <= sqrt(3) WDOT_MAX
    bound = math.sqrt(3) * est.max * (math.sqrt(3) * WDOT_MAX + float(np.dot(w, w)))
    assert all(abs(x) <= bound * (1 + 1e-9) for x in c), (c, bound)
    return (w, t, wd), False


@st.composite
def _params(draw):
    p = {}
    for s in IMU_LEVER_ARM_PARAMS:
        if not draw(st.booleans()) and s.name != "imu_offset_initial":
            continue
        if s.kind is bool:
            p[s.name] = draw(st.booleans())
        elif s.choices:
            p[s.name] = draw(st.sampled_from(s.choices))
        elif s.kind is list:
            # mostly a plausible mounting offset (applied from the first sample), sometimes one beyond
            # imu_offset_max (clipped to it) or none
            p[s.name] = draw(st.one_of(st.lists(st.floats(-0.05, 0.05), min_size=3, max_size=3),
                                       st.lists(st.floats(-10.0, 10.0), min_size=3, max_size=3),
                                       st.just([0.0, 0.0, 0.0])))
        else:
            p[s.name] = draw(st.floats(s.lo, s.hi))
    return p


@st.composite
def _streams(draw):
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1)))
    return _stream(rng, draw(st.integers(40, 400)), draw(st.floats(0.0, 50.0)),
                   l_true=draw(st.tuples(*[st.floats(-0.05, 0.05)] * 3)),
                   p_refused=draw(st.sampled_from([0.0, 0.03, 0.3])),
                   p_wild_f=draw(st.sampled_from([0.0, 0.03])), p_gap=draw(st.sampled_from([0.0, 0.03])),
                   u_mode=draw(st.sampled_from(["none", "plausible", "wild"])), learn_off=draw(st.booleans()))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_params(), _streams())
def test_any_parameters_and_finite_inputs_give_finite_bounded_output(params, samples):
    est = ImuLeverArm(params)
    t, state, refused = 0.0, (None, None, (0.0, 0.0, 0.0)), 0
    for sample in samples:
        t += sample[2]
        state, r = _check_step(est, sample, t, state)
        refused += r
    assert est.rejected == refused
    assert all(abs(x) <= est.max for x in est.estimate + est.applied)
    assert all(math.isfinite(x) and x >= 0.0 for x in est.std)
    assert est.step((math.nan, 0.0, 0.0), (0.0, 0.0, 0.0), t + 0.001) == (0.0, 0.0, 0.0)
    assert est.correction == (0.0, 0.0, 0.0) and est.rejected == refused + 1


def test_plausible_samples_are_corrected_and_teach_the_estimate():
    """A fixed stream of plausible samples (rates of a few rad/s, 2 % of them refused) from an IMU at l_true,
    starting from a configured offset: every accepted sample gets a non-zero correction, the refused ones pass
    through, and the estimate moves from the configured offset to l_true."""
    l_true = (0.01, -0.01, 0.03)
    initial = [0.0, 0.0, 0.01]
    est = ImuLeverArm({"imu_offset_initial": initial, "imu_offset_apply_axes": "xyz"})
    samples = _stream(np.random.default_rng(5), 4000, 3.0, l_true=l_true, p_refused=0.02)
    t, state, refused, zero = 0.0, (None, None, (0.0, 0.0, 0.0)), 0, 0
    for sample in samples:
        t += sample[2]
        state, r = _check_step(est, sample, t, state)
        refused += r
        zero += not r and est.correction == (0.0, 0.0, 0.0)
    assert 40 < refused == est.rejected < 160
    assert zero == 0, zero
    assert np.all(np.abs(np.array(est.estimate) - l_true) < 0.003), est.estimate
    assert np.allclose(est.applied, est.estimate, rtol=0.0, atol=1e-12) and all(s < est.std_use for s in est.std), \
        (est.applied, est.std)
