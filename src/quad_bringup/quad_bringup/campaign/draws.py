"""Reproducible draws: the parameters of run ``index`` of a campaign from (campaign seed, index) alone.

Every dispersed target and every fault field has its own random stream,
``numpy.random.SeedSequence(campaign_seed, spawn_key=(index, crc32(name)))`` (the child that
``SeedSequence(campaign_seed).spawn`` gives at position ``index``, split once more by name), so a
run's draw depends neither on the order the runs are flown in nor on which other targets a spec
disperses: adding a dispersion to a spec leaves the others' values of every run unchanged. The
simulator's own seed (sensor noise, turbulence) comes from the run's stream ``(index,)``.

A draw is a plain dict (picklable, JSON-able): what :func:`quad_bringup.campaign.runner.run_flight`
needs to fly the run, plus ``params``, the flat scalar columns of the record (``vehicle.mass``,
``sim.rotor_gain[2]``, ``fault.arm_mass``, ...), which the sensitivity ranking uses.
"""
from __future__ import annotations

import math
import zlib
from functools import lru_cache

import numpy as np

from .spec import CampaignSpec

__all__ = ["make_draw", "run_stream", "nominal_vehicle", "flat_columns", "ROTOR_TARGETS"]

#: per-rotor targets -> the simulator parameter they set (4 values, one per rotor)
ROTOR_TARGETS = {"rotor.gain": "rotor_gain", "rotor.moment_gain": "rotor_moment_gain",
                 "rotor.speed_limit": "rotor_speed_limit"}


def run_stream(campaign_seed: int, index: int, name: str | None = None) -> np.random.Generator:
    """The random stream of run ``index`` (``name``: one target's own stream)."""
    key = (int(index),) if name is None else (int(index), zlib.crc32(name.encode()))
    return np.random.default_rng(np.random.SeedSequence(int(campaign_seed), spawn_key=key))


def _sim_seed(campaign_seed: int, index: int) -> int:
    ss = np.random.SeedSequence(int(campaign_seed), spawn_key=(int(index),))
    return int(ss.generate_state(1, dtype=np.uint32)[0])


@lru_cache(maxsize=16)
def nominal_vehicle(name: str, sensors: str = "vicon"):
    """(VehicleParams, simulator parameters) of the nominal plant a run disperses around: what the sim
    loop's ``flight_stack.load_params`` gives the simulator for vehicle ``name`` and profile ``sensors``."""
    from quad_common.params import validate
    from quad_sim.simulator import SIM_PARAMS

    from ..flight_stack import load_params

    vp, params = load_params(sensors, vehicle=name)
    names = {s.name for s in SIM_PARAMS}
    sim = validate(SIM_PARAMS, {k: v for k, v in (params.get("simulator") or {}).items() if k in names})
    return vp, sim


def _spec_range(specs, key: str):
    for s in specs:
        if s.name == key:
            return s
    raise KeyError(key)


def _clip(spec, v):
    """Clip a drawn value into the parameter's range (lists element-wise): every draw is a parameter set
    the parameter layer accepts."""
    lo = -math.inf if spec.lo is None else spec.lo
    hi = math.inf if spec.hi is None else spec.hi
    if isinstance(v, list):
        return [float(min(max(float(x), lo), hi)) for x in v]
    if isinstance(spec.default, bool) or isinstance(spec.default, str):
        return v
    if isinstance(spec.default, int):
        return int(min(max(int(round(v)), lo), hi))
    return float(min(max(float(v), lo), hi))


def flat_columns(prefix: str, v) -> dict:
    """{'name': x} or {'name[0]': x0, ...}: one scalar record column per component."""
    if isinstance(v, (list, tuple)):
        return {f"{prefix}[{i}]": (float(x) if isinstance(x, (int, float)) else x) for i, x in enumerate(v)}
    if isinstance(v, bool) or v is None or isinstance(v, str):
        return {prefix: v}
    return {prefix: float(v)}


def make_draw(spec: CampaignSpec, index: int, campaign_seed: int | None = None) -> dict:
    """The parameters of run ``index`` (0-based) of ``spec`` with ``campaign_seed`` (default: the spec's)."""
    from quad_common.vehicle import VEHICLE_PARAMS
    from quad_sim.simulator import SIM_PARAMS

    seed = spec.seed if campaign_seed is None else int(campaign_seed)
    flight = dict(spec.flight)
    for k in sorted(flight):            # a list: one of its values per run, uniformly
        v = flight[k]
        if isinstance(v, (list, tuple)):
            flight[k] = v[int(run_stream(seed, index, f"flight.{k}").integers(len(v)))]
    vp0, sim0 = nominal_vehicle(flight["vehicle"], flight["sensors"])
    vehicle, sim, init, wind = {}, {}, {}, {}
    params: dict = {}
    for name in sorted(spec.dispersions):
        d = spec.dispersions[name]
        x = d.sample(run_stream(seed, index, name))
        ns, _, key = name.partition(".")
        if ns == "vehicle":
            v = _clip(_spec_range(VEHICLE_PARAMS, key), d.combine(getattr(vp0, key), x))
            vehicle[key] = v
        elif ns == "sim":
            v = _clip(_spec_range(SIM_PARAMS, key), d.combine(sim0[key], x))
            sim[key] = v
        elif name in ROTOR_TARGETS:         # per-rotor plant parameters (sim.rotor_*)
            key = ROTOR_TARGETS[name]
            v = _clip(_spec_range(SIM_PARAMS, key), d.combine(sim0[key], x if isinstance(x, list) else [x] * 4))
            sim[key] = v
            name = "sim." + key
        elif ns == "wind":
            v = d.combine(0.0, x)
            wind[key] = v
        else:  # init.*
            v = d.combine([0.0, 0.0, 0.0], x if isinstance(x, list) else [x] * 3)
            init[key] = [float(a) for a in v]
        params.update(flat_columns(name, v))
    if wind:
        spd = float(wind.get("speed", 0.0))
        frm = math.radians(float(wind.get("from_deg", 0.0)))
        base = list(sim.get("wind_mean", sim0["wind_mean"]))
        mean = [base[0] - spd * math.cos(frm), base[1] - spd * math.sin(frm),
                base[2] + float(wind.get("down", 0.0))]
        sim["wind_mean"] = _clip(_spec_range(SIM_PARAMS, "wind_mean"), mean)
    faults = {}
    for name in sorted(spec.faults):
        f = spec.faults[name]
        active = bool(run_stream(seed, index, f"fault.{name}").random() < f["probability"])
        params[f"fault.{name}"] = 1.0 if active else 0.0
        if not active:
            continue
        vals = {}
        for k, dist in f.items():
            if k == "probability":
                continue
            vals[k] = dist.sample(run_stream(seed, index, f"fault.{name}.{k}"))
        if "rotor" in vals:
            vals["rotor"] = int(min(max(int(vals["rotor"]), 1), 4))
        if "share" in vals:
            vals["share"] = float(min(max(float(vals["share"]), 0.0), 1.0))
        for k in ("mass_kg", "duration_s"):
            if k in vals:
                vals[k] = float(max(float(vals[k]), 1e-6 if k == "mass_kg" else 0.0))
        if "t_s" in vals:
            vals["t_s"] = float(max(float(vals["t_s"]), 0.0))
        faults[name] = vals
    return {"index": int(index), "campaign_seed": seed, "sim_seed": _sim_seed(seed, index),
            "flight": flight, "vehicle": vehicle, "sim": sim, "init": init, "faults": faults,
            "failure": dict(spec.failure), "params": params,
            "stack": {k: dict(v) for k, v in getattr(spec, "stack", {}).items()}}
