"""Monte-Carlo campaigns (quad_bringup.campaign): specs, reproducible draws, the Dask runner (exactly
once under a worker crash, equal to a serial run, resume), statistics and the report in a browser.

The runner tests fly a stand-in flight (:func:`standin_flight`: a deterministic function of the draw
that takes a set wall time, so a worker can be killed while it flies); the sim-loop flights
themselves are tested in test_campaign_flights.py."""
from __future__ import annotations

import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from quad_bringup.campaign.draws import make_draw
from quad_bringup.campaign.report import sensitivity, summarize, wilson, worst_runs, write_report
from quad_bringup.campaign.runner import RecordStore, deterministic, record_from, run_campaign, run_serial
from quad_bringup.campaign.spec import SpecError, load_spec, parse_spec

ROOT = Path(__file__).resolve().parents[1]
CAMPAIGN_DIR = ROOT / "config" / "campaigns"

DOC = {"name": "t", "runs": 6, "seed": 3,
       "flight": {"mission": ["hover", "circle"], "laps": 0.5},
       "failure": {"max_err_m": 0.3},
       "dispersions": {"vehicle.mass": {"normal": [0.0, 0.05], "mode": "rel"},
                       "rotor.gain": {"normal": [1.0, 0.02], "size": 4},
                       "sim.vicon_latency_s": {"uniform": [0.02, 0.08]},
                       "wind.speed": {"uniform": [0.0, 3.0]}, "wind.from_deg": {"uniform": [0, 360]},
                       "init.position": {"normal": [0.0, 0.05], "size": 3}},
       "faults": {"arm_mass": {"probability": 0.5, "mass_kg": {"uniform": [0.05, 0.18]},
                               "rotor": {"choice": [1, 2, 3, 4]}, "t_s": 1.0}}}

STANDIN_WALL_S = 0.6


def standin_flight(draw: dict) -> dict:
    """Stands in for the sim-loop flight: metrics are a deterministic function of the draw (mass,
    wind, arm-mass fault, noise from the run's simulator seed), after STANDIN_WALL_S of wall time."""
    time.sleep(STANDIN_WALL_S)
    rng = np.random.default_rng(draw["sim_seed"])
    m = draw["vehicle"].get("mass", 0.5)
    wind = float(np.hypot(*draw["sim"].get("wind_mean", [0, 0, 0])[:2]))
    rmse = 0.05 + 2.0 * (m - 0.4) + 0.005 * wind + 0.005 * rng.random()
    crashed = "arm_mass" in draw["faults"] and draw["faults"]["arm_mass"]["mass_kg"] > 0.17
    metrics = {"rmse_m": rmse, "max_err_m": 2.5 * rmse, "max_tilt_deg": 10.0 + 5 * wind, "saturation_pct": 0.0,
               "failsafe_events": 0, "crashed": crashed, "cause": "tilt" if crashed else None}
    return record_from(draw, metrics, sim_s=10.0, wall_s=STANDIN_WALL_S, cpu_s=0.01)


@pytest.fixture(autouse=True)
def _pickle_standin_by_value():
    import cloudpickle
    mod = sys.modules[__name__]
    cloudpickle.register_pickle_by_value(mod)
    yield
    cloudpickle.unregister_pickle_by_value(mod)


# ---------------------------------------------------------------------------------------------------
def test_shipped_specs_load_and_draw():
    for f in ("nominal_dispersion.yaml", "stress.yaml", "vision_delay.yaml"):
        s = load_spec(CAMPAIGN_DIR / f)
        d = make_draw(s, 0)
        assert d["params"], f
        assert s.runs >= 1
    stress = load_spec(CAMPAIGN_DIR / "stress.yaml")
    assert set(stress.faults) == {"arm_mass", "vision_dropout", "rotor_thrust_loss"}


