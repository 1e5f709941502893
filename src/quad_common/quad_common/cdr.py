"""Fast decoding of serialized ROS 2 messages (CDR) into light read-only views.

Why: rclpy's own deserialization builds a full Python message (type-checked property setters, a
numpy array per fixed-size array) and measured 40 us per ``sensor_msgs/Imu`` and 52 us per
``nav_msgs/Odometry`` on this machine, while the stack delivers several thousand of them per
second (1 kHz IMU, 500 Hz attitude and odometry, each to two or three subscribers). A raw
subscription (``raw=True``: the serialized bytes, no deserialization) plus the decoder generated
here gives the callback an object with the same attribute paths (``msg.header.stamp.sec``,
``msg.angular_velocity.x``, arrays as tuples) in a few microseconds.

How: for a message class, the field list (``get_fields_and_field_types``) is flattened into its
primitive leaves and a decoder function is generated once (``exec``) that walks the bytes with
precompiled ``struct`` formats, merging runs of equal primitives into one ``unpack_from`` and
applying the CDR alignment rule (each primitive aligned to its size, relative to the end of the
4-byte encapsulation header) statically where the offset is known and at run time after a string.
Supported: all primitive types, strings, nested messages, fixed arrays and sequences of primitives.
A type with anything else (arrays of messages, wide strings) has no fast decoder
(:func:`decoder_for` returns None) and callers keep rclpy's deserialization. Only little-endian
classic CDR (encapsulation ``00 01``, what Fast DDS and Cyclone DDS send on x86 and ARM) is decoded;
any other encapsulation, or bytes that do not parse, fall back to ``rclpy.serialization``.

Views are read-only snapshots, not ROS messages: copy values out of them (``fill_stamp``), never
assign a view into a real message.
"""
from __future__ import annotations

import importlib
import re
import struct

# primitive type name -> (struct code, size)
_PRIM = {
    "boolean": ("?", 1), "octet": ("B", 1), "byte": ("B", 1), "uint8": ("B", 1), "char": ("B", 1),
    "int8": ("b", 1), "int16": ("h", 2), "uint16": ("H", 2), "int32": ("i", 4), "uint32": ("I", 4),
    "int64": ("q", 8), "uint64": ("Q", 8), "float": ("f", 4), "double": ("d", 8),
}
_FIXED = re.compile(r"^([a-z0-9_]+)\[(\d+)\]$")
_SEQ = re.compile(r"^sequence<([a-z0-9_]+)(?:, *\d+)?>$")
_STR = re.compile(r"^string(?:<=\d+)?$")

_cache: dict = {}


class _Unsupported(Exception):
    pass


def _msg_class(type_name: str):
    pkg, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def _view_class(msg_cls):
    fields = list(msg_cls.get_fields_and_field_types())
    name = msg_cls.__name__ + "View"

    def __repr__(self):
        return f"{name}(" + ", ".join(f"{f}={getattr(self, f, None)!r}" for f in fields) + ")"

    return type(name, (), {"__slots__": tuple(fields), "__repr__": __repr__, "_fields": tuple(fields),
                           "msg_type": msg_cls})


