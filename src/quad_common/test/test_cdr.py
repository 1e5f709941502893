"""quad_common.cdr: generated decoders against rclpy's serializer, for every message the stack reads."""
import math
import random

import pytest
from rclpy.serialization import serialize_message

from quad_common.cdr import decoder_for

TYPES = [
    ("sensor_msgs.msg", "Imu"), ("nav_msgs.msg", "Odometry"), ("geometry_msgs.msg", "PoseStamped"),
    ("geometry_msgs.msg", "AccelStamped"), ("geometry_msgs.msg", "TwistStamped"), ("sensor_msgs.msg", "NavSatFix"),
    ("sensor_msgs.msg", "MagneticField"), ("sensor_msgs.msg", "FluidPressure"), ("std_msgs.msg", "Bool"),
    ("geometry_msgs.msg", "Vector3Stamped"), ("quad_interfaces.msg", "RotorCommand"),
    ("quad_interfaces.msg", "InnerLoopCommand"), ("quad_interfaces.msg", "ReferenceState"),
    ("quad_interfaces.msg", "ControllerStatus"), ("quad_interfaces.msg", "EstimatorStatus"),
    ("quad_interfaces.msg", "NavigationState"),
]


def _cls(mod, name):
    import importlib
    return getattr(importlib.import_module(mod), name)


def _fill(msg, rng):
    """Random values in every field (strings of every length mod 8, so every alignment case occurs)."""
    import numpy as np
    for f, t in msg.get_fields_and_field_types().items():
        v = getattr(msg, f)
        if t in ("double", "float"):
            setattr(msg, f, rng.uniform(-1e3, 1e3) if t == "double" else float(np.float32(rng.uniform(-10, 10))))
        elif t == "boolean":
            setattr(msg, f, rng.random() < 0.5)
        elif t in ("uint8", "octet", "byte", "char"):
            setattr(msg, f, rng.randrange(0, 256) if t != "octet" else bytes([rng.randrange(256)]))
        elif t == "int8":
            setattr(msg, f, rng.randrange(-128, 128))
        elif t in ("uint16", "int16", "uint32", "int32", "uint64", "int64"):
            lo = 0 if t.startswith("u") else -(2 ** (int(t[-2:]) - 1) if t[-2:] != "16" else 2 ** 15)
            bits = int(t.lstrip("uint")) if t.lstrip("uint").isdigit() else 32
            hi = 2 ** bits - 1 if t.startswith("u") else 2 ** (bits - 1) - 1
            lo = 0 if t.startswith("u") else -(2 ** (bits - 1))
            setattr(msg, f, rng.randint(lo, hi))
        elif t.startswith("string"):
            setattr(msg, f, "".join(rng.choice("abc_/") for _ in range(rng.randrange(0, 17))))
        elif t.startswith("double[") or t.startswith("float["):
            n = len(v)
            setattr(msg, f, [rng.uniform(-5, 5) for _ in range(n)])
        elif t.startswith("sequence<double") or t.startswith("sequence<float"):
            setattr(msg, f, [rng.uniform(-5, 5) for _ in range(rng.randrange(0, 6))])
        elif t.startswith("sequence<string"):
            setattr(msg, f, ["x" * rng.randrange(0, 9) for _ in range(rng.randrange(0, 4))])
        elif hasattr(v, "get_fields_and_field_types"):
            _fill(v, rng)


def _compare(view, msg, path=""):
    for f, t in msg.get_fields_and_field_types().items():
        a, b = getattr(view, f), getattr(msg, f)
        if hasattr(b, "get_fields_and_field_types"):
            _compare(a, b, path + f + ".")
        elif t.startswith(("double[", "float[", "sequence<double", "sequence<float")):
            assert tuple(a) == tuple(float(x) for x in b), path + f
        elif t in ("double", "float"):
            assert a == b or (math.isnan(a) and math.isnan(b)), path + f
        elif t == "octet":
            assert bytes([a]) == b, path + f
        else:
            assert (list(a) if isinstance(a, tuple) else a) == (list(b) if not isinstance(b, (str, int, float, bool)) else b), path + f


