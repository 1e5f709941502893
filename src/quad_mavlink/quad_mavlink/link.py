"""MAVLink links: connection URLs, transports, a counted and optionally signed endpoint, and the
link-state monitor (heartbeat detection, link loss).

Pure Python (no ROS). Used by the bridge (:mod:`.bridge_core`) and the simulated vehicle
(:mod:`.sim_vehicle`).

Connection URLs (the pymavlink/MAVProxy spellings)::

    udpin:HOST:PORT     listen on HOST:PORT; replies go to the address of the last valid HEARTBEAT
                        (of ``peer_system`` if set); ``udp:`` is the same. Garbage or other messages
                        never move the reply address.
    udpout:HOST:PORT    send to HOST:PORT from an ephemeral port; accept replies on it
    tcp:HOST:PORT       TCP client (reconnects every ``reconnect_s``)
    tcpin:HOST:PORT     TCP server, one client at a time (a new client replaces the old one)
    serial:DEVICE[:BAUD] or DEVICE[:BAUD] / DEVICE,BAUD   serial port (pyserial), e.g. /dev/ttyACM0:921600

Robustness: every receive path is bounded (``max_datagrams`` per :meth:`MavEndpoint.poll`), and
nothing that arrives raises: garbage bytes, CRC errors, bad signatures, unknown message ids and
parser errors are counted in :attr:`MavEndpoint.stats`. On datagram links each datagram is parsed
on its own (leftover bytes of a datagram are dropped and counted as ``truncated``), so garbage
cannot swallow the next datagram's messages.

MAVLink 2 signing (``signing_key``): outgoing frames are signed; incoming unsigned or wrongly
signed frames are rejected (``stats['signing_rejected']``) unless ``allow_unsigned``.
Key files (:func:`load_signing_key`): 64 hex characters, 32 raw bytes, or a passphrase whose
SHA-256 is the key (the MAVProxy ``signing setup PASSPHRASE`` convention).
"""
from __future__ import annotations

import hashlib
import ipaddress
import select
import socket
import struct
import threading
import time
from dataclasses import dataclass

from . import mav
from .mav import mavlink

UDP_MAX = 65535
WAITING, CONNECTED, LOST = "waiting", "connected", "lost"

_STAT_KEYS = ("bytes_in", "datagrams_in", "msgs_in", "garbage_bytes", "garbage_runs", "crc_errors", "signing_rejected",
              "parse_errors", "unknown_msgs", "truncated", "tx_msgs", "tx_bytes", "tx_errors", "tx_no_peer",
              "reconnects")


@dataclass(frozen=True)
class LinkUrl:
    kind: str            # udpin | udpout | tcp | tcpin | serial
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0

    def __str__(self) -> str:
        if self.kind == "serial":
            return f"serial:{self.device}:{self.baud}"
        return f"{self.kind}:{self.host}:{self.port}"

    @property
    def is_loopback(self) -> bool:
        if self.kind == "serial":
            return False
        try:
            return ipaddress.ip_address(self.host).is_loopback
        except ValueError:
            return self.host == "localhost"


def parse_url(url: str, default_baud: int = 57600) -> LinkUrl:
    """Parse a connection URL (see module doc); raises ValueError with the accepted forms."""
    if not isinstance(url, str) or not url.strip():
        raise ValueError("empty MAVLink connection URL")
    u = url.strip()
    forms = "udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT, serial:DEVICE[:BAUD]"
    head, _, rest = u.partition(":")
    if head in ("udp", "udpin", "udpout", "tcp", "tcpin"):
        host, _, port = rest.rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise ValueError(f"bad MAVLink URL {url!r}: expected {forms}")
        return LinkUrl("udpin" if head == "udp" else head, host, int(port))
    if head == "serial":
        u = rest
    if u.startswith("/") or u.upper().startswith("COM") or head == "serial":
        dev, baud = u, default_baud
        for sep in (",", ":"):
            if sep in u:
                d, _, b = u.rpartition(sep)
                if b.isdigit():
                    dev, baud = d, int(b)
                break
        if not dev or baud <= 0:
            raise ValueError(f"bad MAVLink URL {url!r}: expected {forms}")
        return LinkUrl("serial", device=dev, baud=baud)
    raise ValueError(f"bad MAVLink URL {url!r}: expected {forms}")