class _Gen:
    """Code generator state: emitted lines, known alignment of the offset, constants."""

    def __init__(self):
        self.lines: list[str] = []
        self.consts: dict = {}
        self.known = (8, 0)     # (m, r): (o - 4) = r mod m is known statically (m in 1, 2, 4, 8)
        self.views = 0
        self.pending: list = []   # run of equal primitives: (target expr, code)

    def const(self, fmt: str) -> str:
        key = "_S_" + str(len(self.consts))
        for k, v in self.consts.items():
            if isinstance(v, struct.Struct) and v.format == fmt:
                return k
        self.consts[key] = struct.Struct(fmt)
        return key

    #: the emitted padding: at run time (offset not known well enough) and by a known count
    PAD_RUNTIME = "o += (-(o - 4)) % {size}"
    PAD_KNOWN = "o += {pad}"

    def align(self, size: int) -> None:
        if size <= 1:
            return
        m, r = self.known
        if size > m:                 # not known well enough: align at run time
            self.lines.append(self.PAD_RUNTIME.format(size=size))
            self.known = (size, 0)
            return
        pad = (-r) % size
        if pad:
            self.lines.append(self.PAD_KNOWN.format(pad=pad))
        self.known = (m, (r + pad) % m)

    def advance(self, n: int) -> None:
        m, r = self.known
        self.known = (m, (r + n) % m)

    # runs of the same primitive need no padding between them: one unpack for the lot
    def leaf(self, target: str, code: str, size: int) -> None:
        if self.pending and self.pending[0][1] != code:
            self.flush()
        if not self.pending:
            self.align(size)
        self.pending.append((target, code, size))

    def flush(self) -> None:
        if not self.pending:
            return
        code, size, n = self.pending[0][1], self.pending[0][2], len(self.pending)
        s = self.const("<" + str(n) + code)
        targets = ", ".join(t for t, _, _ in self.pending)
        self.lines.append(f"{targets}{',' if n == 1 else ''} = {s}.unpack_from(b, o)")
        self.lines.append(f"o += {n * size}")
        self.advance(n * size)
        self.pending = []

    # one walk over a message's fields for both directions; the emit hooks below are the decoder's,
    # _EncGen overrides them. The walk owns the alignment bookkeeping.
    def message(self, msg_cls, var: str) -> None:
        self.begin(msg_cls, var)
        for fname, ftype in msg_cls.get_fields_and_field_types().items():
            target = f"{var}.{fname}"
            if ftype in _PRIM:
                self.leaf(target, *_PRIM[ftype])
            elif _STR.match(ftype):
                self.flush()
                self.align(4)
                self.string(target)
                self.known = (1, 0)
            elif _FIXED.match(ftype) or _SEQ.match(ftype):
                fixed = _FIXED.match(ftype)
                base = (fixed or _SEQ.match(ftype)).group(1)
                if base not in _PRIM:
                    raise _Unsupported(ftype)
                self.flush()
                code, size = _PRIM[base]
                if fixed:
                    count = int(fixed.group(2))
                    self.align(size)
                    self.fixed(target, code, size, count)
                    self.advance(count * size)
                else:
                    self.align(4)
                    self.sequence(target, code, size)
                    self.known = (1, 0)
            elif "/" in ftype and "[" not in ftype and "<" not in ftype:
                # no flush: a nested struct adds no padding of its own, so a run of doubles
                # (e.g. Pose: position + orientation) continues across the boundary
                self.nested(target, _msg_class(ftype))
            else:
                raise _Unsupported(ftype)
        self.end()

    def begin(self, msg_cls, var: str) -> None:
        key = "_V_" + msg_cls.__module__.replace(".", "_") + "_" + msg_cls.__name__
        self.consts[key] = _view_class(msg_cls)
        self.lines.append(f"{var} = {key}()")

    def end(self) -> None:
        self.flush()

    def string(self, target: str) -> None:
        self.lines += ["n_ = _U32.unpack_from(b, o)[0]", "o += 4",
                       f"{target} = b[o:o + n_ - 1].decode() if n_ else ''", "o += n_"]

    def fixed(self, target: str, code: str, size: int, count: int) -> None:
        s = self.const("<" + str(count) + code)
        self.lines += [f"{target} = {s}.unpack_from(b, o)", f"o += {count * size}"]

    def sequence(self, target: str, code: str, size: int) -> None:
        self.lines += ["n_ = _U32.unpack_from(b, o)[0]", "o += 4"]
        if size > 4:
            self.lines.append(f"o += (-(o - 4)) % {size}")
        self.lines += [f"{target} = struct.unpack_from('<%d{code}' % n_, b, o)", f"o += n_ * {size}"]

    def nested(self, target: str, msg_cls) -> None:
        self.views += 1
        sub = f"v{self.views}"
        self.message(msg_cls, sub)
        self.lines.append(f"{target} = {sub}")


def decoder_for(msg_cls, fallback: bool = True):
    """A function ``bytes -> view`` for ``msg_cls`` (cached), or None if the type is unsupported.
    ``fallback=False``: the generated function itself, which raises instead of falling back (tests)."""
    if msg_cls in _cache:
        fn = _cache[msg_cls]
        return fn if fallback or fn is None else fn.fast
    g = _Gen()
    try:
        g.message(msg_cls, "v0")
    except _Unsupported:
        _cache[msg_cls] = None
        return None
    body = "\n    ".join(line for line in g.lines if line)
    src = f"def decode(b):\n    o = 4\n    {body}\n    return v0\n"
    ns = {"struct": struct, "_U32": struct.Struct("<I"), **g.consts}
    exec(compile(src, f"<cdr decoder {msg_cls.__module__}.{msg_cls.__name__}>", "exec"), ns)
    fn = _with_fallback(ns["decode"], msg_cls)
    fn.source = src
    fn.fast = ns["decode"]
    _cache[msg_cls] = fn
    return fn if fallback else fn.fast


