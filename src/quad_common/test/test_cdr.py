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
