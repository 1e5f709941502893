"""Thin-node base shared by every executable: parameters from specs, counted rejections,
diagnostics, QoS profiles and a `main` that turns bad parameters into a clear exit.

Nodes stay thin: they declare their core's ParamSpecs (plus the shared ``vehicle.*``
specs), convert messages at the boundary (``quad_common.msg_conv``) and call the core.

Header checks on every subscription: before a callback of a ``QuadNode`` subscription sees a
message with a ``std_msgs/Header``, the node rejects (``reject(topic, reason)``, visible in
/diagnostics as ``rejected.<topic>:<reason>``)

* a frame id that contradicts the topic's frame (``msg_conv.frame_error``, the one frame table;
  an empty frame id is accepted and counted as ``frame_unset.<topic>``), and
* a stamp the node cannot use (``timeutil.StampGuard``, one guard per node: far in the future,
  far in the past, out of order, duplicate; goals and trajectories are exempt).

A message is "accepted" (it moves the node's time) only if its callback counted no rejection.
``create_subscription(..., header_checks=False)`` opts a subscription out.
"""
from __future__ import annotations

import functools
import gc
import math
import os
import signal
import sys
from typing import Iterable

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)

from . import cdr, msg_conv
from .intra_process import bus as _bus
from .params import ParamError, ParamSpec
from .ros_params import declare_specs, report_unknown_overrides
from .timeutil import StampGuard, copy_stamp, stamp_checked
from .vehicle import VEHICLE_PARAMS, VehicleParams

#: subscriptions decode, and the hot publishers encode, with quad_common.cdr (QUAD_FAST_CDR=0: rclpy's
#: own deserialization and serialization, for comparison)
FAST_CDR = os.environ.get("QUAD_FAST_CDR", "1") != "0"


def new_message(msg_cls):
    """The message a high-rate publisher fills and sends with ``pub.publish(msg)``: a ``quad_common.cdr``
    writable (the msg_conv fillers write into it unchanged; it is published as its CDR bytes, or, to a
    reader composed in the same process, as a snapshot view), or the real message with QUAD_FAST_CDR=0 or
    for a type without an encoder."""
    return cdr.writable(msg_cls, fast=FAST_CDR)


class WirePublisher:
    """What ``QuadNode.create_publisher`` returns for a message type with a writable outside the
    intra-process bus: ``publish`` takes a writable (and sends its bytes, ``cdr.wire``) as well as a
    message or bytes; everything else is the rclpy publisher's."""

    __slots__ = ("_pub",)

    def __init__(self, pub):
        self._pub = pub

    def publish(self, msg) -> None:
        self._pub.publish(cdr.wire(msg))

    def __getattr__(self, name):
        return getattr(self._pub, name)