@pytest.mark.parametrize("mod,name", TYPES)
def test_decoder_matches_rclpy(mod, name):
    cls = _cls(mod, name)
    dec = decoder_for(cls, fallback=False)      # the generated code itself: no silent fallback to rclpy
    if dec is None:
        pytest.skip(f"{name}: no fast decoder (unsupported field types); rclpy deserialization is used")
    rng = random.Random(7)
    for _ in range(40):
        m = cls()
        _fill(m, rng)
        b = serialize_message(m)
        v = dec(b)
        assert not isinstance(v, cls)
        _compare(v, m)


def test_hot_types_have_fast_decoders():
    for mod, name in TYPES[:11] + TYPES[11:13]:
        assert decoder_for(_cls(mod, name)) is not None, name


def test_truncated_bytes_fall_back_to_rclpy_and_raise_there():
    from sensor_msgs.msg import Imu
    dec = decoder_for(Imu)
    b = serialize_message(Imu())
    with pytest.raises(Exception):
        dec(b[:40])


def test_unsupported_type_has_no_decoder():
    from diagnostic_msgs.msg import DiagnosticArray     # array of messages
    assert decoder_for(DiagnosticArray) is None


def test_view_is_not_a_message():
    """A view must never be mistaken for the real message (it cannot be published)."""
    from sensor_msgs.msg import Imu
    v = decoder_for(Imu)(serialize_message(Imu()))
    assert not isinstance(v, Imu) and v.msg_type is Imu
    with pytest.raises(AttributeError):
        v.not_a_field = 1


# ---- encoding: writable messages ---------------------------------------------------------------
from quad_common import cdr  # noqa: E402


def _copy_into(w, msg):
    """Every field of a real message into a writable (arrays as lists, as the fillers write them)."""
    for f in msg.get_fields_and_field_types():
        v = getattr(msg, f)
        if hasattr(v, "get_fields_and_field_types"):
            _copy_into(getattr(w, f), v)
        elif isinstance(v, (str, bool, int, float)):
            setattr(w, f, v)
        else:
            setattr(w, f, [x for x in v])


@pytest.mark.parametrize("mod,name", TYPES)
def test_writable_encodes_what_rclpy_decodes(mod, name):
    """encode() of a writable holding random values is read back by rclpy as the same message, and by
    our decoder as well (every field, every string-length alignment case)."""
    cls = _cls(mod, name)
    if cdr.writable_class(cls) is None:
        pytest.skip(f"{name}: no encoder (unsupported field types); real messages are published")
    from rclpy.serialization import deserialize_message
    rng = random.Random(11)
    for _ in range(40):
        m = cls()
        _fill(m, rng)
        w = cdr.writable(cls)
        _copy_into(w, m)
        b = w.encode()
        assert isinstance(b, bytes)
        assert deserialize_message(b, cls) == m
        _compare(decoder_for(cls, fallback=False)(b), m)
        _compare(w.snapshot(), m)          # what the intra-process bus hands a reader: the same content


@pytest.mark.parametrize("mod,name", TYPES)
def test_writable_defaults_are_the_definitions(mod, name):
    cls = _cls(mod, name)
    if cdr.writable_class(cls) is None:
        pytest.skip(name)
    assert cdr.writable(cls).to_message() == cls()      # e.g. a Quaternion's w = 1