def load_signing_key(path: str) -> bytes:
    """Read a MAVLink 2 signing key file (64 hex chars, 32 raw bytes, or a passphrase -> SHA-256)."""
    with open(path, "rb") as f:
        raw = f.read()
    text = raw.strip()
    if not text:
        raise ValueError(f"signing key file {path!r} is empty")
    try:
        s = text.decode("ascii")
        if len(s) == 64 and all(c in "0123456789abcdefABCDEF" for c in s):
            return bytes.fromhex(s)
    except UnicodeDecodeError:
        pass
    if len(raw) == 32 and not all(32 <= b < 127 for b in raw):
        return bytes(raw)
    return hashlib.sha256(text).digest()


# ------------------------------------------------------------------------------------ transports
RCVBUF = 1 << 21     # 2 MiB: a burst of datagrams (1 kHz IMU + garbage) must not overflow the kernel queue


def _big_rcvbuf(sock: socket.socket) -> None:
    for opt in (getattr(socket, "SO_RCVBUFFORCE", None), socket.SO_RCVBUF):
        if opt is None:
            continue
        try:
            sock.setsockopt(socket.SOL_SOCKET, opt, RCVBUF)
            return
        except OSError:
            continue


class _UdpBase:
    datagram = True

    def __init__(self):
        self.sock: socket.socket | None = None
        self.peer = None

    def fileno(self) -> int:
        return self.sock.fileno()

    def read(self, max_reads: int):
        out = []
        for _ in range(max_reads):
            try:
                data, addr = self.sock.recvfrom(UDP_MAX)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:      # e.g. ICMP port unreachable surfaced as ECONNREFUSED
                continue
            out.append((data, addr))
        return out

    def set_peer(self, addr) -> None:
        self.peer = addr

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None


class UdpIn(_UdpBase):
    def __init__(self, host: str, port: int):
        super().__init__()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        _big_rcvbuf(self.sock)
        self.sock.bind((host, port))
        self.sock.setblocking(False)
        self.local = self.sock.getsockname()

    def write(self, buf) -> int:
        if self.peer is None:
            return -1
        self.sock.sendto(buf, self.peer)
        return len(buf)