def test_draw_depends_on_seed_and_index_only():
    spec = parse_spec(DOC)
    a = make_draw(spec, 4)
    assert make_draw(parse_spec(DOC), 4) == a                  # a new process / spec object: same draw
    assert make_draw(spec, 5)["params"] != a["params"]
    assert make_draw(spec, 4, campaign_seed=4)["params"] != a["params"]
    # a target's value does not depend on which other targets the spec disperses
    doc2 = dict(DOC, dispersions=dict(DOC["dispersions"], **{"vehicle.tau_motor": {"uniform": [-0.2, 0.2],
                                                                                      "mode": "rel"}}))
    b = make_draw(parse_spec(doc2), 4)
    assert b["vehicle"]["mass"] == a["vehicle"]["mass"]
    assert b["sim"]["rotor_gain"] == a["sim"]["rotor_gain"]
    assert "tau_motor" in b["vehicle"] and "tau_motor" not in a["vehicle"]
    # wind from the north (0 deg) blows toward the south: negative north component
    doc3 = dict(DOC, dispersions={"wind.speed": {"fixed": 2.0}, "wind.from_deg": {"fixed": 0.0}})
    w = make_draw(parse_spec(doc3), 0)["sim"]["wind_mean"]
    assert w == pytest.approx([-2.0, 0.0, 0.0], abs=1e-12)


def test_draws_stay_inside_the_parameter_ranges():
    from quad_sim.simulator import SIM_PARAMS
    lo, hi = next((s.lo, s.hi) for s in SIM_PARAMS if s.name == "rotor_gain")
    doc = dict(DOC, dispersions={"rotor.gain": {"normal": [1.0, 5.0], "size": 4},
                                 "vehicle.mass": {"normal": [0.0, 100.0], "mode": "add"}})
    spec = parse_spec(doc)
    for i in range(30):
        d = make_draw(spec, i)
        assert all(lo <= g <= hi for g in d["sim"]["rotor_gain"])
        assert 0.05 <= d["vehicle"]["mass"] <= 20.0
        assert all(math.isfinite(v) for v in d["params"].values())


def test_fault_probability_and_fields():
    spec = parse_spec(DOC)
    draws = [make_draw(spec, i) for i in range(200)]
    share = np.mean([("arm_mass" in d["faults"]) for d in draws])
    assert 0.38 < share < 0.62
    for d in draws:
        if "arm_mass" in d["faults"]:
            f = d["faults"]["arm_mass"]
            assert f["rotor"] in (1, 2, 3, 4) and 0.05 <= f["mass_kg"] <= 0.18 and f["t_s"] == 1.0
            assert d["params"]["fault.arm_mass"] == 1.0


@pytest.mark.parametrize("bad", [
    {"dispersions": {"vehicle.nonexistent": {"fixed": 1}}},
    {"dispersions": {"sim.gyro_noise_std": {"gauss": [0, 1]}}},
    {"dispersions": {"sim.gyro_noise_std": {"uniform": [2, 1]}}},
    {"dispersions": {"sim.gyro_noise_std": {"normal": [0, 1], "mode": "times"}}},
    {"faults": {"meteor": {}}},
    {"faults": {"arm_mass": {"probability": 2}}},
    {"flight": {"mission": "circle", "altitude_ft": 3}},
    {"runs": 0},
    {"stack": {"no_such_node": {"x": 1}}},
    {"stack": {"position_observer": {"vision_delay.initial": 5.0}}},        # out of its range
    {"stack": {"position_observer": {"vision_delay.no_such_param": 1.0}}},
    {"stack": {"position_observer": 0.04}},
    {"stack": ["position_observer"]},
])
def test_spec_rejects_malformed_documents(bad):
    doc = {"name": "x", **bad}
    with pytest.raises(SpecError):
        parse_spec(doc)