def test_hot_types_have_encoders_and_fillers_agree():
    """The msg_conv fillers write into a writable exactly what they write into a real message."""
    import numpy as np
    from nav_msgs.msg import Odometry
    from quad_interfaces.msg import InnerLoopCommand, ReferenceState, RotorCommand
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu
    from quad_common import msg_conv as C
    from quad_common.types import InnerCommand, RefState
    for t in (Imu, Odometry, RotorCommand, ReferenceState, InnerLoopCommand, Clock):
        assert cdr.writable_class(t) is not None, t.__name__
    g, a = np.array([0.1, -0.2, 0.3]), np.array([0.5, 0.1, -9.7])
    q = np.array([0.9, 0.1, -0.2, 0.3])
    q /= np.linalg.norm(q)
    ref = RefState()
    ref.r[:], ref.v[:], ref.a[:] = (1.0, 2.0, -3.0), (0.1, 0.2, 0.3), (0.0, 0.5, -0.5)
    cmd = InnerCommand()
    cases = [
        (Imu, lambda m: C.imu_to_msg(m, 12.3456789, g, a)),
        (Imu, lambda m: C.imu_to_msg(m, 1.5, g, a, q_ned_frd=q, att_cov=np.eye(3) * 1e-4)),
        (Odometry, lambda m: C.odom_to_msg(m, 7.25, a, g, q, g, pos_cov=np.eye(3) * 1e-4, vel_cov=np.eye(3) * 1e-3)),
        (ReferenceState, lambda m: C.ref_to_msg(m, ref, saturated=True)),
        (InnerLoopCommand, lambda m: C.inner_to_msg(m, cmd)),
    ]
    from rclpy.serialization import deserialize_message
    for t, fill in cases:
        w, r = cdr.writable(t), t()
        fill(w)
        fill(r)
        assert deserialize_message(cdr.wire(w), t) == r, t.__name__


def test_snapshot_is_a_copy_of_the_content_at_the_time():
    """A writable is filled again after it was published: the snapshot (nested parts and arrays too) keeps
    the values it had."""
    from quad_interfaces.msg import NavigationState
    from sensor_msgs.msg import Imu
    w = cdr.writable(Imu)
    w.header.stamp.sec, w.angular_velocity.x, w.orientation_covariance[0] = 5, 1.5, -1.0
    v = w.snapshot()
    w.header.stamp.sec, w.angular_velocity.x, w.orientation_covariance[0] = 6, 2.5, 0.25
    assert (v.header.stamp.sec, v.angular_velocity.x, v.orientation_covariance[0]) == (5, 1.5, -1.0)
    assert isinstance(v.orientation_covariance, tuple)
    n = cdr.writable(NavigationState)
    assert n.snapshot().orientation.w == 1.0 and n.snapshot() is not n.snapshot()


def test_wire_passes_real_messages_and_fast_false_gives_them():
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import Imu
    m = Imu()
    assert cdr.wire(m) is m
    assert type(cdr.writable(Imu, fast=False)) is Imu
    assert cdr.writable_class(DiagnosticArray) is None            # array of messages: unsupported
    assert type(cdr.writable(DiagnosticArray)) is DiagnosticArray


def test_writable_refuses_unknown_attributes_and_bad_values():
    """A typo in a filler must fail loudly, and so must a value the field cannot hold."""
    from quad_interfaces.msg import RotorCommand
    w = cdr.writable(RotorCommand)
    with pytest.raises(AttributeError):
        w.thrust_typo = 1.0
    w.n = [0.1, 0.2]                        # float64[4] given two values
    with pytest.raises(Exception):
        w.encode()


def test_writable_published_over_dds_arrives_as_the_message():
    """The bytes of a writable go through rclpy's publish(bytes) and Fast DDS and reach an ordinary
    (deserializing) subscriber as the message the filler wrote."""
    import time

    import numpy as np
    import rclpy
    from sensor_msgs.msg import Imu

    from quad_common import msg_conv as C
    from quad_common.node_base import QOS_CONTROL
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node("cdr_wire_test", context=ctx)
        got = []
        node.create_subscription(Imu, "cdr_wire_test/imu", got.append, QOS_CONTROL)
        pub = node.create_publisher(Imu, "cdr_wire_test/imu", QOS_CONTROL)
        w, ref = cdr.writable(Imu), Imu()
        for m in (w, ref):
            C.imu_to_msg(m, 3.25, np.array([0.1, 0.2, 0.3]), np.array([0.0, 0.0, -9.81]))
        ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        end = time.monotonic() + 10.0
        while not got and time.monotonic() < end:
            pub.publish(cdr.wire(w))
            ex.spin_once(timeout_sec=0.05)
        assert got, "nothing received"
        assert got[0] == ref
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
