"""The bridge sets up its own link against the emulated autopilots (quad_mavlink.vehicle_core behind a UDP
loopback endpoint, stepped by the test; the bridge's clock is the vehicle's): it requests what it needs,
picks the IMU message the autopilot sends, names a missing message with the fix, falls back to
REQUEST_DATA_STREAM, re-reads GUID_OPTIONS and the hover throttle on PARAM_VALUE and derives the thrust scale."""
import pytest

from quad_common.rotations import G0
from quad_common.vehicle import VehicleParams
from quad_mavlink.bridge_core import BridgeCore, BridgeSink
from quad_mavlink.link import MavEndpoint, free_udp_port
from quad_mavlink.mav import mavlink as ML
from quad_mavlink.vehicle_core import VehicleCore

VP = VehicleParams()


class Sink(BridgeSink):
    def __init__(self):
        self.logs = []
        self.n_imu = 0

    def imu(self, t_ns, gyro, accel):
        self.n_imu += 1

    def log(self, level, text):
        self.logs.append((level, text))


class Rig:
    def __init__(self, vehicle: dict, bridge: dict):
        port = free_udp_port()
        self.veh = VehicleCore(VP, {}, vehicle, seed=1)
        self.ep = MavEndpoint(f"udpin:127.0.0.1:{port}", 1, 1)
        self.sink = Sink()
        bridge = {"url": f"udpout:127.0.0.1:{port}", "timesync_rate": 0.0, "command_mode": "rates",
                  "time_source": "vehicle", **bridge}
        self.late = 0.0          # the bridge's monotonic clock ahead of the vehicle's time (a vehicle that boots late)
        self.br = BridgeCore(bridge, thrust_max=VP.thrust_max, sink=self.sink, mono=lambda: self.veh.t + self.late,
                             now_ns=lambda: int(self.veh.t * 1e9), mass=VP.mass)

    def run(self, seconds: float) -> None:
        v, ep, br = self.veh, self.ep, self.br
        for k in range(int(round(seconds / v.dt))):
            batch = [m for d, m in v.step() if d in ("link", "all")]
            if batch:
                ep.send_batch(batch)
            if k % 5 == 0:
                br.service()
                br.receive(0.0005)
                for m in ep.poll():
                    for d, r in v.handle(m):
                        if d in ("link", "all", "reply"):
                            ep.send(r)

    def close(self):
        self.br.close()
        self.ep.close()


@pytest.fixture
def rig():
    made = []

    def make(vehicle, bridge=None):
        r = Rig(vehicle, bridge or {})
        made.append(r)
        return r
    yield make
    for r in made:
        r.close()


def _rows(br):
    return {r["message"]: r for r in br.preflight()["streams"]}


def test_ardupilot_streams_nothing_until_the_bridge_asks_then_everything_arrives(rig):
    r = rig({"autopilot": "ardupilot", "guid_options": 8})
    r.run(4.5)
    br = r.br
    assert br.imu_type == "SCALED_IMU", "ArduPilot sends SCALED_IMU, never HIGHRES_IMU"
    rows = _rows(br)
    assert set(rows) == {"SCALED_IMU", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "SYS_STATUS"}
    assert all(x["ok"] for x in rows.values()), rows
    assert rows["SCALED_IMU"]["measured_hz"] >= 150 and r.sink.n_imu > 300
    pf = br.preflight()["items"]
    assert pf["streams"]["ok"] and pf["vehicle_estimator"]["ok"] and pf["arming_checks"]["ok"]
    assert pf["command_mode"]["ok"], pf["command_mode"]
    assert br.firmware.startswith("4.7.0")
    hover = VP.mass * G0 / VP.thrust_max
    assert br.full_scale == pytest.approx(VP.mass * G0 / round(hover, 7), rel=1e-5)