def test_stack_overrides_go_to_every_run_and_the_vision_delay_spec_stamps_at_arrival():
    spec = load_spec(CAMPAIGN_DIR / "vision_delay.yaml")
    assert spec.stack == {"position_observer": {"vision_delay.initial": 0.04}}
    lat = []
    for i in range(20):
        d = make_draw(spec, i)
        assert d["stack"] == spec.stack and d["stack"] is not spec.stack
        assert d["sim"]["vision_stamp"] == "arrival"
        lat.append(d["sim"]["vicon_latency_s"])
        assert 0.02 <= lat[-1] <= 0.12
    assert np.ptp(lat) > 0.05                                   # the latency differs from run to run
    assert make_draw(parse_spec(DOC), 0)["stack"] == {}          # no stack section: the stack as configured
    # the bench's variants keep every draw but the stamp and the stack
    sys.path.insert(0, str(ROOT / "bench"))
    try:
        from campaign_delay import variant_doc
    finally:
        sys.path.remove(str(ROOT / "bench"))
    import yaml
    doc = yaml.safe_load((CAMPAIGN_DIR / "vision_delay.yaml").read_text())
    est, conf, known = (make_draw(parse_spec(variant_doc(doc, v)), 7) for v in ("estimated", "configured", "known"))
    assert est["params"] == make_draw(spec, 7)["params"]
    assert conf["params"] == est["params"] and conf["stack"]["position_observer"]["vision_delay.enabled"] is False
    assert known["sim"]["vision_stamp"] == "capture"
    assert {k: v for k, v in known["params"].items() if k != "sim.vision_stamp"} == \
        {k: v for k, v in est["params"].items() if k != "sim.vision_stamp"}
    assert known["stack"]["position_observer"] == {"vision_delay.initial": 0.0, "vision_delay.enabled": False}


def test_wilson_interval():
    p, lo, hi = wilson(0, 10)
    assert p == 0.0 and lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-3)
    p, lo, hi = wilson(10, 10)
    assert hi == pytest.approx(1.0) and lo == pytest.approx(0.7225, abs=1e-3)
    p, lo, hi = wilson(20, 100)
    assert (lo, hi) == pytest.approx((0.1333, 0.2888), abs=1e-3)
    assert wilson(0, 0) == (0.0, 0.0, 1.0)


def test_record_verdict():
    spec = parse_spec(DOC)
    d = make_draw(spec, 0)
    ok = record_from(d, {"rmse_m": 0.1, "max_err_m": 0.2, "crashed": False}, 2.0, 1.0, 1.0)
    assert not ok["failed"] and ok["failure_reason"] is None
    far = record_from(d, {"rmse_m": 0.1, "max_err_m": 0.4, "crashed": False}, 2.0, 1.0, 1.0)
    assert far["failed"] and "max_err_m" in far["failure_reason"]
    cr = record_from(d, {"rmse_m": 0.1, "max_err_m": 0.2, "crashed": True, "cause": "ground"}, 2.0, 1.0, 1.0)
    assert cr["failed"] and "ground" in cr["failure_reason"]
    er = record_from(d, {}, 0.0, 0.0, 0.0, error="ValueError: x")
    assert er["failed"] and er["rmse_m"] is None


