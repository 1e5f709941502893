"""MAVProxy (a third-party ground station) on the simulated vehicle's GCS endpoint, non-interactive:
its telemetry log shows HEARTBEAT, ATTITUDE and LOCAL_POSITION_NED matching the simulator's truth,
and the arm and mode commands it sends are executed and acknowledged.

Sequenced on events, not on a fixed wall-clock window. Measured under load (2 shared cores, load ~13): the
vehicle's start-up (imports) alone took longer than the 11 s the test used to wait in total, so MAVProxy's
command timers ran against a vehicle that was not there yet; and once up, the real-time vehicle ran at about
0.3 of real time (it re-bases its clock when starved), so a LAND on a wall-clock timer came before the
vehicle had climbed. Now the test waits for the vehicle's "up" line, MAVProxy's "Detected vehicle", then
types the LAND command into MAVProxy's console (stdin) once its telemetry log shows the vehicle above
0.6 m, and waits for the LAND to be acknowledged and reported; each wait has a deadline that fails with
the logs, and every assertion below is checked on the whole telemetry log as before."""
import bisect
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from quad_common.geodesy import altitude_from_pressure
from quad_mavlink import mav
from quad_mavlink.link import free_udp_port
from quad_mavlink.testing import read_tlog, read_truth_log

MAVPROXY = shutil.which("mavproxy.py") or str(Path(sys.executable).parent / "mavproxy.py")


def _interp(truth, t_ms, key, i):
    ts = [r["t_ms"] for r in truth]
    k = bisect.bisect_left(ts, t_ms)
    if k == 0 or k >= len(ts):
        return None
    a, b = truth[k - 1], truth[k]
    w = (t_ms - a["t_ms"]) / (b["t_ms"] - a["t_ms"])
    return a[key][i] + w * (b[key][i] - a[key][i])


def _wait_for(pred, timeout: float, step: float = 0.5) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(step)
    return bool(pred())


def _by_type(msgs, src: int = 1) -> dict:
    by = {}
    for m in msgs:
        if m.get_srcSystem() == src:
            by.setdefault(m.get_type(), []).append(m)
    return by


def _tlog_by_type(tlog_dir: Path) -> dict:
    """The vehicle's messages in MAVProxy's telemetry log so far, by type ({} while there is none)."""
    tlogs = sorted(tlog_dir.rglob("*.tlog"))
    if not tlogs:
        return {}
    try:
        return _by_type(read_tlog(tlogs[-1]))
    except Exception:  # noqa: BLE001 - a log being written may end in a partial record
        return {}


def _climbed(by: dict, alt: float = 0.6) -> bool:
    return any(-m.z > alt for m in by.get("LOCAL_POSITION_NED", []))


def _sequence_done(by: dict) -> bool:
    """MAVProxy's telemetry log holds what the test checks: armed, climbed, LAND acknowledged and
    reported, and enough position and pressure samples."""
    hbs, pos = by.get("HEARTBEAT", []), by.get("LOCAL_POSITION_NED", [])
    acks = {(m.command, m.result) for m in by.get("COMMAND_ACK", [])}
    return (len(pos) > 350 and len(by.get("SCALED_PRESSURE", [])) > 120 and max(-m.z for m in pos) > 0.5
            and (mav.MAV_CMD_DO_SET_MODE, mav.MAV_RESULT_ACCEPTED) in acks and bool(hbs) and hbs[-1].custom_mode == 2)


