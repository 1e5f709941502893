"""Navigation: the estimators of thesis §4.2 / ch. 8 with their start-up, routing and re-initialisation.

Pure Python (no rclpy), SI units, W = NED, B = FRD. Three cores, one per estimator node, and
:class:`Navigation`, which composes them the way the topics connect the nodes:

* :class:`AttitudeEstimation` (the ``ahrs`` node): the quaternion AHRS
  (:class:`~quad_estimation.ahrs_eskf.AhrsEskf`, §4.2.1) with the start-up gyro calibration at rest
  (thesis §4.2.1), the alignment in motion (:mod:`~quad_estimation.motion_alignment`), the heading
  routing (vision yaw indoors, magnetometer outdoors, eq. 4.20) and the accelerometer compensation
  by the world acceleration of the position estimator (``accel/world``).
* :class:`PositionEstimation` (the ``position_observer`` node): the delayed-vision observer
  (:class:`~quad_estimation.position_observer.PositionObserver`, §8.1.1, eqs. 8.6/8.9) stepped with
  every raw IMU sample and the newest AHRS attitude, started at rest (b_z calibrated, eq. 8.4) or in
  motion (r, v fitted over the first fixes), re-aligned in flight after an IMU gap or a divergence
  with the velocity of the fit (never zero on a moving vehicle).
* :class:`GpsNavigation` (the ``ekf`` node): the full-state EKF (§4.2.3 / §8.2) with the initial
  heading from the magnetometer, GPS fix/velocity pairing, barometer and optional vision.

Profiles: ``vicon`` / ``webcam`` run AttitudeEstimation + PositionEstimation (the cascade of §8.1.1:
the observer takes the AHRS attitude, the AHRS takes the observer's world acceleration while it is
aided), ``gps`` runs AttitudeEstimation + GpsNavigation (the AHRS then takes the EKF's acceleration).

Parameters are nested by node as in ``config/<vehicle>.yaml``: ``{"ahrs": {<node keys>, "ahrs":
{AHRS_PARAMS}}, "position_observer": {<node keys>, "observer": {POSITION_OBSERVER_PARAMS}}, "ekf":
{<node keys>, "ekf": {EKF_PARAMS}}}`` (dotted keys such as ``"ahrs.k_norm"`` are accepted too). Node
keys that only the ROS node uses (QoS depths, status rates, resume files) are ignored here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from quad_common.params import ParamError, ParamSpec, validate
from quad_common.rotations import G0, dcm_from_quat, yaw_from_quat
from quad_common.types import BaroSample, GpsSample, ImuSample, MagSample, NavState, VisionSample

from . import health as H
from .ahrs_eskf import AHRS_PARAMS, AhrsEskf
from .ekf_full import EKF_PARAMS, FullStateEkf
from .gps_pairing import GpsPairer
from .initial_alignment import initial_attitude
from .motion_alignment import MotionAlignment
from .observer_gains import PROFILES
from .position_observer import POSITION_OBSERVER_PARAMS, PositionObserver
from .vision_delay import VISION_DELAY_PARAMS, VisionDelayEstimator

VISION_PROFILES = ("vicon", "webcam")
NAV_PROFILES = ("vicon", "webcam", "gps")

#: state of a core's start-up
WAITING = "waiting"          # no estimate yet (calibrating at rest, or collecting the alignment window)
RUNNING = "running"
REALIGNING = "realigning"    # in flight, after an IMU gap / divergence: collecting a new alignment window

ATTITUDE_PARAMS = [
    ParamSpec("heading_source", "vision", "heading aiding: vision (indoors) or magnetometer (outdoors)",
              choices=("vision", "magnetometer", "none")),
    ParamSpec("vision_profile", "vicon", "vision system (Table 8.1): sets the vision heading noise and the "
              "alignment window when ahrs.heading_std_vision / align_window_s are 0", choices=VISION_PROFILES + ("none",)),
    ParamSpec("calibration_time", 1.0, "gyro-bias calibration at rest before the filter starts (s); 0 = none",
              0.0, 60.0),
    ParamSpec("accel_world_timeout", 0.05, "accel/world older than this is not used (s)", 0.001, 10.0),
    ParamSpec("accel_update_every", 4, "accelerometer update on the mean of this many IMU samples", 1, 50,
              read_only=True),
    ParamSpec("publish_every", 2, "publish imu/data every N-th IMU sample (specific force averaged over them)",
              1, 50, read_only=True),
    ParamSpec("resume_samples", 20, "in-air restart without vision: level from the mean specific force of this "
              "many samples (instead of the calibration at rest) and take the gyro bias from the resume record",
              1, 1000),
    ParamSpec("still_gyro", 0.1, "at rest: every gyro sample below this norm (rad/s)", 1e-4, 10.0),
    ParamSpec("still_accel", 1.0, "at rest: | |f| - g | below this (m/s^2)", 1e-3, 50.0),
    ParamSpec("motion_alignment", True, "on a moving vehicle (not at rest, in-air restart, IMU gap) start from "
              "the alignment on the vision fixes (motion_alignment) instead of levelling the accelerometer"),
    ParamSpec("align_window_s", 0.0, "alignment window (s); 0 = the profile's (VICON 0.5, webcam 2.0)", 0.0, 30.0),
    ParamSpec("align_att_std_deg", 2.0, "attitude std set after an alignment in motion (deg)", 0.01, 90.0),
    ParamSpec("reinit_gap_s", 0.25, "an IMU gap longer than this in flight re-aligns the attitude from the vision "
              "fixes (s); 0 disables (the filter then integrates on, clamped to ahrs.max_dt)", 0.0, 60.0),
]

POSITION_PARAMS = [
    ParamSpec("bias_calibration_time", 1.0, "accelerometer z-bias calibration at rest before take-off (s)", 0.0, 60.0),
    ParamSpec("still_gyro", 0.05, "at rest: gyro norm below this (rad/s)", 1e-4, 10.0),
    ParamSpec("motion_alignment", True, "on a moving vehicle start (and re-start after an IMU gap or a divergence) "
              "from r, v fitted over the first vision fixes instead of the first fix at rest"),
    ParamSpec("align_window_s", 0.0, "alignment window (s); 0 = the profile's (VICON 0.2, webcam 1.0)", 0.0, 30.0),
    ParamSpec("attitude_timeout_s", 0.05, "the observer is not stepped with an AHRS attitude older than this (s): "
              "a silent AHRS (restarting, re-aligning) becomes an input gap, and a long one a re-alignment",
              1e-3, 10.0),
]

GPS_NAV_PARAMS = [
    ParamSpec("mag_wait", 2.0, "wait this long for a magnetometer sample to set the initial heading (s)", 0.0, 60.0),
    ParamSpec("use_vision", False, "fuse vision/pose positions as well"),
    ParamSpec("gps_pair_wait", 0.02, "a GPS fix waits this long (filter time) for the velocity of its epoch "
              "before it is fused alone (s)", 0.0, 1.0),
    ParamSpec("start_at_first_fix", True, "a vehicle that is not at rest when the EKF starts takes position and "
              "velocity from the first GPS fix (instead of the origin at rest)"),
]

#: per vision profile: alignment windows (s) for the attitude (tilt from the vision-derived acceleration)
#: and the position (r, v only), minimum fixes, vision heading noise (rad); the windows follow the accuracy
#: estimate of motion_alignment (VICON 0.1 deg / 2 mm/s, webcam 0.3 deg / 4 cm/s)
ALIGN = {"vicon": {"att_window": 0.5, "pos_window": 0.2, "min_fixes": 10},
         "webcam": {"att_window": 2.0, "pos_window": 1.0, "min_fixes": 10},
         "none": {"att_window": 0.5, "pos_window": 0.2, "min_fixes": 10}}


def _take_block(params, block: str, node: str) -> tuple[dict, dict]:
    """(the node section without ``block``, the ``block`` dict) of a node section, nested or dotted."""
    params = dict(params or {})
    inside = {k: v for k, v in params.items() if k == block or k.startswith(block + ".")}
    _, blk = split_params(inside, [], block, node)
    return {k: v for k, v in params.items() if k not in inside}, blk


def split_params(params, node_specs, block: str, node: str) -> tuple[dict, dict]:
    """(node-level dict validated against ``node_specs``, block dict) from one node section, nested or
    dotted. Keys known to neither are ROS-only node keys and ignored; a bad value raises ParamError."""
    node_p, block_p = {}, {}
    pre = block + "."
    for k, v in (params or {}).items():
        if k == block and isinstance(v, dict):
            block_p.update(v)
        elif k.startswith(pre):
            block_p[k[len(pre):]] = v
        else:
            node_p[k] = v
    try:
        return validate(node_specs, node_p, allow_unknown=True), block_p
    except ParamError as e:
        raise ParamError(f"{node}: {e}") from e


def _norm3(v) -> float:
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


@dataclass
class AttitudeOutput:
    """What the ``ahrs`` node publishes on imu/data: attitude, bias-corrected rates, specific force."""
    t: float = 0.0
    q: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    omega: np.ndarray = field(default_factory=lambda: np.zeros(3))
    f_b: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -G0]))
    att_std: float = math.nan


@dataclass
class NavEstimate:
    """One navigation estimate: the NavState the position loop reads (nav_state), its uncertainty, the
    attitude record the inner loop reads (imu/data), and health flags."""
    nav: NavState
    pos_std: float
    vel_std: float
    attitude: AttitudeOutput
    valid: bool                       # position/velocity estimate available (started, not re-aligning)
    health: str                       # worst health flag of the running cores (quad_estimation.health)
    accel_world: np.ndarray | None    # world translational acceleration while aided (accel/world)
    flags: dict = field(default_factory=dict)


class _Mean3:
    """Running mean of 3-vectors over ``every`` samples (the nodes' decimated updates/outputs)."""

    __slots__ = ("every", "x", "y", "z", "n")

    def __init__(self, every: int):
        self.every = max(int(every), 1)
        self.x = self.y = self.z = 0.0
        self.n = 0

    def add(self, f):
        """Add ``f``; every ``every``-th call return the mean (tuple) and restart, else None."""
        if self.every == 1:
            return f
        self.x += f[0]
        self.y += f[1]
        self.z += f[2]
        self.n += 1
        if self.n < self.every:
            return None
        k = 1.0 / self.n
        out = (self.x * k, self.y * k, self.z * k)
        self.x = self.y = self.z = 0.0
        self.n = 0
        return out

    def clear(self):
        self.x = self.y = self.z = 0.0
        self.n = 0


# ============================================================================ attitude
class _StartupCore:
    """What the attitude and position cores share about their start-up: the state (``WAITING``,
    ``RUNNING``, ``REALIGNING``), the counts of starts and re-alignments, the event log."""

    def _reset_counts(self) -> None:
        self.starts = 0
        self.realigns = 0

    @property
    def started(self) -> bool:
        return self.state == RUNNING

    def take_events(self) -> list[str]:
        ev, self.events = self.events, []
        return ev


class AttitudeEstimation(_StartupCore):
    """The ``ahrs`` node's core: AHRS + start-up (calibration at rest or alignment in motion) + routing.

    ``push_imu(t, gyro, accel)`` returns True when an output sample is ready (every ``publish_every``-th
    IMU sample once started); then :attr:`q`, :attr:`omega`, :attr:`f_out` hold it. ``resume``: an in-air
    restart record ``{"gyro_bias": [3], "yaw": float}`` (the vehicle is flying: no calibration at rest).

    Start-up rules (module docstring of ``ahrs_node``): at rest for ``calibration_time`` -> gyro bias = the
    mean, roll/pitch from the mean specific force (eq. 4.44), heading from the first vision yaw or
    magnetometer field; moved (or resumed, or after an IMU gap in flight) and vision fixes arrive ->
    the alignment in motion with the last known gyro bias (resume record / running filter / zero);
    no calibration possible within ``3 calibration_time + 1`` s and no alignment -> start from the
    current sample, as before.
    """

    def __init__(self, params: dict | None = None, resume: dict | None = None):
        self.cfg, blk = split_params(params, ATTITUDE_PARAMS, "ahrs", "ahrs")
        prof = self.cfg["vision_profile"]
        blk = dict(blk)
        if float(blk.get("heading_std_vision", 0.0) or 0.0) <= 0.0:
            blk["heading_std_vision"] = PROFILES.get(prof, PROFILES["vicon"])["heading_std"]
        self.core = AhrsEskf(blk)
        al = ALIGN[prof]
        self._window = self.cfg["align_window_s"] or al["att_window"]
        self._min_fixes = al["min_fixes"]
        self._decl = math.radians(self.core.params["mag_declination_deg"])
        self._resume_bias = None
        self._resume_yaw = None
        self._resume_abias = None
        if resume:
            ba = resume.get("accel_bias")
            if ba is not None and len(ba) >= 2 and all(math.isfinite(float(x)) for x in ba[:2]):
                self._resume_abias = (float(ba[0]), float(ba[1]))
            b = resume.get("gyro_bias")
            if b is not None and len(b) == 3 and all(math.isfinite(float(x)) for x in b):
                self._resume_bias = tuple(float(x) for x in b)
            y = resume.get("yaw")
            if y is not None and math.isfinite(float(y)):
                self._resume_yaw = float(y)
        self.heading_aiding = {"vision": ("vision_heading",), "magnetometer": ("mag",)}.get(
            self.cfg["heading_source"], ())
        self.events: list[str] = []
        self.reset()

    def reset(self) -> None:
        """Back to the start-up state (waiting for calibration or alignment)."""
        self.state = WAITING
        self.t = math.nan
        self.q = (1.0, 0.0, 0.0, 0.0)
        self.omega = (0.0, 0.0, 0.0)
        self.f_out = (0.0, 0.0, -G0)
        self._cal = []                 # (t, gyro, accel) while at rest
        self._t_first = None
        self._moved = self._resume_bias is not None
        self._first_heading = self._resume_yaw
        self._align = MotionAlignment(self._window, self._min_fixes, self._resume_bias or (0.0, 0.0, 0.0),
                                      declination_rad=self._decl)
        self._n_vision = 0
        self._a_w = None
        self._a_w_bw = None
        self._t_aw = -math.inf
        self._upd = _Mean3(self.cfg["accel_update_every"])
        self._pub = _Mean3(self.cfg["publish_every"])
        self._t_last = None
        self._reset_counts()

    @property
    def gyro_bias(self) -> np.ndarray:
        return self.core.gyro_bias

    # ------------------------------------------------------------------ start-up
    def _start(self, t: float, q0, bias, how: str, att_std_deg: float | None = None) -> None:
        # horizontal accelerometer bias: the running filter's after a re-alignment, else the resume record's,
        # else the nominal value (accel_bias module)
        ba = self.core.accel_bias if self.starts > 0 else self._resume_abias
        self.core.reset(q0, t, gyro_bias=bias,
                        att_std=None if att_std_deg is None else math.radians(att_std_deg), accel_bias=ba)
        self.state = RUNNING
        self.q = self.core.q_tuple
        self._upd.clear()
        self._pub.clear()
        self.starts += 1
        phi, theta, psi = _euler_deg(self.q)
        self.events.append(f"AHRS started ({how}): roll {phi:.2f} deg, pitch {theta:.2f} deg, heading {psi:.1f} deg, "
                           f"gyro bias {np.round(np.asarray(bias, float), 5).tolist()} rad/s")

    def _start_from_calibration(self, t: float, accel) -> None:
        cal = self._cal
        if self._resume_bias is not None:
            bias = self._resume_bias
        elif cal:
            n = len(cal)
            bias = tuple(sum(c[1][i] for c in cal) / n for i in range(3))
        else:
            bias = (0.0, 0.0, 0.0)
        if cal:
            n = len(cal)
            f = tuple(sum(c[2][i] for c in cal) / n for i in range(3))
        else:
            f = tuple(accel)
        q0, _ = initial_attitude(f, self._first_heading, math.degrees(self._decl))
        self._start(t, q0, bias, "resume" if self._resume_bias is not None else "calibration at rest")

    def _pre_start(self, t: float, gyro, accel) -> None:
        cfg = self.cfg
        if self._t_first is None:
            self._t_first = t
        use_align = cfg["motion_alignment"] and self._n_vision > 0
        if use_align:
            self._align.push_imu(t, gyro, accel)
        if self._resume_bias is not None:
            # in-air restart: flying, not at rest
            if use_align and cfg["heading_source"] == "vision":
                if self._try_alignment(t, "resume"):
                    return
                if t - self._t_first < self._window + 1.0:
                    return
            self._cal.append((t, tuple(gyro), tuple(accel)))
            if len(self._cal) >= cfg["resume_samples"]:
                self._start_from_calibration(t, accel)
            return
        still = _norm3(gyro) < cfg["still_gyro"] and abs(_norm3(accel) - G0) < cfg["still_accel"]
        if still:
            self._cal.append((t, tuple(gyro), tuple(accel)))
        else:
            self._cal.clear()            # moved: restart the calibration window
            self._moved = True
        if self._moved and use_align and self._try_alignment(t, "alignment in motion"):
            return
        cal_t = cfg["calibration_time"]
        span = self._cal[-1][0] - self._cal[0][0] if self._cal else 0.0
        if cal_t > 0.0 and span < cal_t and t - self._t_first < 3.0 * cal_t + 1.0:
            return
        if self._moved and use_align and t - self._t_first < 3.0 * cal_t + 1.0 + self._window:
            return                        # moving with vision: the alignment is coming
        self._start_from_calibration(t, accel)

    def _try_alignment(self, t: float, how: str) -> bool:
        if not self._align.ready:
            return False
        res = self._align.solve()
        if res is None:
            return False
        bias = self._align.bias
        self._start(res.t, res.q, bias, how, self.cfg["align_att_std_deg"])
        return True

    # ------------------------------------------------------------------ inputs
    def push_imu(self, t: float, gyro, accel) -> bool:
        """One raw IMU sample (s, rad/s FRD, m/s^2 FRD). True when an output (imu/data) is ready."""
        if self.state != RUNNING:
            if not (math.isfinite(t) and H.within(H.MAX_GYRO, *gyro) and H.within(H.MAX_ACCEL, *accel)):
                return self.core.health.reject("gyro", H.NAN)
            if self._t_last is not None and not (t > self._t_last):
                return False
            ba = self.core.accel_bias if self.starts > 0 else (self._resume_abias or self.core.accel_bias)
            accel = (accel[0] - ba[0], accel[1] - ba[1], accel[2])      # known horizontal accelerometer bias
            self._t_last = t
            if self.state == REALIGNING:
                self._align.push_imu(t, gyro, accel)
                if self._try_alignment(t, "re-alignment in flight"):
                    self.realigns += 1
                return False
            self._pre_start(t, gyro, accel)
            return False
        core = self.core
        ba = core.accel_bias
        gap = self.cfg["reinit_gap_s"]
        if (gap > 0.0 and self._t_last is not None and t - self._t_last > gap and self.cfg["motion_alignment"]
                and self._n_vision > 0):
            # the attitude is as old as the gap (a turn during it is lost): align again from the fixes
            self.state = REALIGNING
            self._align.reset(core.gyro_bias)
            self._align.push_imu(t, gyro, (accel[0] - ba[0], accel[1] - ba[1], accel[2]))
            self.events.append(f"IMU gap of {t - self._t_last:.2f} s at t={t:.3f}: re-aligning from the vision fixes")
            self._t_last = t
            return False
        if not core.predict(t, gyro):
            return False
        self._t_last = t
        f_upd = self._upd.add(accel)
        if f_upd is not None:
            a_w = self._a_w if (self._a_w is not None and t - self._t_aw < self.cfg["accel_world_timeout"]) else None
            core.update_accel(f_upd, a_w, self._a_w_bw, n_avg=self._upd.every)
        f_pub = self._pub.add(accel)
        if f_pub is None:
            return False
        b = core._b
        self.t = t
        self.q = core.q_tuple
        self.omega = (gyro[0] - b[0], gyro[1] - b[1], gyro[2] - b[2])
        self.f_out = (f_pub[0] - ba[0], f_pub[1] - ba[1], f_pub[2])      # bias-corrected, as the rates
        return True

    def push_vision(self, t_capture: float, r, yaw: float) -> None:
        """Vision pose (capture stamp, NED position, yaw): heading update (heading_source vision) and the
        fixes of the alignment in motion."""
        if not (math.isfinite(t_capture) and H.within(1e3, yaw) and H.within(H.MAX_POSITION, *r)):
            self.core.health.reject("vision_heading", H.NAN)
            return
        self._n_vision += 1
        if self.state != RUNNING:
            hdg = yaw if self.cfg["heading_source"] == "vision" else None
            self._align.push_fix(t_capture, r, hdg)
            if self.state == WAITING and self._first_heading is None and hdg is not None:
                self._first_heading = float(yaw)
            return
        if self.cfg["heading_source"] == "vision":
            self.core.update_heading(t_capture, yaw)

    def push_mag(self, t: float, field_b) -> None:
        if self.cfg["heading_source"] != "magnetometer":
            return
        if self.state != RUNNING:
            self._align.push_mag(t, field_b)
            if self.state == WAITING and self._first_heading is None:
                self._first_heading = np.asarray(field_b, dtype=float)
            return
        self.core.update_mag(t, field_b)

    def set_accel_world(self, t: float, a_w, bandwidth: float | None = None) -> None:
        """World translational acceleration of the position estimator (accel/world), stamped ``t``; None
        clears it (not aided)."""
        if a_w is None or not H.within(H.MAX_ACCEL, *a_w):
            self._a_w = None
            return
        self._a_w = a_w
        self._a_w_bw = bandwidth
        self._t_aw = t

    # ------------------------------------------------------------------ outputs
    def output(self) -> AttitudeOutput:
        return AttitudeOutput(self.t, np.array(self.q), np.array(self.omega), np.array(self.f_out),
                              self.core.att_std if self.started else math.nan)

    def status(self) -> dict:
        c = self.core
        if self.started:
            c.refresh_health()
        return {"state": self.state, "health": c.health.status if self.started else H.FAILED,
                "reason": c.health.reason, "starts": self.starts, "realigns": self.realigns,
                "att_std_deg": math.degrees(c.att_std) if self.started else math.nan,
                "gyro_bias": [float(x) for x in c.gyro_bias],
                "accel_bias": [float(c.accel_bias[0]), float(c.accel_bias[1])],
                "accel_bias_std": [float(x) for x in c.accel_bias_std],
                "accel_bias_learning": bool(c.accel_bias_learning), "counts": c.health.msg_counts()}

    def resume_fields(self) -> dict | None:
        if not self.started:
            return None
        return {"gyro_bias": [float(x) for x in self.core.gyro_bias], "yaw": float(yaw_from_quat(self.core.q)),
                "accel_bias": [float(x) for x in self.core.accel_bias]}


def _euler_deg(q):
    from quad_common.rotations import euler_from_quat
    return tuple(math.degrees(a) for a in euler_from_quat(q))


# ============================================================================ position
class PositionEstimation(_StartupCore):
    """The ``position_observer`` node's core: the delayed-vision observer (§8.1.1) with start-up and
    re-alignment. ``set_attitude`` takes each AHRS output (imu/data); ``push_imu`` steps the observer with
    every raw IMU sample and the newest AHRS attitude (at the IMU rate); ``push_vision`` the fixes.

    Start: at rest (every gyro sample below ``still_gyro`` for ``bias_calibration_time``): r = the fix,
    v = 0, b_z from the world-z specific force (eq. 8.4); moving (or resumed): r, v from the alignment
    window (:class:`~quad_estimation.motion_alignment.MotionAlignment` with the AHRS attitude), b_z from
    the resume record or 0. In flight, when the observer drops its state (IMU gap over
    ``observer.reinit_gap_s``, or a diverged estimate) it re-aligns the same way, keeping b_z.
    """

    def __init__(self, params: dict | None = None, profile: str = "vicon", resume: dict | None = None):
        params, dly = _take_block(params, "vision_delay", "position_observer")
        self.cfg, blk = split_params(params, POSITION_PARAMS, "observer", "position_observer")
        blk = dict(blk)
        blk.setdefault("profile", profile if profile in VISION_PROFILES else "vicon")
        self.core = PositionObserver(blk)
        prof = self.core.params["profile"]
        #: online vision-delay estimate (quad_estimation.vision_delay): the configured delay
        #: ``vision_delay.initial`` until the motion makes the delay observable
        self.delay_est = VisionDelayEstimator(dly, prof)
        self._window = self.cfg["align_window_s"] or ALIGN[prof]["pos_window"]
        self._min_fixes = ALIGN[prof]["min_fixes"]
        self._resume_bz = None
        if resume and resume.get("b_z") is not None:
            b = resume["b_z"]
            b = b[0] if hasattr(b, "__len__") else b
            if math.isfinite(float(b)):
                self._resume_bz = float(b)
        self._delay = None
        self._delay_used = None          # the vision delay the last fix was fused with (s)
        self.events: list[str] = []
        self.reset()

    def reset(self) -> None:
        self.state = WAITING
        self.q = None                    # newest AHRS attitude (tuple)
        self.t_att = -math.inf
        self.att = None                  # newest AttitudeOutput-like (t, q, omega, f_b)
        self._first_fix = None
        self._bz = []
        self._moved = self._resume_bz is not None
        self._align = MotionAlignment(self._window, self._min_fixes, world=True)
        self._t_last = None
        self._omega_at = None            # (t, corrected rate) of the newest AHRS output
        self._raw_at = None              # (t, raw rate) of the newest raw IMU sample
        self._gyro_bias = None           # AHRS gyro bias, raw - corrected (rad/s), once matched
        self._raw_acc = []               # (t, f_x, f_y) of the newest raw IMU samples
        self._att_t_prev = None          # stamp of the previous AHRS output
        self._f_window = None            # (t_from, t_to, f_x, f_y) of the newest AHRS output to match
        self._ab_candidate = None
        #: the AHRS's horizontal accelerometer bias (b_x, b_y) (m/s^2, body), matched from imu/data
        self.accel_bias = (0.0, 0.0)
        self._gap_seen = self.core.gap_reinits
        self._resets_seen = self.core.lockouts
        self._reset_counts()

    @property
    def valid(self) -> bool:
        return self.state == RUNNING and self.core.initialized

    def set_vision_delay(self, delay_s: float | None) -> None:
        """Runtime vision latency (s): when set, a fix's capture time is its delivery time minus it
        (an online delay estimate); None uses the capture stamps the samples carry."""
        self._delay = None if delay_s is None or not math.isfinite(delay_s) else max(0.0, float(delay_s))

    @property
    def vision_delay(self) -> float | None:
        return self._delay

    @property
    def delay_in_use(self) -> float:
        """The vision delay fixes are fused with: the runtime one (``set_vision_delay``), else the delay
        estimator's (the estimate once applied, else the configured value)."""
        return self._delay if self._delay is not None else self.delay_est.delay

    def capture_time(self, t_stamp: float, t_delivery: float | None = None) -> float:
        """The capture time a vision sample stamped ``t_stamp`` is fused at (as :meth:`push_vision`): the
        delivery time minus the runtime delay when both are set, else the stamp minus the vision delay in
        use. The heading of the same sample is fused there too."""
        if self._delay is not None and t_delivery is not None:
            return t_delivery - self._delay
        return t_stamp - self.delay_est.delay

    def set_attitude(self, t: float, q, omega=None, f_b=None) -> None:
        """The newest AHRS output (imu/data): q_WB at ``t`` (rates and specific force optional)."""
        self.q = (float(q[0]), float(q[1]), float(q[2]), float(q[3]))
        self.t_att = float(t)
        self.att = (t, self.q, omega, f_b)
        if self.delay_est.p["enabled"]:
            self.delay_est.push_attitude(self.t_att, self.q)   # the gyro frame's heading (heading_prior_std)
        if omega is not None:
            self._omega_at = (float(t), (float(omega[0]), float(omega[1]), float(omega[2])))
            self._match_gyro_bias()
        if f_b is not None:
            t = float(t)
            if self._att_t_prev is not None and t > self._att_t_prev:
                self._f_window = (self._att_t_prev, t, float(f_b[0]), float(f_b[1]))
                self._match_accel_bias()
            self._att_t_prev = t

    def _match_accel_bias(self) -> None:
        """The AHRS's horizontal accelerometer bias (``accel_bias`` module) as the mean raw specific force of
        the output's window minus the bias-corrected one imu/data carries (the AHRS publishes the mean of its
        samples since the previous output, corrected): the observer then steps with the corrected specific
        force, in-process as in the nodes. Taken when two consecutive windows agree within 1e-3 m/s^2 (a
        window broken by a dropped sample or a restart does not)."""
        w, raw = self._f_window, self._raw_acc
        if w is None or not raw or raw[-1][0] < w[1] - 1e-7:
            return                       # the raw samples of the window have not all arrived yet
        self._f_window = None
        if raw[0][0] > w[0] + 1e-7:
            return                       # the window reaches back further than the samples kept
        sx = sy = 0.0
        n = 0
        lo, hi = w[0] + 1e-7, w[1] + 1e-7
        i = len(raw)
        while i > 0 and raw[i - 1][0] > lo:     # the stamps increase: the window is at the end
            i -= 1
        for k in range(i, len(raw)):
            tk, fx, fy = raw[k]
            if tk <= hi:
                sx += fx
                sy += fy
                n += 1
        if n == 0:
            return
        k = 1.0 / n                      # as the AHRS's mean (_Mean3): a zero bias matches exactly
        b = (sx * k - w[2], sy * k - w[3])
        if not (math.isfinite(b[0]) and math.isfinite(b[1]) and abs(b[0]) < 10.0 and abs(b[1]) < 10.0):
            return
        c = self._ab_candidate
        if c is not None and abs(b[0] - c[0]) < 1e-3 and abs(b[1] - c[1]) < 1e-3:
            self.accel_bias = b
        self._ab_candidate = b

    def _match_gyro_bias(self) -> None:
        """The AHRS's gyro bias as raw minus corrected rate of the same sample (imu/data carries the
        corrected rate of one raw sample, stamped like it): the delay estimator then gets every raw
        sample bias-corrected, not the decimated output's rate, which is up to one output period stale."""
        oa, ra = self._omega_at, self._raw_at
        if oa is None or ra is None or abs(oa[0] - ra[0]) > 1e-7:
            return
        b = (ra[1][0] - oa[1][0], ra[1][1] - oa[1][1], ra[1][2] - oa[1][2])
        if math.isfinite(b[0] + b[1] + b[2]) and max(abs(b[0]), abs(b[1]), abs(b[2])) < 1.0:
            self._gyro_bias = b

    def push_vision(self, t_capture: float, r, t_delivery: float | None = None) -> float:
        """A fix stamped ``t_capture`` (the message stamp): its capture time is the stamp minus the
        vision delay (the online estimate, or ``vision_delay.initial``; 0 for capture-time stamps).
        With ``set_vision_delay(d)`` and a delivery time, the capture time is ``t_delivery - d``.
        Returns the capture time the fix was fused at (:meth:`capture_time`)."""
        if self._delay is None or t_delivery is None:
            est = self.delay_est
            est.push_vision(t_capture, r)
            d = est.delay
            if self._delay_used is not None and d != self._delay_used and self.state == RUNNING:
                self.core.shift_time(d - self._delay_used)     # the state follows the new delay at once
            self._delay_used = d
        t_capture = self.capture_time(t_capture, t_delivery)
        if self.state == RUNNING and self.core.initialized:
            self.core.update_vision(t_capture, r)
        elif not (math.isfinite(t_capture) and H.within(H.MAX_POSITION, *r)):
            self.core.health.reject("vision", H.NAN)
        else:
            self._first_fix = (t_capture, tuple(float(x) for x in r))
            self._align.push_fix(t_capture, r)
        return t_capture

    def push_imu(self, t: float, gyro, accel) -> bool:
        """Step with one raw IMU sample and the newest AHRS attitude. True when an estimate is available."""
        raw = self._raw_acc
        if math.isfinite(t) and (not raw or t > raw[-1][0]):
            raw.append((t, float(accel[0]), float(accel[1])))
            if len(raw) > 64:
                del raw[:16]
            if self._f_window is not None:
                self._match_accel_bias()
        ba = self.accel_bias
        if ba[0] != 0.0 or ba[1] != 0.0:
            accel = (accel[0] - ba[0], accel[1] - ba[1], accel[2])     # the AHRS's horizontal bias
        q = self.q
        if q is None or not (t - self.t_att <= self.cfg["attitude_timeout_s"]):
            return False
        core = self.core
        if self.state == RUNNING:
            if not core.step(t, accel, q):
                return False
            self._t_last = t
            if self.delay_est.p["enabled"]:
                self._raw_at = (t, (float(gyro[0]), float(gyro[1]), float(gyro[2])))
                self._match_gyro_bias()
                self.delay_est.push_imu(t, accel, gyro, self._gyro_bias)
            if core.gap_reinits != self._gap_seen or core.lockouts != self._resets_seen or not core.initialized:
                self._gap_seen, self._resets_seen = core.gap_reinits, core.lockouts
                if self.cfg["motion_alignment"]:
                    self.state = REALIGNING
                    self._align.reset()
                    self._align.push_imu(t, gyro, accel, q)
                    self.events.append(f"observer re-aligning at t={t:.3f} (IMU gap or divergence), b_z kept")
                return core.initialized
            return core.initialized
        if not (math.isfinite(t) and H.within(H.MAX_ACCEL, *accel) and H.within(H.MAX_GYRO, *gyro)):
            return core.health.reject("imu", H.NAN)
        if self._t_last is not None and not (t > self._t_last):
            return False
        self._t_last = t
        self._align.push_imu(t, gyro, accel, q)
        if self.state == REALIGNING:
            core.step(t, accel, q)            # keeps its clock; its state is replaced by the alignment
            if self._align.ready:
                res = self._align.solve()
                if res is not None:
                    self._start(res.t, res.r, res.v, core.b_z, "re-aligned in flight")
                    self.realigns += 1
            return self.valid
        # start-up
        if self._first_fix is None:
            return False
        if _norm3(gyro) >= self.cfg["still_gyro"]:
            self._moved = True
        if self._moved and self.cfg["motion_alignment"]:
            if self._align.ready:
                res = self._align.solve()
                if res is not None:
                    b_z = self._resume_bz if self._resume_bz is not None else 0.0
                    self._start(res.t, res.r, res.v, b_z, "alignment in motion")
            return self.valid
        if self._resume_bz is not None:
            self._start(t, self._first_fix[1], (0.0, 0.0, 0.0), self._resume_bz, "resume")
            return self.valid
        # at rest: the world-z specific force tells the body-z accelerometer bias (thesis eq. 8.4)
        m = dcm_from_quat(q)
        a_z = float(m[2] @ np.asarray(accel, dtype=float)) + G0
        self._bz.append((t, a_z))
        if self._bz[-1][0] - self._bz[0][0] < self.cfg["bias_calibration_time"]:
            return False
        b_z = -sum(a for _, a in self._bz) / len(self._bz)
        self._start(t, self._first_fix[1], (0.0, 0.0, 0.0), b_z, "at rest")
        return self.valid

    def _start(self, t, r, v, b_z, how: str) -> None:
        mb = self.core.params["max_bias"]
        b_z = min(max(float(b_z), -mb), mb)
        self.core.reset(r, v, b_z=b_z, t0=t)
        self.state = RUNNING
        self._gap_seen, self._resets_seen = self.core.gap_reinits, self.core.lockouts
        self.starts += 1
        self.events.append(f"observer started ({how}) at r_ned={np.round(np.asarray(r, float), 3).tolist()}, "
                           f"v={np.round(np.asarray(v, float), 3).tolist()} m/s, b_z={b_z:.4f} m/s^2")

    # ------------------------------------------------------------------ outputs
    @property
    def r(self) -> np.ndarray:
        return self.core.r

    @property
    def v(self) -> np.ndarray:
        return self.core.v

    @property
    def accel_world_if_aided(self):
        return self.core.accel_world_if_aided if self.valid else None

    def stds(self) -> tuple[float, float]:
        """(position std, velocity std) per axis (m, m/s)."""
        P = self.core.axis_covariance
        return math.sqrt(max(P[0, 0], 0.0)), math.sqrt(max(P[1, 1], 0.0))

    def status(self) -> dict:
        c = self.core
        if self.valid:
            c.refresh_health()
        return {"state": self.state, "health": c.health.status if self.valid else H.FAILED,
                "reason": c.health.reason, "starts": self.starts, "realigns": self.realigns,
                "gap_reinits": c.gap_reinits, "lockouts": c.lockouts, "b_z": float(c.b_z),
                "pos_std": self.stds()[0] if self.valid else math.nan,
                "vision_delay": self.delay_in_use,
                "accel_bias_xy": [float(self.accel_bias[0]), float(self.accel_bias[1])],
                **self.delay_est.status(),
                "counts": c.health.msg_counts()}

    def resume_fields(self) -> dict | None:
        return {"b_z": [float(self.core.b_z)]} if self.started else None


# ============================================================================ GPS
class GpsNavigation:
    """The ``ekf`` node's core: full-state EKF (§4.2.3 / §8.2) with start-up and sensor routing.

    Start: the first IMU sample after a magnetometer sample (or ``mag_wait``): roll/pitch from the
    specific force, heading from the field (a 90 deg error would be gated out forever); a vehicle that
    is not at rest then (``start_at_first_fix``) waits for the first GPS fix and takes its position and
    velocity. GPS fix and velocity of one epoch are fused together (``gps_pairing``). With ``use_vision``
    the vision fixes are fused at their stamp minus the vision delay, estimated online as in the observer
    (block ``vision_delay``, :class:`~quad_estimation.vision_delay.VisionDelayEstimator`: every raw IMU
    sample with the EKF's gyro bias, every fix; the configured ``vision_delay.initial`` until the
    estimate is observable and rejects it, ``vision_delay.keep_sigma``).
    """

    def __init__(self, params: dict | None = None):
        params, dly = _take_block(params, "vision_delay", "ekf")
        self.cfg, blk = split_params(params, GPS_NAV_PARAMS, "ekf", "ekf")
        self.delay_est = VisionDelayEstimator(dly)
        self.core = FullStateEkf(blk)
        self.gps = GpsPairer(self.cfg["gps_pair_wait"])
        self.events: list[str] = []
        self.reset()

    def reset(self) -> None:
        self.state = WAITING
        self._first_mag = None
        self._t_first = None
        self._moving = False
        self._fix = None
        self.gps = GpsPairer(self.cfg["gps_pair_wait"])
        self.delay_est.reset()

    @property
    def started(self) -> bool:
        return self.state == RUNNING

    def push_imu(self, t: float, gyro, accel) -> bool:
        core = self.core
        if self.state != RUNNING:
            if not (math.isfinite(t) and H.within(H.MAX_GYRO, *gyro) and H.within(H.MAX_ACCEL, *accel)):
                return core.health.reject("imu", H.NAN)
            if self._t_first is None:
                self._t_first = t
            if _norm3(gyro) > 0.1 or abs(_norm3(accel) - G0) > 1.0:
                self._moving = True
            if self._first_mag is None and t - self._t_first < self.cfg["mag_wait"]:
                return False
            r0 = v0 = None
            if self._moving and self.cfg["start_at_first_fix"]:
                if self._fix is None and t - self._t_first < self.cfg["mag_wait"] + 5.0:
                    return False
                if self._fix is not None:
                    r0, v0 = self._fix
            q0, (phi, theta, psi) = initial_attitude(accel, self._first_mag, core.params["mag_declination_deg"])
            core.reset(r0=r0, v0=v0, q0=q0, t0=t)
            self.state = RUNNING
            self.events.append(f"EKF started: roll {math.degrees(phi):.1f}, pitch {math.degrees(theta):.1f}, "
                               f"heading {math.degrees(psi):.1f} deg (NED)"
                               + ("" if r0 is None else " at the first GPS fix"))
            return False
        if not core.predict(t, gyro, accel):
            return False
        if self.cfg["use_vision"] and self.delay_est.p["enabled"]:
            self.delay_est.push_imu(t, accel, gyro, core.gyro_bias)
        if self.gps.waiting:
            self._fuse(self.gps.poll(t))
        return True

    def _fuse(self, ready) -> None:
        for (t, lat, lon, alt, h_acc, v_acc), v in ready:
            self.core.update_gps(t, lat, lon, alt, v_ned=v, h_acc_m=h_acc, v_acc_m=v_acc)

    def _note_fix(self, lat, lon, alt, v) -> None:
        from quad_common.geodesy import geodetic_to_ned
        try:
            r = np.asarray(geodetic_to_ned(lat, lon, alt, self.core.origin), dtype=float)
        except (ValueError, ArithmeticError):
            return
        if np.all(np.isfinite(r)) and np.all(np.abs(r) < 1e7):
            vv = None if v is None else np.asarray(v, dtype=float)
            if vv is not None and not (np.all(np.isfinite(vv)) and np.all(np.abs(vv) < 1e3)):
                vv = None
            self._fix = (r, vv)

    def push_gps_fix(self, t_capture, lat, lon, alt, h_acc=None, v_acc=None) -> None:
        """A position fix alone (NavSatFix); its velocity may follow (push_gps_vel)."""
        if not self.started:
            self._note_fix(lat, lon, alt, None)
            return
        self._fuse(self.gps.offer_fix((t_capture, lat, lon, alt, h_acc, v_acc), self.core.t))

    def push_gps_vel(self, t_capture, v_ned) -> None:
        if self.started:
            self._fuse(self.gps.offer_vel(t_capture, v_ned))

    def push_gps(self, s: GpsSample) -> None:
        """A fix with its velocity (one epoch, fused jointly)."""
        if not self.started:
            self._note_fix(s.lat_deg, s.lon_deg, s.alt_m, s.v_ned)
            return
        self.core.update_gps(s.t_capture, s.lat_deg, s.lon_deg, s.alt_m, v_ned=s.v_ned, h_acc_m=s.h_acc_m,
                             v_acc_m=s.v_acc_m)

    def push_baro(self, t, pressure_pa) -> None:
        if self.started:
            self.core.update_baro(t, pressure_pa)

    def push_mag(self, t, field_b) -> None:
        if self.started:
            self.core.update_mag(t, field_b)
        elif self._first_mag is None and H.within(H.MAX_FIELD, *field_b):
            self._first_mag = np.asarray(field_b, dtype=float)

    def push_vision(self, t_stamp, r) -> float:
        """A vision fix stamped ``t_stamp``: fused at the stamp minus the vision delay in use; returns that
        capture time (:meth:`capture_time`)."""
        if self.started and self.cfg["use_vision"]:
            self.delay_est.push_vision(t_stamp, r)
            t_cap = self.capture_time(t_stamp)
            self.core.update_vision(t_cap, r)
            return t_cap
        return self.capture_time(t_stamp)

    def capture_time(self, t_stamp: float) -> float:
        """The capture time of a vision sample stamped ``t_stamp``: the stamp minus the vision delay in use
        (the stamp itself without ``use_vision``), for the heading of the same sample."""
        return t_stamp - self.delay_est.delay if self.cfg["use_vision"] else t_stamp

    def stds(self) -> tuple[float, float]:
        P = self.core.P
        return (math.sqrt(max(P[0, 0], P[1, 1], P[2, 2], 0.0)), math.sqrt(max(P[3, 3], P[4, 4], P[5, 5], 0.0)))

    def status(self) -> dict:
        c = self.core
        if self.started:
            c.refresh_health()
        return {"state": self.state, "health": c.health.status if self.started else H.FAILED,
                "reason": c.health.reason, "pos_std": self.stds()[0] if self.started else math.nan,
                "counts": c.health.msg_counts(), "gps_paired": self.gps.paired, "gps_alone": self.gps.alone,
                **(self.delay_est.status() if self.cfg["use_vision"] else {})}

    def take_events(self) -> list[str]:
        ev, self.events = self.events, []
        return ev


# ============================================================================ navigation
_WORST = {H.OK: 0, H.DEGRADED: 1, H.COASTING: 2, H.FAILED: 3}


class Navigation:
    """AHRS + delayed-vision observer (``vicon``, ``webcam``) or AHRS + EKF (``gps``), wired as the topics
    wire the estimator nodes (module docstring).

    ``push(sample)`` for :class:`~quad_common.types.ImuSample`, ``VisionSample``, ``GpsSample``,
    ``BaroSample``, ``MagSample``; ``estimate(t=None) -> NavEstimate``; ``reset()``; ``status()``;
    ``set_vision_delay(d)``. ``vehicle`` is accepted for the flight-core signature (the estimators need
    no vehicle parameters). ``resume``: in-air restart records per node ``{"ahrs": {...},
    "position_observer": {...}}``.
    """

    def __init__(self, vehicle=None, params: dict | None = None, profile: str = "vicon",
                 resume: dict | None = None):
        if profile not in NAV_PROFILES:
            raise ParamError(f"navigation profile must be one of {list(NAV_PROFILES)}, got {profile!r}")
        self.vehicle = vehicle
        self.profile = profile
        params = params or {}
        resume = resume or {}
        ap = dict(params.get("ahrs", {}))
        ap.setdefault("vision_profile", profile if profile in VISION_PROFILES else "none")
        self.attitude = AttitudeEstimation(ap, resume=resume.get("ahrs"))
        if profile == "gps":
            self.position = None
            self.gps = GpsNavigation(params.get("ekf", {}))
        else:
            self.position = PositionEstimation(params.get("position_observer", {}), profile,
                                               resume=resume.get("position_observer"))
            self.gps = None
        self._imu = None
        self._t = math.nan

    def reset(self) -> None:
        """Back to the start-up state of every core (calibration or alignment follows)."""
        self.attitude.reset()
        if self.position is not None:
            self.position.reset()
        if self.gps is not None:
            self.gps.reset()
        self._imu = None
        self._t = math.nan

    def set_vision_delay(self, delay_s: float | None) -> None:
        """Runtime vision latency for the observer (PositionEstimation.set_vision_delay)."""
        if self.position is not None:
            self.position.set_vision_delay(delay_s)

    # ------------------------------------------------------------------ inputs
    def push(self, s) -> None:
        """Route one sensor record to the cores (the hot path: ImuSample at the IMU rate)."""
        if type(s) is ImuSample:
            self._push_imu(s)
        elif type(s) is VisionSample:
            # one capture time for the sample's position and heading: the stamp minus the vision delay in
            # use (the observer's or the EKF's estimate, vision_delay), as the position is fused
            t_cap = s.t_capture
            if self.position is not None:
                t_cap = self.position.push_vision(s.t_capture, s.r, s.t_delivery)
            elif self.gps is not None:
                t_cap = self.gps.push_vision(s.t_capture, s.r)
            self.attitude.push_vision(t_cap, s.r, s.yaw)
        elif type(s) is GpsSample:
            if self.gps is not None:
                self.gps.push_gps(s)
        elif type(s) is MagSample:
            self.attitude.push_mag(s.t, s.field_b)
            if self.gps is not None:
                self.gps.push_mag(s.t, s.field_b)
        elif type(s) is BaroSample:
            if self.gps is not None:
                self.gps.push_baro(s.t, s.pressure_pa)
        else:
            raise TypeError(f"Navigation.push: unknown sample type {type(s).__name__}")

    def _push_imu(self, s: ImuSample) -> None:
        t, gyro, accel = s.t, s.gyro, s.accel
        self._imu = s
        self._t = t
        att = self.attitude
        out = att.push_imu(t, gyro, accel)
        pos = self.position
        if pos is not None:
            if out:
                pos.set_attitude(att.t, att.q, att.omega, att.f_out)
            if pos.push_imu(t, gyro, accel):
                core = pos.core
                att.set_accel_world(t, core.accel_world_if_aided, core.accel_world_bandwidth)
            else:
                att.set_accel_world(t, None)
        else:
            g = self.gps
            if g.push_imu(t, gyro, accel):
                att.set_accel_world(t, g.core.accel_world)

    # ------------------------------------------------------------------ outputs
    def estimate(self, t: float | None = None) -> NavEstimate:
        """The current estimate (at the newest IMU time; ``t`` only stamps it)."""
        att = self.attitude
        ao = att.output()
        tt = self._t if t is None else float(t)
        if self.position is not None:
            pos = self.position
            valid = pos.valid and att.started
            if valid:
                ps, vs = pos.stds()
                r, v = pos.r, pos.v
                a_w = pos.accel_world_if_aided
                health = pos.core.health.status
            else:
                ps = vs = math.inf
                r, v = (pos.r, pos.v) if pos.started else (np.zeros(3), np.zeros(3))
                a_w = None
                health = H.FAILED
            q = ao.q
        else:
            g = self.gps
            valid = g.started
            if valid:
                ps, vs = g.stds()
                health = g.core.health.status
            else:
                ps = vs = math.inf
                health = H.FAILED
            r, v = g.core.r, g.core.v
            q = g.core.q
            a_w = np.asarray(g.core.accel_world) if valid else None
            if valid and self._imu is not None:      # what the ekf node publishes: its own bias, the raw accel
                ao.omega = np.asarray(self._imu.gyro, dtype=float) - g.core.gyro_bias
                ao.f_b = np.asarray(self._imu.accel, dtype=float)
        if att.started:
            ah = att.core.health.status
            if _WORST[ah] > _WORST[health] and valid:
                health = H.DEGRADED if ah != H.FAILED else H.FAILED
        nav = NavState(r=np.asarray(r, dtype=float), v=np.asarray(v, dtype=float), q=np.asarray(q, dtype=float),
                       omega=np.asarray(ao.omega, dtype=float), f_b=np.asarray(ao.f_b, dtype=float),
                       t=tt if math.isfinite(tt) else 0.0)
        return NavEstimate(nav, ps, vs, ao, valid, health, None if a_w is None else np.asarray(a_w, dtype=float),
                           {"attitude": att.state,
                            "position": self.position.state if self.position is not None else self.gps.state})

    def status(self) -> dict:
        out = {"profile": self.profile, "attitude": self.attitude.status()}
        if self.position is not None:
            out["position"] = self.position.status()
        else:
            out["gps"] = self.gps.status()
        return out

    def take_events(self) -> list[str]:
        ev = self.attitude.take_events()
        ev += (self.position or self.gps).take_events()
        return ev


__all__ = ["Navigation", "NavEstimate", "AttitudeOutput", "AttitudeEstimation", "PositionEstimation",
           "GpsNavigation", "ATTITUDE_PARAMS", "POSITION_PARAMS", "GPS_NAV_PARAMS", "NAV_PROFILES", "split_params",
           "WAITING", "RUNNING", "REALIGNING"]