def test_sensitivity_finds_the_driving_parameter():
    """60 stand-in runs: the RMSE follows the vehicle mass (and little else), a crash follows the arm-mass fault
    (a fault of more than 0.17 kg, drawn here from 0.14-0.18 kg). With the maximum error limited to 0.85 m
    some runs fail by error, some by crashing with a small error, most fly: the worst runs are the failed
    ones by maximum error, then the others by maximum error."""
    faults = {"arm_mass": dict(DOC["faults"]["arm_mass"], mass_kg={"uniform": [0.14, 0.18]})}
    spec = parse_spec(dict(DOC, runs=60, failure={"max_err_m": 0.85}, faults=faults))
    recs = [_fast(make_draw(spec, i)) for i in range(60)]
    s = sensitivity(recs)
    assert s[0][0] == "vehicle.mass" and s[0][1] > 0.95 and s[0][2] < 1e-6, s[0]
    assert all(abs(rho) < 0.5 for _, rho, *_ in s[1:]), s[:3]
    assert len(s) == len({k for r in recs for k in r if k.startswith("p.")})     # every parameter varies
    crash = sensitivity(recs, "crashed")
    assert crash[0][0] == "fault.arm_mass" and crash[0][1] > 0.3, crash[:3]
    summ = summarize(recs)
    assert summ["runs"] == 60 and summ["rmse_p50_m"] <= summ["rmse_p95_m"] <= summ["rmse_p99_m"]
    failed = [r for r in recs if r["failed"]]
    flown = [r for r in recs if not r["failed"]]
    assert all(r["crashed"] or r["max_err_m"] > 0.85 for r in failed)
    assert all(not r["crashed"] and r["max_err_m"] <= 0.85 for r in flown)
    crashed = [r for r in failed if r["crashed"]]
    assert 2 <= len(crashed) < len(failed) < 10, (len(crashed), len(failed))

    def by_err(rs):
        return sorted(rs, key=lambda r: -r["max_err_m"])
    w = worst_runs(recs)
    assert [r["index"] for r in w] == [r["index"] for r in (by_err(failed) + by_err(flown))[:10]]
    # failed first: a crash with a small error comes before a run that flew with a larger one
    assert min(r["max_err_m"] for r in crashed) < max(r["max_err_m"] for r in w[len(failed):])
    assert [r["index"] for r in worst_runs(recs, 3)] == [r["index"] for r in w[:3]]


def _fast(draw):
    global STANDIN_WALL_S
    old, STANDIN_WALL_S = STANDIN_WALL_S, 0.0
    try:
        return standin_flight(draw)
    finally:
        STANDIN_WALL_S = old


# ---------------------------------------------------------------------------------------------------
def test_local_cluster_survives_a_killed_worker(tmp_path):
    """2 worker processes, 6 runs; one worker is SIGKILLed while it flies: every run is recorded exactly
    once, and the records equal a serial run of the same seeds."""
    from distributed import Client, LocalCluster

    spec = parse_spec(DOC)
    killed = {}
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address="127.0.0.1:0") as cluster, Client(cluster) as client:
        pids = client.run(os.getpid)                          # {worker address: pid}, processes started here
        assert len(pids) == 2

        def kill_one(rec):
            if killed:
                return
            time.sleep(STANDIN_WALL_S / 3)                   # the other worker is mid-way through a run
            busy = {a: keys for a, keys in client.processing().items() if keys and a in pids}
            other = [a for a in busy if pids[a] != int(rec["worker"].rsplit(":", 1)[1])]
            addr = (other or list(busy))[0]
            killed["keys"] = list(busy[addr])
            killed["pid"] = pids[addr]
            os.kill(pids[addr], signal.SIGKILL)
        res = run_campaign(spec, tmp_path / "c", client=client, flight=standin_flight, progress=False,
                           on_record=kill_one, flush_every=1)
        assert killed["keys"]                                 # it died with a run in hand
        alive = client.run(os.getpid)
        assert killed["pid"] not in alive.values()
    recs = RecordStore(tmp_path / "c").read()
    assert [r["index"] for r in recs] == list(range(6))
    raw = RecordStore(tmp_path / "c")
    import pyarrow as pa
    import pyarrow.parquet as pq
    tbl = pa.concat_tables([pq.read_table(p) for p in sorted(raw.dir.glob("part-*.parquet"))],
                           promote_options="default")
    assert sorted(tbl.column("index").to_pylist()) == list(range(6))        # stored exactly once
    assert res.flown == 6
    serial = run_serial(spec, flight=_fast)
    assert [deterministic(r) for r in recs] == [deterministic(r) for r in serial]
    lost = {int(str(k).rsplit("-", 1)[1]) for k in killed["keys"]}
    assert all(r["worker"] != f"{os.uname().nodename}:{killed['pid']}" for r in recs if r["index"] in lost)


