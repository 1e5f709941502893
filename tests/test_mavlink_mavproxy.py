"""MAVProxy (a third-party ground station) on the simulated vehicle's GCS endpoint, non-interactive:
its telemetry log shows HEARTBEAT, ATTITUDE and LOCAL_POSITION_NED matching the simulator's truth,
and the arm and mode commands it sends are executed and acknowledged."""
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


@pytest.mark.skipif(not os.path.exists(MAVPROXY), reason="MAVProxy is not installed (requirements-nodeps.txt)")
def test_mavproxy_ground_station(group, tmp_path):
    lport, gport = free_udp_port(), free_udp_port()
    truth = tmp_path / "truth.jsonl"
    group.start("vehicle", "quad_mavlink", "sim_vehicle",
                args=["--link", f"udpin:127.0.0.1:{lport}", "--gcs", f"udpout:127.0.0.1:{gport}",
                      "--truth-log", str(truth), "--truth-rate", "50", "--set", "setpoint_timeout=0.5",
                      "--set", "failsafe_hover_s=1.0", "--status-period", "0"])
    state = tmp_path / "mavproxy"
    cmds = ("repeat add 0.05 message SET_ATTITUDE_TARGET 0 1 1 7 [1,0,0,0] 0 0 0 0.36; "
            "repeat add 1.5 arm throttle; repeat add 6 long DO_SET_MODE 1 2")
    out = open(tmp_path / "mavproxy.log", "wb")
    proc = subprocess.Popen(
        [sys.executable, MAVPROXY, f"--master=udpin:127.0.0.1:{gport}", "--daemon", f"--state-basedir={state}",
         "--aircraft=simquad", "--dialect=common", "--mavversion=2.0", "--streamrate=-1",
         "--default-modules=log,link,cmdlong,misc,mode,param,output,message,arm", f"--cmd={cmds}"],
        stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT, start_new_session=True, cwd=tmp_path)
    try:
        time.sleep(11.0)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(5)
        out.close()
    group.stop("vehicle")
    log = (tmp_path / "mavproxy.log").read_text(errors="replace")
    tlogs = sorted(state.rglob("*.tlog"))
    assert tlogs, log
    msgs = read_tlog(tlogs[-1])
    veh = [m for m in msgs if m.get_srcSystem() == 1]
    by = {}
    for m in veh:
        by.setdefault(m.get_type(), []).append(m)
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