def _with_fallback(fast, msg_cls):
    from rclpy.serialization import deserialize_message

    def decode(data: bytes):
        if data[0] == 0 and data[1] == 1:            # classic CDR, little endian
            try:
                return fast(data)
            except (struct.error, UnicodeDecodeError, IndexError):
                pass
        return deserialize_message(data, msg_cls)
    return decode


# ---------------------------------------------------------------------------------------------------
# Encoding: writable plain messages that serialize themselves
#
# Publishing costs as much as subscribing: rclpy converts a Python message to its C struct field by
# field (a numpy array per fixed-size array, type-checked property setters on the way in) and then
# serializes it: measured here 22 us per ``sensor_msgs/Imu`` and 27 us per ``nav_msgs/Odometry``
# (plus 46 us to fill the Odometry through its setters), against 5 us for ``publish(bytes)`` of the
# same serialized message. :func:`writable` gives an object with the message's attribute paths
# (plain ``__slots__`` attributes, fixed arrays as lists) that the ordinary ``msg_conv`` fillers
# write into unchanged, and whose generated ``encode()`` packs it into classic little-endian CDR
# with precompiled ``struct`` formats (the layout rules of the decoder above). :func:`wire` is what a
# publisher sends: the bytes of a writable, or a real message as it is.

_wcache: dict = {}
_ZEROS = tuple(b"\x00" * i for i in range(8))


class Writable:
    """Base of the generated writable message classes (``msg_type``: the ROS message class)."""

    __slots__ = ()
    msg_type = None

    def encode(self) -> bytes:  # pragma: no cover - replaced in every generated class
        raise NotImplementedError

    def snapshot(self):  # pragma: no cover - replaced in every generated class
        """A read-only view of the current content, equal to what the decoder makes of :meth:`encode`
        (fixed arrays and sequences as tuples), without the bytes: what the intra-process bus hands the
        readers of a message published in the same process (the writable is filled again later)."""
        raise NotImplementedError

    def to_message(self):
        """The equivalent real ROS message (through rclpy's deserialization of :meth:`encode`)."""
        from rclpy.serialization import deserialize_message
        return deserialize_message(self.encode(), self.msg_type)


def _default(ftype: str, value):
    """Source text of a field's default (``value``: the field of a default-constructed real message, so
    the definition's own defaults hold, e.g. a Quaternion's w = 1), or None for a nested message."""
    if ftype in _PRIM:
        code = _PRIM[ftype][0]
        return repr(bool(value)) if code == "?" else (repr(float(value)) if code in "fd" else repr(int(value)))
    if _STR.match(ftype):
        return repr(str(value))
    m = _FIXED.match(ftype) or _SEQ.match(ftype)
    if m:
        base = m.group(1)
        if base not in _PRIM:
            raise _Unsupported(ftype)
        return "[" + ", ".join(_default(base, x) for x in value) + "]"
    if "/" in ftype and "[" not in ftype and "<" not in ftype:
        return None
    raise _Unsupported(ftype)


class _EncGen(_Gen):
    """Emits ``b += ...`` packing code; same alignment bookkeeping as the decoder."""

    PAD_RUNTIME = "b += _Z[(4 - len(b)) % {size}]"
    PAD_KNOWN = "b += _Z[{pad}]"

    def flush(self) -> None:
        if not self.pending:
            return
        code, size, n = self.pending[0][1], self.pending[0][2], len(self.pending)
        s = self.const("<" + str(n) + code)
        self.lines.append(f"b += {s}.pack({', '.join(t for t, _, _ in self.pending)})")
        self.advance(n * size)
        self.pending = []

    def begin(self, msg_cls, var: str) -> None:
        pass

    def end(self) -> None:
        pass                     # the caller flushes once at the very end

    def string(self, target: str) -> None:
        self.lines += [f"s_ = {target}.encode()", "b += _U32.pack(len(s_) + 1)", "b += s_", "b += _Z[1]"]

    def fixed(self, target: str, code: str, size: int, count: int) -> None:
        s = self.const("<" + str(count) + code)
        self.lines.append(f"b += {s}.pack(*{target})")

    def sequence(self, target: str, code: str, size: int) -> None:
        self.lines += [f"x_ = {target}", "b += _U32.pack(len(x_))"]
        if size > 4:
            self.lines.append(f"b += _Z[(4 - len(b)) % {size}] if x_ else b''")
        self.lines.append(f"b += struct.pack('<%d{code}' % len(x_), *x_)")

    def nested(self, target: str, msg_cls) -> None:
        self.message(msg_cls, target)


