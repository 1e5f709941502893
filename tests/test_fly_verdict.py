"""Every ``./quad fly`` ends with one verdict line and an exit code that says whether the mission was flown.
Unit tests of quad_bringup.verdict, and a simulator flight that the supervisor aborts: the motion capture
drops out for 8 s at the start of the mission (the simulator's ``dropout`` command), the observer coasts,
its position std passes ``supervisor.flight_max_pos_std`` (1 m for VICON, config/stack.yaml), the rate loop
falls back, descends and lands: the verdict names the supervisor's reason and the fallback count, and the
exit code is 1."""
import os

import pytest

from quad_bringup.verdict import EXIT_ABORTED, EXIT_FLOWN, EXIT_REFUSED, FlightVerdict


def test_verdict_flown_aborted_refused():
    v = FlightVerdict(mission="circle")
    v.on_state(1.0, "ARMED")
    v.done, v.rmse_m = True, 0.0123
    assert v.flown and v.exit_code == EXIT_FLOWN
    assert v.line() == "verdict: FLOWN - mission circle flown and landed (tracking RMSE 1.23 cm), 0 fallbacks"
    v.on_state(5.0, "FALLBACK_HOVER", "stale or invalid input(s) ['command']")
    v.on_state(5.5, "ARMED", "inputs recovered")
    v.on_state(6.0, "FALLBACK_HOVER", "stale again")
    assert not v.flown and v.exit_code == EXIT_ABORTED and v.fallbacks == 2
    line = v.line()
    assert line.startswith("verdict: ABORTED") and "t=5.00 s" in line and "['command']" in line and "2 fallbacks" in line
    r = FlightVerdict(mission="hover")
    r.refuse(["streams + rates: ATTITUDE_QUATERNION 0/100 Hz"])
    assert r.exit_code == EXIT_REFUSED and "ATTITUDE_QUATERNION" in r.line() and "NOT FLOWN" in r.line()
    a = FlightVerdict(mission="hover")
    a.abort(3.0, "Ctrl-C", "mission")
    assert a.exit_code == EXIT_ABORTED and "Ctrl-C" in a.line() and "in mission" in a.line()


@pytest.mark.skipif(os.environ.get("QUAD_VERDICT_FLIGHT") == "0", reason="QUAD_VERDICT_FLIGHT=0")
def test_a_flight_the_supervisor_aborts_gives_the_verdict_and_a_non_zero_exit(tmp_path, ros_env, capsys,
                                                                              monkeypatch):
    from quad_bringup import fly

    for k, v in ros_env.items():
        monkeypatch.setenv(k, v)
    orig = fly.Flight.fly_trajectory

    def with_dropout(self, traj, *a, **kw):          # the disturbance, from the mission's start
        self.sim_command("dropout", [8.0], target="vision")
        return orig(self, traj, *a, **kw)
    monkeypatch.setattr(fly.Flight, "fly_trajectory", with_dropout)
    rc = fly.main(["--mission", "hover", "--no-plots", "--out", str(tmp_path / "run"), "--timeout", "300"])
    out = capsys.readouterr().out
    lines = [ln for ln in out.splitlines() if ln.startswith("verdict: ")]
    assert len(lines) == 1 and lines == [out.strip().splitlines()[-1]], out[-2000:]
    v = lines[0]
    assert rc == EXIT_ABORTED, (rc, v)
    assert v.startswith("verdict: ABORTED") and "supervisor fell back" in v and "position std" in v, v
    assert "fallback" in v and "0 fallbacks" not in v, v