def _reliable(depth: int, durability=DurabilityPolicy.VOLATILE) -> QoSProfile:
    """Reliable keep-last ``depth``: the one shape of every profile below."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=durability)


#: sample streams where every message counts: reliable, keep the last few. For the raw IMU (the rate
#: loop answers every sample, the AHRS integrates every gyro sample), rotor commands at the simulator,
#: vision and GPS fixes (buffered against their delay), and every publisher of the stack.
QOS_CONTROL = _reliable(10)
#: subscriptions to *state* (estimate, attitude, acceleration, reference, inner command), where the newest
#: message supersedes all older ones: a reader that falls behind skips to the freshest instead of working
#: through a backlog. Measured (bench/ros_loop.py, real time): with depth 10 on these the outer
#: chain fell 50-100 ms behind the IMU under load (up to 10 queued messages per hop, four hops), the rate
#: loop's supervisor saw a stale inner command and landed the vehicle; with depth 1 it flies. Compatible
#: with the depth-10 publishers; in lockstep at most one message per topic is in flight, so nothing changes.
QOS_LATEST = _reliable(1)
#: the raw-IMU queue of the nodes that read every sample (rate loop, AHRS): 10 (``QOS_CONTROL``) keeps every
#: sample, as lockstep needs (the simulator runs ahead of the AHRS by up to its lag bound); 1 reads the
#: newest, as real time wants: a loop that stalled answers the newest sample instead of working through a
#: backlog (both integrate a gap with the stamps' dt). Measured (bench/ros_loop.py, composed):
#: with 10, a short stall left the container 4-10 ms behind the IMU for the rest of the window (it never
#: caught up at ~85 % load); ``quad_bringup.stack`` sets 1 for composed nodes in real time (separate
#: processes keep up with 10: 1000 Hz answered, against 937 Hz with 1).
IMU_QUEUE_PARAMS = [ParamSpec("imu_queue_depth", 10, "raw-IMU subscription queue depth: 10 keeps every sample "
                             "(lockstep), 1 reads the newest (real time: no backlog after a stall)", 1, 10)]


#: /tf_static: reliable, transient local (a late reader gets the mountings), as tf2's static broadcaster
QOS_TF_STATIC = _reliable(100, DurabilityPolicy.TRANSIENT_LOCAL)
#: /tf: reliable keep-last 100, as tf2's listener
QOS_TF = _reliable(100)


def tf_message(cls, edges, t: float):
    """A tf2_msgs/TFMessage of [(parent, child, quad_common.tf_tree.Transform)] stamped ``t``."""
    from geometry_msgs.msg import TransformStamped

    from .timeutil import fill_stamp
    msg = cls()
    for parent, child, tf in edges:
        ts = TransformStamped()
        fill_stamp(ts.header.stamp, t)
        ts.header.frame_id, ts.child_frame_id = parent, child
        ts.transform.translation.x, ts.transform.translation.y, ts.transform.translation.z = map(float, tf.t)
        r = ts.transform.rotation
        r.w, r.x, r.y, r.z = map(float, tf.q)
        msg.transforms.append(ts)
    return msg


def sample_qos(depth: int) -> QoSProfile:
    """``QOS_CONTROL`` with the queue ``depth`` (``IMU_QUEUE_PARAMS``)."""
    return QOS_CONTROL if depth == QOS_CONTROL.depth else _reliable(int(depth))


#: latched state (e.g. the last goal, armed state)
QOS_LATCHED = _reliable(1, DurabilityPolicy.TRANSIENT_LOCAL)


def _destroy_on_failed_init(init):
    """Wrap a node class's ``__init__``: a constructor that raises (a ``ParamError`` for a bad
    parameter, typically) destroys the half-built node before the exception propagates. Left to the
    garbage collector, its rcl handles outlive ``rclpy.shutdown()`` and the DDS participant of the
    shut-down context with them; measured: a parameter sweep building nodes in one process hung
    inside the collector on such a node (100 % CPU, 30 min)."""
    @functools.wraps(init)
    def guarded(self, *args, **kwargs):
        try:
            init(self, *args, **kwargs)
        except BaseException:
            if not getattr(self, "_quad_failed_init", False):
                self._quad_failed_init = True
                try:
                    Node.destroy_node(self)
                except Exception:  # noqa: BLE001 - Node.__init__ itself may have failed half-way
                    pass
            raise
    return guarded


class QuadNode(Node):
    """Node with declared, ranged parameters, rejection counters and /diagnostics.

    A constructor that raises (this class's or a subclass's) destroys the half-built node first
    (:func:`_destroy_on_failed_init`)."""

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "__init__" in cls.__dict__:
            cls.__init__ = _destroy_on_failed_init(cls.__dict__["__init__"])

    #: this node publishes /clock (the simulator): composed with sim-time nodes, it sets their clocks
    #: directly (:func:`share_sim_clock`, :meth:`publish_clock`)
    publishes_clock = False
    _clock_sink = None

    def __init__(self, name: str, specs: Iterable[ParamSpec] = (), *, blocks=None, vehicle: bool = True,
                 diagnostics_period: float = 1.0, **kw):
        """``specs``: the node's own parameters (``self.cfg``); ``blocks``: {prefix: specs} of core
        blocks declared as ``prefix.name`` (``self.blocks[prefix]``), or a callable(cfg) -> such a
        dict when the blocks depend on the node's own parameters (e.g. the chosen design)."""
        super().__init__(name, **kw)
        self.cfg = declare_specs(self, specs, on_change=self.on_param_change)
        if callable(blocks):
            blocks = blocks(self.cfg)
        self.blocks = {pre: declare_specs(self, bs, prefix=pre + ".",
                                          on_change=lambda n, v, pre=pre: self.on_param_change(f"{pre}.{n}", v),
                                          check_change=lambda n, v, pre=pre: self.check_param_change(pre, n, v))
                       for pre, bs in (blocks or {}).items()}
        self.vehicle: VehicleParams | None = None
        if vehicle:
            vals = declare_specs(self, VEHICLE_PARAMS, prefix="vehicle.")
            try:
                self.vehicle = VehicleParams.from_dict(vals, prefix="")
            except ValueError as e:
                raise ParamError(str(e)) from e
        self._init_frames()
        self.unknown_params = report_unknown_overrides(self, ignore_prefixes=() if vehicle else ("vehicle.",))
        self.rejected: dict[str, int] = {}
        self._n_rejected = 0
        self.frame_unset: dict[str, int] = {}
        self.frame_told: set = getattr(self, "frame_told", set())
        self.stamp_guard = getattr(self, "stamp_guard", None) or StampGuard()
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._diag_timer = self.create_timer(diagnostics_period, self._publish_diagnostics)

    # ---- frames (quad_common.sensor_frames) ----------------------------------
    def _init_frames(self) -> None:
        """The frame parameters (``FRAME_PARAMS``, read at start), the router of sensor inputs in their own
        frames, ``/tf_static`` in (when an input needs a transform) and out (mountings given by parameter)."""
        from .sensor_frames import FRAME_PARAMS, FrameRouter
        self.frames_cfg = declare_specs(self, FRAME_PARAMS)
        msg_conv.set_frame_names(self.frames_cfg["world_frame"], self.frames_cfg["body_frame"])
        self.frame_router = FrameRouter(self.frames_cfg)
        self._tf_static_pub = None
        self._tf_pub = None
        self._tf_last = -math.inf
        if not self.frame_router.needs_tf():
            return
        try:
            from tf2_msgs.msg import TFMessage
        except ImportError:            # no tf2_msgs in this install: parameters only
            self.get_logger().warn("tf2_msgs not available: sensor mountings from parameters only")
            return
        self.create_subscription(TFMessage, "/tf_static", self._on_tf_static, QOS_TF_STATIC, header_checks=False)
        mounts = self.frame_router.static_mounts()
        if mounts:
            self._tf_static_pub = self.create_publisher(TFMessage, "/tf_static", QOS_TF_STATIC)
            self._tf_static_pub.publish(tf_message(TFMessage, [(p, c, tf) for p, c, tf in mounts], self.now_s()))

    def _on_tf_static(self, msg) -> None:
        for ts in msg.transforms:
            r, tr = ts.transform.rotation, ts.transform.translation
            if not self.frame_router.add_transform(ts.header.frame_id, ts.child_frame_id, (r.w, r.x, r.y, r.z),
                                                   (tr.x, tr.y, tr.z), static=True):
                self.reject("/tf_static", f"invalid transform {ts.header.frame_id} -> {ts.child_frame_id}")

    def publish_tf(self, t: float, r_ned, q_ned_frd) -> None:
        """``world_frame -> body_frame`` on /tf from the node that owns the estimate, at ``tf_rate``
        (odometry semantics: the pose of the body in the world, ENU/FLU through quad_common.frames)."""
        rate = self.frames_cfg["tf_rate"]
        if rate <= 0.0 or t - self._tf_last < 1.0 / rate - 1e-6:      # (stamps on a grid: no drift to the next step)
            return
        if self._tf_pub is None:
            try:
                from tf2_msgs.msg import TFMessage
            except ImportError:
                self.frames_cfg["tf_rate"] = 0.0
                return
            self._tf_msg_cls = TFMessage
            self._tf_pub = self.create_publisher(TFMessage, "/tf", QOS_TF)
        from .frames import ned_to_enu_xyz, quat_ned_frd_to_enu_flu_wxyz
        from .tf_tree import Transform
        self._tf_last = t
        tf = Transform(quat_ned_frd_to_enu_flu_wxyz(q_ned_frd), ned_to_enu_xyz(r_ned), t)
        self._tf_pub.publish(tf_message(self._tf_msg_cls, [(self.frames_cfg["world_frame"],
                                                            self.frames_cfg["body_frame"], tf)], t))

    # ---- hooks -------------------------------------------------------------
    def on_param_change(self, name: str, value) -> None:
        """Called after a validated run-time parameter change (override in nodes that support it)."""

    def check_param_change(self, block: str, name: str, value) -> None:
        """Raise ParamError/ValueError to refuse a run-time change of ``block.name`` (override)."""

    def diagnostics(self) -> dict:
        """Extra key/values for /diagnostics (override)."""
        return {}

    # ---- header checks -----------------------------------------------------
    def create_subscription(self, msg_type, topic, callback, qos_profile, *, header_checks: bool = True,
                            urgent: bool = False, **kw):
        """``Node.create_subscription`` with the header checks of the module docstring in front of
        ``callback`` (for message types with a ``header``; ``header_checks=False`` or ``raw=True``: none).
        ``urgent``: composed with other nodes, this subscription's messages overtake the process's queued
        deliveries (``quad_common.intra_process``); alone in its process it changes nothing."""
        stamped = "header" in msg_type.get_fields_and_field_types()
        if header_checks and not kw.get("raw", False) and stamped:
            callback = self._checked_callback(msg_type, topic, callback)
        view_callback = None
        if not kw.get("raw", False) and FAST_CDR and stamped:
            # raw subscription + generated decoder (quad_common.cdr): the callback gets a read-only view
            # with the message's attribute paths, 10-15x cheaper than rclpy's deserialization. Only for
            # the stamped data topics of our callbacks: rclpy's own subscriptions (/clock, parameter
            # events) need real messages
            decode = cdr.decoder_for(msg_type)
            if decode is not None:
                view_callback = inner = callback

                def callback(data, inner=inner, decode=decode):
                    inner(decode(data))
                kw["raw"] = True
        b = _bus()
        if b.enabled:
            if stamped and b.carries(qos_profile):
                return b.add_subscription(self, msg_type, topic, callback, qos_profile, kw, urgent=urgent,
                                          view_callback=view_callback)
            callback = b.scoped(callback, self)
        return super().create_subscription(msg_type, topic, callback, qos_profile, **kw)

    def dds_subscription(self, msg_type, topic, callback, qos_profile, **kw):
        """rclpy's own ``create_subscription`` (the intra-process bus opens its DDS readers with it)."""
        return super().create_subscription(msg_type, topic, callback, qos_profile, **kw)

    def create_publisher(self, msg_type, topic, qos_profile, **kw):
        """``Node.create_publisher``; in a composed process a publisher on the intra-process bus
        (``quad_common.intra_process``) that writes to DDS only while a DDS reader is matched (its matched
        events; without them, always)."""
        b = _bus()
        if not b.carried(msg_type, qos_profile):
            pub = super().create_publisher(msg_type, topic, qos_profile, **kw)
            return WirePublisher(pub) if cdr.writable_class(msg_type) is not None else pub
        from rclpy.event_handler import PublisherEventCallbacks, UnsupportedEventTypeError
        made = []                    # the LocalPublisher, once it exists, for the matched events
        track = "event_callbacks" not in kw and os.environ.get("QUAD_DDS_SKIP", "1") != "0"
        if track:
            kw["event_callbacks"] = PublisherEventCallbacks(
                matched=lambda info: made[0].on_matched(info) if made else None)
        try:
            pub = super().create_publisher(msg_type, topic, qos_profile, **kw)
        except UnsupportedEventTypeError:          # no matched events here: write to DDS always
            track = False
            del kw["event_callbacks"]
            pub = super().create_publisher(msg_type, topic, qos_profile, **kw)
        lp = b.add_publisher(self, pub, msg_type, qos_profile)
        if track:
            made.append(lp)
            lp.track_readers()
        return lp

    def create_service(self, srv_type, srv_name, callback, **kw):
        """``Node.create_service``; in a composed process what the callback publishes is delivered after it."""
        b = _bus()
        if b.enabled:
            callback = b.scoped(callback, self)
        return super().create_service(srv_type, srv_name, callback, **kw)

    def create_timer(self, timer_period_sec, callback, *args, **kw):
        """``Node.create_timer``; in a composed process what the callback publishes is delivered after it."""
        b = _bus()
        if b.enabled:
            callback = b.scoped(callback, self)
        return super().create_timer(timer_period_sec, callback, *args, **kw)

    @staticmethod
    def has_readers(pub) -> bool:
        """Whether anyone reads ``pub``'s topic (a DDS reader anywhere, or a reader in this process on the
        intra-process bus): a message for nobody need not be built. A composed publisher that counts its
        DDS readers (matched events) answers from that count; else DDS is asked (1 µs)."""
        local = getattr(pub, "has_local_readers", None)
        if local is not None and local():
            return True
        n = getattr(pub, "readers", None)
        return n > 0 if n is not None else pub.get_subscription_count() > 0

    def deliver_now(self) -> None:
        """Composed with other nodes: deliver what this callback has published so far now, not after it
        returns (``IntraProcessBus.flush``). Only for a callback that may be re-entered by what it causes
        (the simulator's real-time catch-up, whose rotor-command callback only stores the command)."""
        b = _bus()
        if b.enabled:
            b.flush()

    def publish_clock(self, pub, msg) -> None:
        """Publish a rosgraph_msgs/Clock (``msg``: a writable or the message) on ``pub`` for every reader
        over DDS, and, composed with sim-time nodes (:func:`share_sim_clock`), set their clocks now."""
        pub.publish(cdr.wire(msg))
        if self._clock_sink is not None:
            self._clock_sink(msg)

    def _checked_callback(self, msg_type, topic: str, callback):
        if getattr(self, "stamp_guard", None) is None:       # subscriptions made inside Node.__init__
            self.stamp_guard = StampGuard()
        guard = self.stamp_guard
        frames = msg_conv.frames_for(msg_type)
        key = msg_conv.type_key(msg_type)
        from .sensor_frames import FrameRouter, apply_route
        router = getattr(self, "frame_router", None) or FrameRouter()
        if getattr(self, "frame_told", None) is None:
            self.frame_told = set()
        stamps = stamp_checked(topic)
        reject, take_reason = self.reject, msg_conv.take_reason

        def checked(msg):
            take_reason()                      # no stale reader reason from an earlier message
            h = msg.header
            if frames is not None:
                if h.frame_id:
                    why = msg_conv.frame_error(msg, frames)
                    if why is not None:
                        route = router.route(key, h.frame_id)
                        if route is None:
                            told = self.frame_told
                            if (topic, h.frame_id) not in told:       # the remedy once, then counted
                                told.add((topic, h.frame_id))
                                self.get_logger().warn(f"rejecting {topic}: {router.why(key, h.frame_id, topic)}")
                            reject(topic, why)
                            return
                        if route.pending:                 # configured frame, its transform not yet known
                            told = self.frame_told
                            if (topic, h.frame_id, "pending") not in told:
                                told.add((topic, h.frame_id, "pending"))
                                self.get_logger().warn(f"holding {topic} back: {router.why_pending(key, h.frame_id)}")
                            # counted (/diagnostics), not logged per 100 samples: the line above says it all
                            k = f"{topic}:waiting for transform"
                            self.rejected[k] = self.rejected.get(k, 0) + 1
                            self._n_rejected += 1
                            return
                        msg = apply_route(msg, route, h.stamp.sec + h.stamp.nanosec * 1e-9)
                        h = msg.header
                else:
                    self.frame_unset[topic] = self.frame_unset.get(topic, 0) + 1
            if not stamps:
                callback(msg)
                return
            st = h.stamp
            t = st.sec + st.nanosec * 1e-9
            why = guard.check(topic, t)
            if why is not None:
                reject(topic, why)
                return
            n0 = self._n_rejected
            callback(msg)
            if self._n_rejected == n0:
                guard.accept(topic, t)
        return checked

    # ---- helpers -----------------------------------------------------------
    def open_resume_record(self, what: str, fields):
        """In-air restart (quad_common.resume): the node's record from its ``resume_file`` /
        ``resume_max_age`` parameters (declare ``RESUME_PARAMS``) as ``self.resume``; returns the fresh record
        of a predecessor (logged with ``what`` it resumes) or None. While enabled, ``fields()`` (a dict, or
        None while there is nothing to record yet) is written by a wall-clock timer at ``RESUME_WRITE_HZ``,
        not from the control callbacks (file I/O); :meth:`write_resume_record` writes at once. A clean stop
        marks the record stopped."""
        from rclpy.clock import Clock, ClockType

        from .resume import RESUME_WRITE_HZ, ResumeRecord

        self.resume = ResumeRecord(self.cfg["resume_file"], self.cfg["resume_max_age"])
        self._resume_fields = fields
        rec, age = self.resume.read_fresh()
        if rec is not None:
            self.get_logger().warn(f"resume record {self.resume.path} ({age:.2f} s old): in-air restart, {what}")
        if self.resume.enabled:
            self.create_timer(1.0 / RESUME_WRITE_HZ, self.write_resume_record,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        return rec

    def write_resume_record(self) -> None:
        f = self._resume_fields() if self.resume.enabled else None
        if f is not None and self.resume.write(**f):
            self.reject("resume_file", "not writable")

    def destroy_node(self):
        if getattr(self, "resume", None) is not None:
            self.resume.stopped()            # a clean stop is not a crash: nothing to resume
        return super().destroy_node()

    def reject(self, what: str, reason: str) -> None:
        """Count and (throttled) log a rejected message. When a ``msg_conv`` reader refused the message
        in this callback, its precise reason (out of range, wrong frame_id, ...) replaces ``reason``."""
        reason = msg_conv.take_reason() or reason
        self._n_rejected = getattr(self, "_n_rejected", 0) + 1
        key = f"{what}:{reason}"
        n = self.rejected.get(key, 0) + 1
        self.rejected[key] = n
        if n == 1 or n % 100 == 0:
            self.get_logger().warn(f"rejected {what} ({reason}), {n} so far")

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())

    def now_s(self) -> float:
        """The node's clock (ROS time: /clock when on simulated time) in seconds. Reads the clock's handle
        without building an rclpy ``Time`` (1.5 instead of 4-8.6 µs; the position loop asks three times
        per estimate); through ``now()`` if this rclpy has no ``Clock.handle``."""
        h = getattr(self.get_clock(), "handle", None)
        if h is None:
            return self.get_clock().now().nanoseconds * 1e-9
        with h:
            return h.get_now().nanoseconds * 1e-9

    def _publish_diagnostics(self) -> None:
        st = DiagnosticStatus()
        st.name = self.get_fully_qualified_name()
        st.hardware_id = "quad"
        extra = self.diagnostics()
        level = extra.pop("_level", DiagnosticStatus.OK)
        st.level = bytes([level]) if isinstance(level, int) else level
        st.message = extra.pop("_message", "ok")
        values = {"rejected_total": self.rejected_total, **{f"rejected.{k}": v for k, v in self.rejected.items()},
                  **{f"frame_unset.{k}": v for k, v in self.frame_unset.items()}, **extra}
        if self.stamp_guard.jumps:
            values["stamp_jumps"] = self.stamp_guard.jumps
        st.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [st]
        self._diag_pub.publish(arr)


