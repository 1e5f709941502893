"""Campaign runs as real sim-loop flights (quad_bringup.sim_loop.fly): two dispersed runs with faults on
two Dask worker processes equal the same runs flown here, and a replay reproduces a stored record
exactly and writes its bag and plots."""
from __future__ import annotations

import importlib.util

import pytest

if importlib.util.find_spec("quad_estimation.navigation") is None:
    pytest.skip("the sim loop's flight stack needs quad_estimation.navigation (not in this tree yet)",
                allow_module_level=True)

from quad_bringup.campaign.draws import make_draw  # noqa: E402
from quad_bringup.campaign.replay import replay  # noqa: E402
from quad_bringup.campaign.runner import RecordStore, deterministic, run_campaign, run_flight  # noqa: E402
from quad_bringup.campaign.spec import parse_spec  # noqa: E402

DOC = {"name": "flights", "runs": 2, "seed": 11,
       "flight": {"mission": "circle", "laps": 1.0},
       "failure": {"max_err_m": 0.5},
       "dispersions": {"rotor.gain": {"normal": [1.0, 0.03], "size": 4},
                       "sim.vicon_latency_s": {"uniform": [0.03, 0.06]},
                       "sim.gyro_noise_std": {"uniform": [0.5, 2.0], "mode": "scale"},
                       "wind.speed": {"uniform": [0.5, 2.0]}, "wind.from_deg": {"uniform": [0, 360]}},
       "faults": {"arm_mass": {"probability": 1.0, "mass_kg": 0.1, "rotor": {"choice": [1, 2, 3, 4]}, "t_s": 1.0},
                  "vision_dropout": {"probability": 1.0, "duration_s": 0.3, "t_s": 2.0}}}


def test_dispersed_flights_on_workers_equal_serial_and_replay(tmp_path):
    from distributed import Client, LocalCluster

    spec = parse_spec(DOC)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address="127.0.0.1:0") as cluster, Client(cluster) as client:
        res = run_campaign(spec, tmp_path / "c", client=client, progress=False)
    recs = res.records
    assert [r["index"] for r in recs] == [0, 1]
    for r in recs:
        assert r["error"] is None, r["error"]
        assert r["rmse_m"] is not None and r["rmse_m"] > 0.0 and r["sim_s"] > 5.0
        assert r["p.fault.arm_mass"] == 1.0 and r["p.fault.vision_dropout"] == 1.0
    assert recs[0]["p.sim.rotor_gain[0]"] != recs[1]["p.sim.rotor_gain[0]"]
    # a worker's record of run 1 equals run 1 flown in this process from its draw alone
    here = run_flight(make_draw(spec, 1))
    assert deterministic(here) == deterministic(recs[1])
    # replay: the same record, a bag the flight-log reader takes, plots
    rep = replay(tmp_path / "c", 0, out=tmp_path / "replay0")
    assert rep["matches"] is True
    from quad_bringup.flight_log import FlightLog
    log = FlightLog.from_bag(tmp_path / "replay0" / "flight.mcap")
    assert len(log.truth) > 100 and len(log.ref) > 10 and len(log.rotor) > 100
    assert (tmp_path / "replay0" / "position.png").exists()
    assert RecordStore(tmp_path / "c").read()[0]["rmse_m"] == rep["rmse_m"]
