"""``./quad fly --link`` against the emulated autopilots (sim_vehicle --autopilot px4 | ardupilot, lockstep,
the stack on the vehicle's clock): take-off, hover, circle, LAND and disarm with no manual step; the
streams are requested by the bridge (ArduPilot sends nothing until asked, PX4 here with its streams off);
a missing required message refuses take-off naming it; Ctrl-C in the air lands the vehicle."""
import math
import os
import re
import signal

import pytest

from quad_mavlink.testing import fly_emulated

pytestmark = pytest.mark.skipif(os.environ.get("QUAD_VEHICLE_FLY") == "0",
                                reason="QUAD_VEHICLE_FLY=0: the vehicle flights (about 1 min each) are skipped")


def _verdict(out: str) -> str:
    lines = [ln for ln in out.splitlines() if ln.startswith("verdict: ")]
    assert len(lines) == 1, out[-2000:]
    return lines[0]


def _final(truth):
    assert truth, "no truth log from sim_vehicle"
    return truth[-1]


@pytest.mark.parametrize("autopilot,sets", [("ardupilot", ["guid_options=8"]), ("px4", ["streams=on_request"])])
def test_fly_link_takes_off_circles_lands_and_disarms(autopilot, sets, tmp_path, ros_env):
    r = fly_emulated(autopilot, tmp_path, ros_env, vehicle_sets=sets,
                     fly_args=["--mission", "circle", "--speed", "1.0"])
    out = r["out"]
    assert r["rc"] == 0, out[-3000:]
    assert _verdict(out).startswith("verdict: FLOWN"), out[-1500:]
    assert "[ok  ] streams + rates" in out and "preflight: {" in out
    truth = r["truth"]
    alt = max(-p["r"][2] for p in truth)
    span = max(p["r"][1] for p in truth) - min(p["r"][1] for p in truth)
    assert 0.8 < alt < 1.3 and span > 1.5, (alt, span)             # took off to 1 m and flew the 2 m circle
    end = _final(truth)
    assert not end["armed"] and end["on_ground"] and end["mode"] in ("LAND", "AUTO.LAND"), end
    veh = r["vehicle"]["vehicle"]
    assert veh["interval_requests"] >= 4 and veh["disarm_refused"] == 0
    rmse = float(re.search(r"tracking RMSE\s+([\d.]+) cm", out).group(1))
    assert rmse < 10.0, out[-1500:]


def test_a_missing_required_message_refuses_take_off_naming_it(tmp_path, ros_env):
    r = fly_emulated("ardupilot", tmp_path, ros_env, vehicle_sets=["guid_options=8", "withhold=ATTITUDE_QUATERNION"],
                     fly_args=["--mission", "hover", "--preflight-timeout", "8"])
    out = r["out"]
    assert r["rc"] == 3, out[-2000:]
    last = _verdict(out)
    assert last.startswith("verdict: NOT FLOWN") and "ATTITUDE_QUATERNION" in last, last
    assert "[FAIL] streams + rates" in out and "message-intervals" in out
    assert len(r["truth"]) > 20, len(r["truth"])      # the vehicle's 20 Hz truth over the 8 s pre-flight wait
    assert not any(p["armed"] for p in r["truth"]), "take-off was refused: never armed"


def test_ctrl_c_in_the_air_lands_the_vehicle(tmp_path, ros_env):
    sent = []

    def on_line(proc, line):
        if "phase mission" in line and not sent:
            sent.append(line)
            proc.send_signal(signal.SIGINT)

    r = fly_emulated("px4", tmp_path, ros_env, fly_args=["--mission", "circle", "--speed", "1.0", "--laps", "3"],
                     on_line=on_line)
    out = r["out"]
    assert sent, out[-2000:]
    assert r["rc"] == 1, out[-2000:]
    v = _verdict(out)
    assert v.startswith("verdict: ABORTED") and "Ctrl-C" in v, v
    assert "landed and disarmed in LAND" in out, out[-2000:]
    truth = r["truth"]
    assert max(-p["r"][2] for p in truth) > 0.8, "it was flying when interrupted"
    end = _final(truth)
    assert not end["armed"] and end["on_ground"] and end["mode"] == "AUTO.LAND", end