QuadNode.__init__ = _destroy_on_failed_init(QuadNode.__init__)


_STOP = False


def _request_stop(*_):
    global _STOP
    _STOP = True


def spin(*nodes: Node) -> None:
    """Spin ``nodes`` (one, or several composed in one process, see ``quad_bringup.container``) until
    shutdown with rclpy's EventsExecutor (measured here: 1.5x the lockstep rate of the
    SingleThreadedExecutor). Its spin() hangs with these wheels (see the notes), so the loop calls
    ``spin_until_future_complete`` on a future that never completes, with a 0.1 s timeout: the executor
    then dispatches events in its C++ loop for 0.1 s per call instead of returning to Python after each
    one as ``spin_once`` does (bench/ros_loop.py: IMU->rotor p50 1.1 vs 2.2 ms and p99 6.7 vs
    10.0 ms, 999 vs 993 Hz; the composed stack keeps up in real time only this way). QUAD_SPIN=once
    selects the spin_once loop, QUAD_EXECUTOR=single the SingleThreadedExecutor."""
    node = nodes[0]
    kind = os.environ.get("QUAD_EXECUTOR", "events")
    if kind == "events":
        from rclpy.experimental import EventsExecutor
        ex = EventsExecutor(context=node.context)
    else:
        ex = rclpy.executors.SingleThreadedExecutor(context=node.context)
    for n in nodes:
        ex.add_node(n)
    future = kind == "events" and os.environ.get("QUAD_SPIN", "future") != "once"
    from rclpy.task import Future
    b = _bus()
    try:
        while rclpy.ok(context=node.context) and not _STOP:
            try:
                if future:
                    # returns after 0.1 s, or at once when the intra-process bus cut a long drain
                    b.wake = Future()
                    ex.spin_until_future_complete(b.wake, timeout_sec=0.1)
                else:
                    ex.spin_once(timeout_sec=0.1)
                while b.cut_pending():
                    # a cut drain (the simulator composed with the stack, in lockstep): first everything
                    # else the executor has ready (services, timers, DDS readers), until a turn runs
                    # nothing, then the drain goes on (here, until it is cut again or done)
                    for _ in range(1000):
                        n = b.ran
                        ex.spin_once(timeout_sec=0.0)
                        if b.ran == n:
                            break
                    b.resume()
            except (rclpy.executors.ExternalShutdownException, rclpy._rclpy_pybind11.RCLError):
                if rclpy.ok(context=node.context) and not _STOP:
                    raise
                break
            except Exception as e:  # noqa: BLE001 - a bad callback must not take the node down
                callback_failed(node, e)
    finally:
        for n in nodes:
            try:
                ex.remove_node(n)
            except Exception:  # noqa: BLE001 - context may already be gone
                pass