class UdpOut(_UdpBase):
    def __init__(self, host: str, port: int):
        super().__init__()
        self.dest = (socket.gethostbyname(host), port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        local = "127.0.0.1" if ipaddress.ip_address(self.dest[0]).is_loopback else "0.0.0.0"
        _big_rcvbuf(self.sock)
        self.sock.bind((local, 0))
        self.sock.setblocking(False)
        self.peer = self.dest
        self.local = self.sock.getsockname()

    def set_peer(self, addr) -> None:   # udpout always sends to its destination
        pass

    def write(self, buf) -> int:
        self.sock.sendto(buf, self.dest)
        return len(buf)


class _StreamBase:
    datagram = False

    def __init__(self):
        self.sock: socket.socket | None = None
        self.peer = None
        self.reconnects = 0

    def fileno(self) -> int:
        return self.sock.fileno() if self.sock is not None else self._idle_fd()

    def _idle_fd(self) -> int:
        return -1

    def read(self, max_reads: int):
        out = []
        if self.sock is None:
            return out
        for _ in range(max_reads):
            try:
                data = self.sock.recv(UDP_MAX)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self._drop()
                break
            if not data:
                self._drop()
                break
            out.append((data, self.peer))
        return out

    def write(self, buf) -> int:
        if self.sock is None:
            return -1
        try:
            self.sock.sendall(buf)
        except (BlockingIOError, InterruptedError):
            return -1
        except OSError:
            self._drop()
            return -1
        return len(buf)

    def _drop(self) -> None:
        if self.sock is not None:
            try:
                self.sock.close()
            except OSError:
                pass
        self.sock = None

    def set_peer(self, addr) -> None:
        pass

    def close(self) -> None:
        self._drop()


class TcpClient(_StreamBase):
    def __init__(self, host: str, port: int, reconnect_s: float = 1.0):
        super().__init__()
        self.addr = (host, port)
        self.peer = self.addr
        self.reconnect_s = reconnect_s
        self._next_try = 0.0
        self.service()

    def service(self) -> None:
        """(Re)connect if needed, at most every reconnect_s (non-blocking apart from a 0.2 s connect)."""
        if self.sock is not None or time.monotonic() < self._next_try:
            return
        self._next_try = time.monotonic() + self.reconnect_s
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.settimeout(0.2)
        try:
            s.connect(self.addr)
        except OSError:
            s.close()
            return
        s.setblocking(False)
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.sock = s
        self.reconnects += 1


class TcpServer(_StreamBase):
    def __init__(self, host: str, port: int):
        super().__init__()
        self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.listener.bind((host, port))
        self.listener.listen(1)
        self.listener.setblocking(False)
        self.local = self.listener.getsockname()

    def _idle_fd(self) -> int:
        return self.listener.fileno()

    def service(self) -> None:
        try:
            c, addr = self.listener.accept()
        except (BlockingIOError, InterruptedError, OSError):
            return
        self._drop()
        c.setblocking(False)
        c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.sock, self.peer = c, addr
        self.reconnects += 1

    def close(self) -> None:
        super().close()
        self.listener.close()


class SerialPort:
    datagram = False

    def __init__(self, device: str, baud: int):
        import serial  # pyserial (requirements.txt)

        self.port = serial.Serial(device, baud, timeout=0, write_timeout=0.1)
        self.peer = device
        self.reconnects = 0

    def fileno(self) -> int:
        return self.port.fileno()

    def read(self, max_reads: int):
        out = []
        for _ in range(max_reads):
            n = self.port.in_waiting
            if not n:
                break
            out.append((self.port.read(n), self.peer))
        return out

    def write(self, buf) -> int:
        try:
            return self.port.write(buf)
        except Exception:  # noqa: BLE001 - serial write timeouts must not crash the link
            return -1

    def set_peer(self, addr) -> None:
        pass

    def close(self) -> None:
        self.port.close()


def open_transport(u: LinkUrl):
    if u.kind == "udpin":
        return UdpIn(u.host, u.port)
    if u.kind == "udpout":
        return UdpOut(u.host, u.port)
    if u.kind == "tcp":
        return TcpClient(u.host, u.port)
    if u.kind == "tcpin":
        return TcpServer(u.host, u.port)
    if u.kind == "serial":
        return SerialPort(u.device, u.baud)
    raise ValueError(f"unknown link kind {u.kind!r}")


# ------------------------------------------------------------------------------------ signing
_SIGN_EPOCH = 1420070400          # signing timestamps count 10 us since 2015-01-01 00:00 UTC


def _sign_time_now() -> int:
    return int((max(time.time(), _SIGN_EPOCH) - _SIGN_EPOCH) * 1e5)


def _check_signature(codec, msgbuf, src_system: int, src_component: int) -> bool:
    """MAVLink 2 signature check that verifies the signature *before* it touches the stream
    timestamps. (pymavlink 2.4.50 records the timestamp first, so one forged frame with a future
    timestamp makes every later genuine frame of that stream "old": a denial of service.)"""
    sg = codec.signing
    tlow, thigh = struct.unpack("<IH", msgbuf[-12:-6])
    timestamp = tlow + (thigh << 32)
    h = hashlib.sha256()
    h.update(sg.secret_key)
    h.update(msgbuf[:-6])
    if h.digest()[:6] != msgbuf[-6:]:
        return False
    key = (msgbuf[-13], src_system, src_component)
    last = sg.stream_timestamps.get(key)
    if last is not None:
        if timestamp <= last:
            return False                   # replayed or old frame
    elif timestamp + 6000 * 1000 < sg.timestamp:
        return False                       # a new stream more than a minute behind our clock
    sg.stream_timestamps[key] = timestamp
    sg.timestamp = max(sg.timestamp, timestamp)
    return True


# ------------------------------------------------------------------------------------ endpoint
class MavEndpoint:
    """One MAVLink link: a transport, a pymavlink v2 codec with our ids, counters, optional signing.

    ``peer_system``: on ``udpin`` links, only a valid HEARTBEAT from this system id (any if None)
    sets the reply address. :meth:`send` is thread-safe.
    """

    def __init__(self, url: str, system_id: int, component_id: int, *, signing_key: bytes | None = None,
                 allow_unsigned: bool = False, signing_link_id: int = 0, peer_system: int | None = None,
                 max_datagrams: int = 512, default_baud: int = 57600):
        self.url = parse_url(url, default_baud)
        self.transport = open_transport(self.url)
        self.mav = mavlink.MAVLink(self, system_id, component_id)
        self.mav.robust_parsing = True
        self.peer_system = peer_system
        self.max_datagrams = int(max_datagrams)
        self.stats = dict.fromkeys(_STAT_KEYS, 0)
        self._lock = threading.Lock()
        self._batch: list | None = None
        self.signing = signing_key is not None
        if signing_key is not None:
            if len(signing_key) != 32:
                raise ValueError("a MAVLink 2 signing key has 32 bytes")
            s = self.mav.signing
            s.secret_key = bytes(signing_key)
            s.sign_outgoing = True
            s.link_id = int(signing_link_id) & 0xFF
            s.allow_unsigned_callback = (lambda _m, _id: True) if allow_unsigned else (lambda _m, _id: False)
            s.timestamp = _sign_time_now()
            codec = self.mav
            codec.check_signature = lambda buf, ss, sc: _check_signature(codec, buf, ss, sc)

    # -- the file interface pymavlink's MAVLink.send writes to
    def write(self, buf) -> None:
        if self._batch is not None:
            self._batch.append(bytes(buf))
            return
        try:
            n = self.transport.write(buf)
        except OSError:
            self.stats["tx_errors"] += 1
            return
        if n is None or n < 0:
            self.stats["tx_no_peer"] += 1
        else:
            self.stats["tx_bytes"] += n

    def send(self, msg) -> None:
        """Pack (with our ids, sequence number and signature) and send one message."""
        with self._lock:
            if self.signing:   # keep the signing clock with real time (pymavlink only adds 1 per frame)
                sg = self.mav.signing
                now = _sign_time_now()
                if now > sg.timestamp:
                    sg.timestamp = now
            self.mav.send(msg)
            self.stats["tx_msgs"] += 1

    def send_batch(self, msgs, max_bytes: int = 1400) -> None:
        """Send several messages in as few writes as possible (datagrams of up to ``max_bytes``, as PX4
        packs its UDP stream): on a datagram link every datagram wakes the receiver, and a wake-up costs
        far more than parsing one more message."""
        if len(msgs) == 1:
            self.send(msgs[0])
            return
        with self._lock:
            if self.signing:
                sg = self.mav.signing
                now = _sign_time_now()
                if now > sg.timestamp:
                    sg.timestamp = now
            self._batch = []
            try:
                for m in msgs:
                    self.mav.send(m)
                    self.stats["tx_msgs"] += 1
            finally:
                bufs, self._batch = self._batch, None
            out, size = [], 0
            for b in bufs:
                if out and size + len(b) > max_bytes:
                    self.write(b"".join(out))
                    out, size = [], 0
                out.append(b)
                size += len(b)
            if out:
                self.write(b"".join(out))

    @property
    def local_address(self):
        return getattr(self.transport, "local", None)

    @property
    def peer(self):
        return self.transport.peer

    def fileno(self) -> int:
        return self.transport.fileno()

    def wait(self, timeout: float) -> bool:
        """Block until data is readable or ``timeout`` passes (returns readability)."""
        svc = getattr(self.transport, "service", None)
        if svc is not None:
            svc()
        fd = self.fileno()
        if fd < 0:
            time.sleep(max(0.0, timeout))
            return False
        try:
            r, _, _ = select.select([fd], [], [], max(0.0, timeout))
        except (OSError, ValueError):
            return False
        return bool(r)

    def poll(self) -> list:
        """Read what is available (bounded) and return the valid messages; everything else is counted."""
        svc = getattr(self.transport, "service", None)
        if svc is not None:
            svc()
        out = []
        st = self.stats
        datagram = self.transport.datagram
        for data, addr in self.transport.read(self.max_datagrams):
            st["bytes_in"] += len(data)
            st["datagrams_in"] += 1
            try:
                msgs = self.mav.parse_buffer(data) or []
            except Exception:  # noqa: BLE001 - a parser failure must never take the link down
                st["parse_errors"] += 1
                self._reset_parser()
                continue
            good_from_peer = False
            for m in msgs:
                mid = m.get_msgId()
                if mid == mav.BAD_DATA:
                    reason = getattr(m, "reason", "")
                    if "signature" in reason:
                        st["signing_rejected"] += 1
                    elif "CRC" in reason:
                        st["crc_errors"] += 1
                    elif "prefix" in reason:
                        st["garbage_bytes"] += len(m.data)
                        st["garbage_runs"] += 1
                    else:
                        st["parse_errors"] += 1
                    continue
                if mid == mav.UNKNOWN:
                    st["unknown_msgs"] += 1
                    continue
                st["msgs_in"] += 1
                if mid == 0 and (self.peer_system is None or m.get_srcSystem() == self.peer_system):
                    good_from_peer = True          # only a HEARTBEAT (re)sets the reply address
                out.append(m)
            if datagram:
                if self.mav.buf_len() > 0:
                    st["truncated"] += 1
                    self._reset_parser()
                if good_from_peer and addr is not None and addr != self.transport.peer:
                    self.transport.set_peer(addr)
        st["reconnects"] = getattr(self.transport, "reconnects", 0)
        return out

    def _reset_parser(self) -> None:
        m = self.mav
        m.buf = bytearray()
        m.buf_index = 0
        m.expected_length = mavlink.HEADER_LEN_V1 + 2
        m.have_prefix_error = False

    def counters(self) -> dict:
        d = dict(self.stats)
        if self.signing:
            s = self.mav.signing
            d["signing_good"] = s.goodsig_count
            d["signing_bad_signature"] = s.badsig_count
            # the reject callback also sees the bad signatures: the rest were unsigned
            d["signing_unsigned_rejected"] = max(0, s.reject_count - s.badsig_count)
        return d

    @property
    def errors_total(self) -> int:
        st = self.stats
        return (st["crc_errors"] + st["signing_rejected"] + st["parse_errors"] + st["unknown_msgs"]
                + st["truncated"] + st["garbage_runs"])

    def close(self) -> None:
        try:
            self.transport.close()
        except OSError:
            pass


# ------------------------------------------------------------------------------------ link state
class LinkMonitor:
    """Heartbeat detection and link-loss detection.

    ``waiting`` until the first HEARTBEAT of the target; ``connected`` while any valid message of
    the target arrived within ``timeout`` seconds; ``lost`` after that, until the next HEARTBEAT.
    Times come from the caller (monotonic seconds), so the logic is testable without sleeping.
    """

    def __init__(self, timeout: float):
        if not timeout > 0.0:
            raise ValueError("link timeout must be > 0")
        self.timeout = float(timeout)
        self.state = WAITING
        self.t_last_rx = -1e300
        self.t_last_heartbeat = -1e300
        self.t_state = 0.0
        self.lost_events = 0
        self.connects = 0
        self.heartbeats = 0

    def on_message(self, now: float, heartbeat: bool = False) -> bool:
        """Record a valid message of the target; returns True when the link (re)connected."""
        self.t_last_rx = now
        if heartbeat:
            self.heartbeats += 1
            self.t_last_heartbeat = now
            if self.state != CONNECTED:
                self.state = CONNECTED
                self.t_state = now
                self.connects += 1
                return True
        return False

    def update(self, now: float) -> bool:
        """Advance to ``now``; returns True when the link was just lost."""
        if self.state == CONNECTED and now - self.t_last_rx > self.timeout:
            self.state = LOST
            self.t_state = now
            self.lost_events += 1
            return True
        return False

    @property
    def connected(self) -> bool:
        return self.state == CONNECTED


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A currently free UDP port on ``host`` (for tests and benches)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]

