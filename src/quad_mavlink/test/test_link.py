"""Links: URL parsing, signing keys, counted garbage / CRC / unknown ids, signing, link monitor, TCP."""
import hashlib
import random
import socket
import time

import pytest

from quad_mavlink.link import (CONNECTED, LOST, WAITING, LinkMonitor, MavEndpoint, free_udp_port,
                               load_signing_key, parse_url)
from quad_mavlink.mav import mavlink as ML


def _hb(ep, autopilot=0):
    ep.send(ep.mav.heartbeat_encode(2, autopilot, 0, 0, 3))


def _drain(ep, seconds=0.3, until=None):
    out = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        ep.wait(0.02)
        out += ep.poll()
        if until is not None and until(out):
            break
    return out


@pytest.fixture
def pair():
    port = free_udp_port()
    veh = MavEndpoint(f"udpin:127.0.0.1:{port}", 1, 1)
    gcs = MavEndpoint(f"udpout:127.0.0.1:{port}", 255, 190)
    yield veh, gcs, port
    veh.close()
    gcs.close()


def test_parse_url_forms():
    assert parse_url("udpin:127.0.0.1:14540").kind == "udpin"
    u = parse_url("udp:0.0.0.0:14550")
    assert (u.kind, u.host, u.port) == ("udpin", "0.0.0.0", 14550)
    assert parse_url("udpout:127.0.0.1:14550").is_loopback
    assert parse_url("tcp:localhost:5760").is_loopback
    s = parse_url("serial:/dev/ttyACM0:921600")
    assert (s.kind, s.device, s.baud) == ("serial", "/dev/ttyACM0", 921600)
    assert parse_url("/dev/ttyUSB0,57600").baud == 57600
    assert parse_url("/dev/ttyUSB0", default_baud=115200).baud == 115200
    assert not parse_url("udpin:10.0.0.2:14540").is_loopback
    for bad in ("", "udpin:127.0.0.1", "udpin:127.0.0.1:0", "http://x", "udpout::14550", "tcp:127.0.0.1:99999"):
        with pytest.raises(ValueError):
            parse_url(bad)


def test_signing_key_files(tmp_path):
    key = bytes(range(32))
    (tmp_path / "hex").write_text(key.hex() + "\n")
    (tmp_path / "raw").write_bytes(key)
    (tmp_path / "pass").write_text("my secret passphrase\n")
    assert load_signing_key(str(tmp_path / "hex")) == key
    assert load_signing_key(str(tmp_path / "raw")) == key
    assert load_signing_key(str(tmp_path / "pass")) == hashlib.sha256(b"my secret passphrase").digest()
    (tmp_path / "empty").write_text("  \n")
    with pytest.raises(ValueError):
        load_signing_key(str(tmp_path / "empty"))


def test_udp_exchange_and_peer_learning(pair):
    veh, gcs, _ = pair
    _hb(veh)                                  # udpin has no peer yet: dropped and counted
    assert veh.stats["tx_no_peer"] == 1
    _hb(gcs, 8)
    got = _drain(veh, 1.0, until=lambda o: o)
    assert got and got[0].get_type() == "HEARTBEAT" and got[0].get_srcSystem() == 255
    assert veh.peer == gcs.local_address
    _hb(veh)
    got = _drain(gcs, 1.0, until=lambda o: o)
    assert [m.get_type() for m in got] == ["HEARTBEAT"]
    assert got[0].get_msgbuf()[0] == 0xFD             # MAVLink 2 frames


def test_garbage_crc_unknown_are_counted_and_never_raise(pair):
    veh, gcs, port = pair
    _hb(gcs)
    _drain(veh, 1.0, until=lambda o: o)
    peer = veh.peer
    intruder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rng = random.Random(3)
    for i in range(300):
        intruder.sendto(bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 300))), ("127.0.0.1", port))
        if i % 50 == 49:
            _drain(veh, 0.02)
    # a frame with a broken CRC, and a valid-CRC frame of an unknown message id
    good = ML.MAVLink_heartbeat_message(2, 0, 0, 0, 3, 3).pack(ML.MAVLink(None, 9, 9))
    bad = bytearray(good)
    bad[-1] ^= 0xFF
    intruder.sendto(bytes(bad), ("127.0.0.1", port))
    hdr = bytes([0xFD, 3, 0, 0, 0, 9, 9]) + (50000).to_bytes(3, "little") + b"abc"
    intruder.sendto(hdr + b"\x00\x00", ("127.0.0.1", port))
    _hb(gcs)
    got = _drain(veh, 1.5, until=lambda o: any(m.get_srcSystem() == 255 for m in o))
    st = veh.stats
    assert st["garbage_bytes"] > 0 and st["garbage_runs"] > 0
    assert st["crc_errors"] >= 1
    assert st["unknown_msgs"] >= 1
    assert any(m.get_srcSystem() == 255 for m in got), "a valid message after the garbage still parses"
    assert veh.peer == peer, "garbage must not move the reply address"
    intruder.close()