def callback_failed(node, e: Exception) -> None:
    """Count (``rejected["callback:exception"]``) and log, throttled, a callback that raised."""
    rej = getattr(node, "rejected", None)
    n = (rej.get("callback:exception", 0) if rej is not None else 0) + 1
    if rej is not None:
        rej["callback:exception"] = n
    if n == 1 or n % 100 == 0:
        node.get_logger().error(f"callback failed ({n} so far): {type(e).__name__}: {e}")
        if n == 1:
            import traceback
            traceback.print_exc()


def share_sim_clock(nodes) -> int:
    """Composed nodes on simulated time read ``/clock`` once: every node's ``TimeSource`` subscribes to it
    (100 Hz, a DDS delivery each, ~7 % of the composed stack's CPU), so the first node's time source
    drives the others' clocks (``TimeSource.attach_clock``, as rclpy does for a node's own clock) and
    theirs drop the subscription. Uses rclpy's ``Node._time_source`` / ``TimeSource._clock_sub``; if those
    are not there, nothing changes (``QUAD_SHARE_CLOCK=0``: not done). Measured (composed lockstep hover,
    alternating): RTF 0.825 / 0.841 with, 0.790 / 0.797 without.

    When the clock's publisher (a node with ``publishes_clock``, the simulator) is composed with them, the
    first node's subscription goes too: :meth:`QuadNode.publish_clock` sets every clock in the process
    before the publishing callback returns, so no member ever sees a message stamped ahead of its clock
    (over DDS, /clock waits in the executor's queue behind the direct messages, and the clocks fall behind
    the stamps). Returns the number of subscriptions dropped."""
    sim = [n for n in nodes if getattr(getattr(n, "_time_source", None), "ros_time_is_active", False)]
    source = next((n for n in nodes if getattr(n, "publishes_clock", False)), None)
    if len(sim) < (1 if source is not None else 2) or not all(hasattr(n._time_source, "_clock_sub") for n in sim):
        return 0
    lead = sim[0]._time_source
    dropped = 0
    for n in (sim if source is not None else sim[1:]):
        ts = n._time_source
        if ts._clock_sub is not None:
            n.destroy_subscription(ts._clock_sub)
            ts._clock_sub = None
            dropped += 1
        if ts is not lead:
            lead.attach_clock(n.get_clock())
    if source is not None:
        from rosgraph_msgs.msg import Clock
        held = Clock()             # rclpy's callback takes the real message; the source may send a writable

        def sink(msg, held=held, update=lead.clock_callback):
            copy_stamp(held.clock, msg.clock)
            update(held)
        source._clock_sink = sink
    return dropped