def test_a_vehicle_that_connects_seconds_after_the_bridge_started_still_gets_its_requests(rig):
    """On the vehicle's clock (time_source 'vehicle'), a vehicle that shows up 7 s after the bridge asked for
    the pre-flight state (./quad fly polls it from the start; measured under load: the vehicle's start-up took
    7 s) is still asked for its streams: ArduPilot sends nothing with a time field until asked, so the stream
    bookkeeping runs on the monotonic clock until the vehicle's time arrives (it used to stop 2 s after the
    first poll, before the observation window had ended, and nothing was ever requested)."""
    r = rig({"autopilot": "ardupilot", "guid_options": 8})
    r.br.preflight()                 # the checklist polls before any vehicle is there
    r.late = 7.0
    r.br.preflight()
    r.run(4.5)
    rows = _rows(r.br)
    assert all(x["ok"] for x in rows.values()), rows
    assert r.veh.report()["interval_requests"] >= 4 and r.sink.n_imu > 300


def test_a_missing_message_is_named_with_the_fix_and_the_old_firmware_fallback_works(rig):
    r = rig({"autopilot": "ardupilot", "guid_options": 8, "withhold": "ATTITUDE_QUATERNION",
             "message_interval_cmd": False})
    r.run(5.5)          # connected at ~1 s, 1 s of observation, the check stream_check_s (3 s) after the requests
    rows = _rows(r.br)
    assert rows["SCALED_IMU"]["ok"] and "fallback" in rows["SCALED_IMU"]["request"], rows["SCALED_IMU"]
    bad = rows["ATTITUDE_QUATERNION"]
    assert not bad["ok"] and "message-intervals" in bad["fix"] and "SERIALn_PROTOCOL" in bad["fix"]
    assert not r.br.preflight()["items"]["streams"]["ok"]
    errs = [t for lv, t in r.sink.logs if lv == "error"]
    assert any(t.startswith("ATTITUDE_QUATERNION") and "Fix:" in t for t in errs), errs


def test_guid_options_and_hover_throttle_are_re_read_when_they_change(rig):
    r = rig({"autopilot": "ardupilot", "guid_options": 0, "hover_throttle": 0.39})
    r.run(1.5)
    br = r.br
    assert br.guid_state == "refused" and not br.preflight()["items"]["command_mode"]["ok"]
    assert br.full_scale == pytest.approx(VP.mass * G0 / 0.39, rel=1e-6)
    # a ground station changes both: the vehicle broadcasts PARAM_VALUE; the bridge follows without a restart
    for name, value in ((b"GUID_OPTIONS", 8.0), (b"MOT_THST_HOVER", 0.45)):
        for d, m in r.veh.handle(ML.MAVLink_param_set_message(1, 1, name, value, 9)):
            r.ep.send(m)
    r.run(0.3)
    assert br.guid_state == "ok" and br.mode_ok
    assert br.full_scale == pytest.approx(VP.mass * G0 / 0.45, rel=1e-6)
    assert br.preflight()["items"]["command_mode"]["ok"]


def test_px4_with_streams_off_gets_highres_imu_and_its_estimator_status(rig):
    r = rig({"autopilot": "px4", "streams": "on_request"}, {"imu_rate": 250.0})
    r.run(4.5)
    rows = _rows(r.br)
    assert r.br.imu_type == "HIGHRES_IMU" and rows["HIGHRES_IMU"]["measured_hz"] >= 200, rows
    assert rows["ESTIMATOR_STATUS"]["ok"] and r.br.preflight()["items"]["vehicle_estimator"]["ok"]
    assert r.br.full_scale_source.startswith("MPC_THR_HOVER")


def test_a_vehicle_that_already_streams_faster_is_left_alone(rig):
    r = rig({"autopilot": "generic", "telemetry_rate": 250.0},
            {"estimate_rate": 50.0, "imu_rate": 200.0, "status_rate": 1.0})       # (generic: SYS_STATUS at 1 Hz)
    r.run(4.5)
    rows = _rows(r.br)
    assert all(x["ok"] and x["request"].startswith("arriving unasked") for x in rows.values()), rows
    assert r.veh.counts["interval_requests"] == 0
    assert rows["HIGHRES_IMU"]["measured_hz"] > 200 and rows["ATTITUDE_QUATERNION"]["measured_hz"] > 50