def _writable_class(msg_cls):
    fields = msg_cls.get_fields_and_field_types()
    proto = msg_cls()
    init = []
    ns: dict = {}
    for fname, ftype in fields.items():
        d = _default(ftype, getattr(proto, fname))
        if d is None:
            ns["_W_" + fname] = writable_class(_msg_class(ftype))
            if ns["_W_" + fname] is None:
                raise _Unsupported(ftype)
            d = f"_W_{fname}()"
        init.append(f"self.{fname} = {d}")
    src = "def __init__(self):\n    " + ("\n    ".join(init) or "pass") + "\n"
    exec(compile(src, f"<cdr writable {msg_cls.__name__}>", "exec"), ns)
    g = _EncGen()
    g.message(msg_cls, "self")
    g.flush()
    body = "\n    ".join(g.lines) or "pass"
    esrc = f"def encode(self):\n    b = bytearray(_HDR)\n    {body}\n    return bytes(b)\n"
    ens = {"struct": struct, "_U32": struct.Struct("<I"), "_Z": _ZEROS, "_HDR": b"\x00\x01\x00\x00", **g.consts}
    exec(compile(esrc, f"<cdr encoder {msg_cls.__module__}.{msg_cls.__name__}>", "exec"), ens)

    def __repr__(self):
        return f"{msg_cls.__name__}Writable(" + ", ".join(f"{f}={getattr(self, f)!r}" for f in fields) + ")"

    snap = _snapshot_fn(msg_cls)
    cls = type(msg_cls.__name__ + "Writable", (Writable,),
               {"__slots__": tuple(fields), "__init__": ns["__init__"], "encode": ens["encode"],
                "snapshot": snap, "__repr__": __repr__, "msg_type": msg_cls, "_fields": tuple(fields)})
    cls.encode.source = esrc
    return cls


def _snapshot_fn(msg_cls):
    """Generated ``snapshot(self)`` of a writable class: the decoder's view classes filled by attribute
    copies (arrays as tuples), no packing and unpacking."""
    lines: list[str] = []
    consts: dict = {}
    count = [0]

    def walk(cls, src: str, dst: str) -> None:
        key = "_V_" + cls.__module__.replace(".", "_") + "_" + cls.__name__
        consts.setdefault(key, _view_class(cls))
        lines.append(f"{dst} = {key}()")
        for fname, ftype in cls.get_fields_and_field_types().items():
            if ftype in _PRIM or _STR.match(ftype):
                lines.append(f"{dst}.{fname} = {src}.{fname}")
            elif _FIXED.match(ftype) or _SEQ.match(ftype):
                lines.append(f"{dst}.{fname} = tuple({src}.{fname})")
            else:
                count[0] += 1
                s2, d2 = f"s{count[0]}", f"v{count[0]}"
                lines.append(f"{s2} = {src}.{fname}")
                walk(_msg_class(ftype), s2, d2)
                lines.append(f"{dst}.{fname} = {d2}")

    walk(msg_cls, "self", "v0")
    src = "def snapshot(self):\n    " + "\n    ".join(lines) + "\n    return v0\n"
    exec(compile(src, f"<cdr snapshot {msg_cls.__module__}.{msg_cls.__name__}>", "exec"), consts)
    fn = consts["snapshot"]
    fn.source = src
    return fn


def writable_class(msg_cls):
    """The generated :class:`Writable` subclass for ``msg_cls`` (cached), or None if unsupported."""
    if msg_cls not in _wcache:
        try:
            _wcache[msg_cls] = _writable_class(msg_cls)
        except _Unsupported:
            _wcache[msg_cls] = None
    return _wcache[msg_cls]


def writable(msg_cls, fast: bool = True):
    """A new message to fill and publish with :func:`wire`: a :class:`Writable` of ``msg_cls``, or a
    real ``msg_cls()`` when ``fast`` is False or the type has no encoder."""
    cls = writable_class(msg_cls) if fast else None
    return cls() if cls is not None else msg_cls()


def wire(msg):
    """What to hand ``Publisher.publish``: the CDR bytes of a writable, else the message itself."""
    return msg.encode() if isinstance(msg, Writable) else msg