def run_node(factory, args=None) -> int:
    """Create the node, spin it, and exit cleanly on SIGINT/SIGTERM (rc 0) or bad parameters (rc 2)."""
    return run_nodes([factory], args)


def run_nodes(factories, args=None) -> int:
    """``run_node`` for several nodes in one process and one executor (``quad_bringup.container``):
    each factory is called in order after ``rclpy.init``; all are destroyed on the way out."""
    from rclpy.signals import SignalHandlerOptions

    # our own SIGINT/SIGTERM handling: leave the spin loop, then destroy the node and shut down in
    # order (rclpy's handler would invalidate the context under running callbacks)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGTERM, _request_stop)
    signal.signal(signal.SIGINT, _request_stop)
    nodes = []
    rc = 0
    b = _bus()
    if len(factories) > 1:
        # composed nodes hand each other their messages directly (quad_common.intra_process)
        b.enabled = os.environ.get("QUAD_INTRA_PROCESS", "1") != "0"
        b.on_error = callback_failed
    try:
        for factory in factories:
            nodes.append(factory())
        if b.enabled:
            b.log = nodes[0].get_logger().info
            b.finalize(nodes[0])
            if os.environ.get("QUAD_SHARE_CLOCK", "1") != "0":
                share_sim_clock(nodes)
        if os.environ.get("QUAD_CHECK_CONFIG") == "1":
            # configuration check: every parameter was declared and validated by the constructors; say so
            # and leave with rc 0 without running (a refused one has left with rc 2 above)
            print(f"[INFO] configuration valid: {', '.join(n.get_name() for n in nodes)}", file=sys.stderr,
                  flush=True)
            return 0
        if os.environ.get("QUAD_GC_FREEZE", "1") != "0":
            # everything built so far (modules, nodes, cores) lives to the end: move it out of the
            # collector's reach, so a full collection in flight walks only what the loops allocate
            gc.collect()
            gc.freeze()
        spin(*nodes)
    except ParamError as e:
        print(f"[ERROR] invalid parameter: {e}", file=sys.stderr, flush=True)
        rc = 2
    except KeyboardInterrupt:
        pass
    except rclpy.executors.ExternalShutdownException:
        pass
    finally:
        for node in nodes:
            b.remove_node(node)
        for node in nodes:
            try:
                node.destroy_node()
            except Exception:  # noqa: BLE001 - best effort at shutdown
                pass
        rclpy.try_shutdown()
    return rc