def test_signing_accepts_right_key_and_rejects_wrong_or_unsigned():
    port = free_udp_port()
    k1, k2 = bytes(range(32)), bytes(range(1, 33))
    rx = MavEndpoint(f"udpin:127.0.0.1:{port}", 1, 1, signing_key=k1)
    good = MavEndpoint(f"udpout:127.0.0.1:{port}", 2, 1, signing_key=k1)
    wrong = MavEndpoint(f"udpout:127.0.0.1:{port}", 3, 1, signing_key=k2)
    plain = MavEndpoint(f"udpout:127.0.0.1:{port}", 4, 1)
    try:
        for ep in (wrong, plain, good):
            for _ in range(5):
                _hb(ep)
        got = _drain(rx, 1.0, until=lambda o: len(o) >= 5)
        got += _drain(rx, 0.2)
        assert {m.get_srcSystem() for m in got} == {2}
        assert all(m._signed for m in got)
        assert rx.stats["signing_rejected"] == 10
        c = rx.counters()
        assert c["signing_bad_signature"] == 5 and c["signing_unsigned_rejected"] == 5
    finally:
        for ep in (rx, good, wrong, plain):
            ep.close()


def test_signing_allow_unsigned():
    port = free_udp_port()
    rx = MavEndpoint(f"udpin:127.0.0.1:{port}", 1, 1, signing_key=bytes(32), allow_unsigned=True)
    plain = MavEndpoint(f"udpout:127.0.0.1:{port}", 4, 1)
    try:
        _hb(plain)
        got = _drain(rx, 1.0, until=lambda o: o)
        assert [m.get_srcSystem() for m in got] == [4]
    finally:
        rx.close()
        plain.close()


def test_link_monitor_states():
    lm = LinkMonitor(1.0)
    assert lm.state == WAITING
    lm.on_message(0.0)                 # telemetry alone does not connect: a HEARTBEAT is needed
    assert lm.state == WAITING
    assert lm.on_message(0.5, heartbeat=True) and lm.state == CONNECTED
    lm.on_message(1.2)
    assert not lm.update(2.1) and lm.connected
    assert lm.update(2.3) and lm.state == LOST and lm.lost_events == 1
    lm.on_message(2.4)
    lm.update(2.5)
    assert lm.state == LOST, "only a heartbeat re-connects"
    assert lm.on_message(2.6, heartbeat=True) and lm.connected and lm.connects == 2
    with pytest.raises(ValueError):
        LinkMonitor(0.0)


def test_tcp_client_server():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    srv = MavEndpoint(f"tcpin:127.0.0.1:{port}", 1, 1)
    cli = MavEndpoint(f"tcp:127.0.0.1:{port}", 255, 190)
    try:
        deadline = time.monotonic() + 3.0
        got = []
        while time.monotonic() < deadline and not got:
            _hb(cli)
            srv.wait(0.05)
            got = srv.poll()
        assert got and got[0].get_srcSystem() == 255
        _hb(srv)
        assert _drain(cli, 1.0, until=lambda o: o)
    finally:
        cli.close()
        srv.close()


def test_a_forged_future_timestamp_does_not_lock_out_the_genuine_stream():
    """pymavlink 2.4.50 stores a frame's signing timestamp before checking the signature; ours doesn't."""
    port = free_udp_port()
    k = bytes(range(32))
    rx = MavEndpoint(f"udpin:127.0.0.1:{port}", 1, 1, signing_key=k)
    genuine = MavEndpoint(f"udpout:127.0.0.1:{port}", 2, 1, signing_key=k)
    forger = MavEndpoint(f"udpout:127.0.0.1:{port}", 2, 1, signing_key=bytes(32))
    try:
        _hb(genuine)
        assert _drain(rx, 1.0, until=lambda o: o)
        forger.mav.signing.timestamp += 10**9              # far in the future, wrong key
        _hb(forger)
        _drain(rx, 0.2)
        _hb(genuine)
        got = _drain(rx, 1.0, until=lambda o: o)
        assert [m.get_srcSystem() for m in got] == [2]
        assert rx.stats["signing_rejected"] == 1
    finally:
        for ep in (rx, genuine, forger):
            ep.close()


def test_send_batch_packs_several_messages_per_datagram(pair):
    veh, gcs, _ = pair
    _hb(gcs, 8)
    _drain(veh, 1.0, until=lambda o: o)              # the vehicle learns the GCS address
    msgs = [ML.MAVLink_highres_imu_message(k, 0, 0, -9.81, 0, 0, 0, 0, 0, 0, 0, 0, 0, 20, 0x3F, 0) for k in range(40)]
    d0 = gcs.stats["datagrams_in"]
    veh.send_batch(msgs, max_bytes=1400)
    got = _drain(gcs, 1.0, until=lambda o: len(o) >= 40)
    assert [m.time_usec for m in got] == list(range(40))             # all, in order, none truncated
    n_dgrams = gcs.stats["datagrams_in"] - d0
    assert n_dgrams == -(-40 * len(msgs[0].get_msgbuf()) // 1400) and gcs.stats["truncated"] == 0
    assert veh.stats["tx_msgs"] >= 40 and [m.get_seq() for m in got] == [(got[0].get_seq() + i) % 256 for i in range(40)]