def test_resume_flies_only_the_missing_runs(tmp_path):
    from distributed import Client, LocalCluster

    spec = parse_spec(dict(DOC, runs=4))
    # threads in this process (in-process transport, no socket)
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                      dashboard_address="127.0.0.1:0") as cluster, Client(cluster) as client:
        run_campaign(spec, tmp_path / "c", client=client, flight=_fast, progress=False, flush_every=2, flush_s=1e9)
        store = RecordStore(tmp_path / "c")
        full = store.read()
        # an interrupted campaign: the last part never got written
        parts = sorted(store.dir.glob("part-*.parquet"))
        assert len(parts) == 2
        parts[-1].unlink()
        kept = {r["index"] for r in RecordStore(tmp_path / "c").read()}
        assert len(kept) == 2
        with pytest.raises(FileExistsError):
            run_campaign(spec, tmp_path / "c", client=client, flight=_fast, progress=False)
        res = run_campaign(spec, tmp_path / "c", client=client, flight=_fast, progress=False, resume=True)
        assert res.flown == 2
        assert [deterministic(r) for r in res.records] == [deterministic(r) for r in full]
        # extending the campaign by more runs
        res = run_campaign(spec.with_overrides(runs=6), tmp_path / "c", client=client, flight=_fast,
                           progress=False, resume=True)
        assert res.flown == 2 and [r["index"] for r in res.records] == list(range(6))
        with pytest.raises(ValueError):
            run_campaign(spec.with_overrides(seed=99), tmp_path / "c", client=client, flight=_fast,
                         progress=False, resume=True)


# ---------------------------------------------------------------------------------------------------
def _chromium():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        p = shutil.which(name)
        if p:
            return p
    return None


def test_report_renders_in_headless_chromium(tmp_path):
    spec = parse_spec(dict(DOC, runs=40))
    out = tmp_path / "c"
    out.mkdir()
    (out / "spec.yaml").write_text(spec.to_yaml())
    store = RecordStore(out)
    for i in range(40):
        store.add(_fast(make_draw(spec, i)))
    store.flush()
    page = write_report(out)
    for png in ("cdf_error.png", "failure_rate.png", "sensitivity.png"):
        assert (out / png).stat().st_size > 5000
    text = page.read_text()
    assert "http://" not in text and "https://" not in text            # self-contained
    exe = _chromium()
    if exe is None:
        pytest.skip("no Chromium on this machine (Debian: apt-get install -y chromium); the report was "
                    "written and checked as text only")
    prof = tmp_path / "chromium-profile"
    cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-dev-shm-usage",
           f"--user-data-dir={prof}", "--dump-dom", page.as_uri()]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=90)
    assert r.returncode == 0, r.stderr[-2000:]
    dom = r.stdout
    assert dom.count('src="data:image/png;base64,') == 3
    for fid in ("fig-cdf_error", "fig-failure_rate", "fig-sensitivity"):
        assert f'id="{fid}"' in dom
    assert 'id="worst-runs"' in dom
    worst = dom.split('id="worst-runs"', 1)[1].split("</table>", 1)[0]
    assert worst.count("<tr>") == 11                                   # header + 10 runs
    assert worst.count("./quad campaign --replay ") == 10
    # the browser decodes the figures: a screenshot of the page is not blank
    shot = tmp_path / "shot.png"
    r = subprocess.run([exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                        "--disable-component-update", "--disable-sync", "--no-first-run",
                        "--disable-dev-shm-usage", f"--user-data-dir={prof}", "--window-size=1100,1400",
                        f"--screenshot={shot}", page.as_uri()], capture_output=True, text=True, timeout=90)
    assert r.returncode == 0 and shot.exists(), r.stderr[-2000:]
    import matplotlib.image as mpimg
    img = mpimg.imread(shot)
    assert img.std() > 0.05