@pytest.mark.skipif(not os.path.exists(MAVPROXY), reason="MAVProxy is not installed (requirements-nodeps.txt)")
def test_mavproxy_ground_station(group, tmp_path):
    lport, gport = free_udp_port(), free_udp_port()
    truth = tmp_path / "truth.jsonl"
    group.start("vehicle", "quad_mavlink", "sim_vehicle",
                args=["--link", f"udpin:127.0.0.1:{lport}", "--gcs", f"udpout:127.0.0.1:{gport}",
                      "--truth-log", str(truth), "--truth-rate", "50", "--set", "setpoint_timeout=0.5",
                      "--set", "failsafe_hover_s=1.0", "--status-period", "0"])
    veh = group.nodes["vehicle"]
    # the vehicle is up (its imports alone take more than 10 s on a loaded machine) before MAVProxy starts
    # its command timers
    assert _wait_for(lambda: "[sim_vehicle] up:" in veh.log_text() or not veh.running(), 120.0), veh.log_text()[-3000:]
    assert veh.running(), veh.log_text()[-3000:]
    state = tmp_path / "mavproxy"
    # 20 Hz attitude/thrust setpoints (lift-off) and arm on MAVProxy's timers; LAND typed into its console
    # (stdin: MAVProxy without --daemon reads commands there) once the vehicle has climbed
    cmds = ("repeat add 0.05 message SET_ATTITUDE_TARGET 0 1 1 7 [1,0,0,0] 0 0 0 0.36; "
            "repeat add 1.5 arm throttle")
    out = open(tmp_path / "mavproxy.log", "wb")
    proc = subprocess.Popen(
        [sys.executable, MAVPROXY, f"--master=udpin:127.0.0.1:{gport}", f"--state-basedir={state}",
         "--aircraft=simquad", "--dialect=common", "--mavversion=2.0", "--streamrate=-1",
         "--default-modules=log,link,cmdlong,misc,mode,param,output,message,arm", f"--cmd={cmds}"],
        stdin=subprocess.PIPE, stdout=out, stderr=subprocess.STDOUT, start_new_session=True, cwd=tmp_path)
    mp_log = tmp_path / "mavproxy.log"
    try:
        detected = _wait_for(lambda: proc.poll() is not None or any(
            k in mp_log.read_text(errors="replace") for k in ("Detected vehicle 1:1", "online system 1")), 90.0)
        assert detected and proc.poll() is None, mp_log.read_text(errors="replace")[-3000:]
        # the sequence takes a few seconds of the vehicle's time once MAVProxy runs; the deadlines are for a
        # loaded machine, the assertions below say what is missing when one passes
        gone = lambda: proc.poll() is not None or not veh.running()          # noqa: E731
        _wait_for(lambda: gone() or _climbed(_tlog_by_type(state)), 90.0, step=1.0)
        landing = []

        def land_done() -> bool:
            if not landing or time.monotonic() - landing[-1] > 5.0:     # typed again if it got lost
                proc.stdin.write(b"long DO_SET_MODE 1 2\n")
                proc.stdin.flush()
                landing.append(time.monotonic())
            return _sequence_done(_tlog_by_type(state))
        if not gone():
            _wait_for(lambda: gone() or land_done(), 60.0, step=1.0)
    finally:
        if proc.poll() is None:
            try:
                proc.stdin.close()
            except OSError:
                pass
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(5)
        out.close()
    assert veh.running(), veh.log_text()[-3000:]
    group.stop("vehicle")
    log = (tmp_path / "mavproxy.log").read_text(errors="replace")
    tlogs = sorted(state.rglob("*.tlog"))
    assert tlogs, log
    msgs = read_tlog(tlogs[-1])
    by = _by_type(msgs)
    assert {"HEARTBEAT", "ATTITUDE", "LOCAL_POSITION_NED"} <= set(by), sorted(by)
    assert "Detected vehicle 1:1" in log or "online system 1" in log, log[-2000:]

    # commands from MAVProxy: executed and acknowledged
    gcs_cmds = [m for m in msgs if m.get_type() == "COMMAND_LONG" and m.get_srcSystem() == 255]
    assert any(m.command == mav.MAV_CMD_COMPONENT_ARM_DISARM for m in gcs_cmds)
    acks = [(m.command, m.result) for m in by.get("COMMAND_ACK", [])]
    assert (mav.MAV_CMD_COMPONENT_ARM_DISARM, mav.MAV_RESULT_ACCEPTED) in acks, acks
    assert (mav.MAV_CMD_DO_SET_MODE, mav.MAV_RESULT_ACCEPTED) in acks, acks
    hbs = by["HEARTBEAT"]
    assert any(h.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED for h in hbs), "armed by MAVProxy"
    assert hbs[-1].custom_mode == 2, "mode LAND (set by MAVProxy) reported in HEARTBEAT"

    # telemetry vs the simulator's truth (same time base: time_boot_ms)
    tr = read_truth_log(truth)
    assert len(tr) > 200
    n = 0
    for m in by["LOCAL_POSITION_NED"]:
        for i, f in enumerate(("x", "y", "z")):
            ref = _interp(tr, m.time_boot_ms, "r", i)
            if ref is not None:
                assert abs(getattr(m, f) - ref) < 0.02, (m, ref)
                n += 1
    for m in by["ATTITUDE"]:
        for i, f in enumerate(("roll", "pitch")):
            ref = _interp(tr, m.time_boot_ms, "euler", i)
            if ref is not None:
                assert abs(getattr(m, f) - ref) < 0.01
    assert n > 300
    alt = [-m.z for m in by["LOCAL_POSITION_NED"]]
    assert max(alt) > 0.5, "MAVProxy's attitude/thrust setpoints lifted the vehicle"
    # the barometer model agrees with the position within its noise (relative altitude)
    baro = by.get("SCALED_PRESSURE", [])
    assert len(baro) > 100
    h0 = sum(altitude_from_pressure(b.press_abs * 100.0) for b in baro[:20]) / 20.0
    z0 = -tr[0]["r"][2]
    for b in baro[20::10]:
        ref = _interp(tr, b.time_boot_ms, "r", 2)
        if ref is not None:
            assert abs((altitude_from_pressure(b.press_abs * 100.0) - h0) - (-ref - z0)) < 0.5