def test_spearman_matches_scipy():
    from scipy.stats import spearmanr

    from quad_bringup.campaign.report import spearman
    rng = np.random.default_rng(0)
    x = rng.normal(size=80)
    y = x + rng.normal(size=80)
    y[:10] = y[0]                                       # ties
    rho, p = spearman(x, y)
    ref = spearmanr(x, y)
    assert rho == pytest.approx(ref.statistic, abs=1e-12)
    assert p < 1e-6 and ref.pvalue < 1e-6               # the normal approximation is coarse in the far tail
    y = x + 4.0 * rng.normal(size=80)
    rho, p = spearman(x, y)
    ref = spearmanr(x, y)
    assert p == pytest.approx(ref.pvalue, rel=0.2, abs=0.01)
    assert spearman(np.ones(5), np.arange(5.0)) == (0.0, 1.0)


def test_faults_become_sim_loop_events():
    from quad_bringup.campaign.runner import fault_events
    from quad_bringup.sim_loop import EVENT_KINDS
    ev = fault_events({"arm_mass": {"mass_kg": 0.12, "rotor": 3, "t_s": 1.5, "below_m": 0.0},
                       "vision_dropout": {"duration_s": 0.4, "t_s": 2.0},
                       "rotor_thrust_loss": {"share": 0.25, "rotor": 2, "t_s": 3.0}})
    by = {e.kind: e for e in ev}
    assert set(by) <= set(EVENT_KINDS)
    assert by["attach_mass"].t == 1.5 and by["attach_mass"].args == {"mass_kg": 0.12, "rotor": 3, "below_m": 0.0}
    assert by["dropout"].args == {"sensor": "vision", "duration_s": 0.4}
    assert by["rotor_thrust"].args == {"rotor": 2, "fraction": 0.75}


def test_targets_the_sim_loop_cannot_apply_stay_out_of_the_draws():
    import inspect

    from quad_bringup.campaign.runner import NAMESPACE_HOOKS, applicable
    from quad_bringup.sim_loop import fly
    kws = set(inspect.signature(fly).parameters)
    spec = parse_spec(DOC)
    s2, dropped = applicable(spec)
    assert ("vehicle.mass" in dropped) == (NAMESPACE_HOOKS["vehicle"] not in kws)
    assert ("init.position" in dropped) == (NAMESPACE_HOOKS["init"] not in kws)
    assert "rotor.gain" not in dropped and "sim.vicon_latency_s" not in dropped
    d = make_draw(s2, 0)
    assert not any(k.split("[")[0] in dropped for k in d["params"])
    assert d["sim"]["rotor_gain"] == make_draw(spec, 0)["sim"]["rotor_gain"]


def test_campaign_on_a_dask_scheduler_started_with_dasks_own_commands(tmp_path):
    """`dask scheduler` + `dask worker` (loopback), the runner given only the scheduler address."""
    import socket

    def free_port():
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            return s.getsockname()[1]
    port = free_port()
    addr = f"tcp://127.0.0.1:{port}"
    dask = str(Path(sys.executable).with_name("dask"))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(__file__).parent)] + sys.path))
    procs = []
    try:
        procs.append(subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                                       "--dashboard-address", "127.0.0.1:0"], env=env, stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL, start_new_session=True))
        procs.append(subprocess.Popen([dask, "worker", addr, "--nworkers", "2", "--nthreads", "1",
                                       "--host", "127.0.0.1", "--dashboard-address", "127.0.0.1:0"], env=env,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True))
        from distributed import Client
        with Client(addr, timeout="60s") as c:
            c.wait_for_workers(2, timeout=120)
        spec = parse_spec(dict(DOC, runs=4))
        res = run_campaign(spec, tmp_path / "c", scheduler=addr, flight=standin_flight, progress=False)
        assert [r["index"] for r in res.records] == [0, 1, 2, 3]
        assert res.workers == 2
        assert [deterministic(r) for r in res.records] == [deterministic(r) for r in run_serial(spec, flight=_fast)]
    finally:
        for p in reversed(procs):                       # stop what this test started, by PID
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)
