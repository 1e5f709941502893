"""Campaign specs: which flight to fly, which uncertain parameters to disperse and how.

A spec is a YAML file (``config/campaigns/*.yaml``)::

    name: nominal_dispersion
    runs: 200                      # default of --runs
    seed: 1                        # campaign seed (default of --seed)
    flight:                        # one sim-loop flight per run (quad_bringup.sim_loop.fly)
      mission: figure8             # any flight key may be a list: one value is chosen per run (uniformly)
      sensors: vicon               # vicon | webcam | gps
      design: b2
      l1: true
      vehicle: hummingbird
      laps: 1.0                    # mission laps (a flight: arm, take off, mission, land, as ./quad fly)
    failure:                       # besides a crash / divergence, a run fails when a metric exceeds its limit
      max_err_m: 0.5
    dispersions:                   # target: distribution
      vehicle.mass: {normal: [0.0, 0.05], mode: rel}
      vehicle.cg_offset: {normal: [0.0, 0.005], size: 3, mode: add}
      rotor.gain: {normal: [1.0, 0.03], size: 4}
      wind.speed: {uniform: [0.0, 3.0]}
    faults:                        # one-off events, each present with its probability
      arm_mass: {probability: 0.1, mass_kg: {uniform: [0.05, 0.18]}, rotor: {choice: [1, 2, 3, 4]},
                 t_s: {uniform: [2.0, 5.0]}}

Distributions (one key names the law): ``fixed: v``, ``uniform: [lo, hi]``, ``normal: [mean, std]``,
``truncnormal: [mean, std, lo, hi]`` (re-drawn outside [lo, hi]), ``lognormal: [mu, sigma]`` (of the
natural log), ``choice: [a, b, ...]``. Modifiers: ``size`` (independent draws per axis / rotor),
``mode`` how the draw x combines with the nominal value v0: ``abs`` (x, default), ``rel`` (v0 (1 + x)),
``scale`` (v0 x), ``add`` (v0 + x).

Targets (the namespace says where the value goes; :data:`TARGETS` documents each):

* ``vehicle.<field>``: the plant's :class:`quad_common.vehicle.VehicleParams` (mass, inertia, cg_offset,
  arm_length, k_n, k_m, tau_motor, drag...). The flight controller keeps the nominal vehicle, so a
  dispersion is a model error the controller has to cope with (thesis §7.1).
* ``sim.<key>``: any simulator parameter of ``quad_sim.simulator.SIM_PARAMS`` (sensor noise, biases,
  vision latency and noise, GPS error, turbulence, ...). Drawn values are clipped to the parameter's
  range, so every draw is a parameter set the simulator accepts.
* ``rotor.gain``: per-rotor thrust factor on k_n (``sim.rotor_gain``); ``rotor.moment_gain``: per-rotor
  factor on the yaw-moment constant k_m (``sim.rotor_moment_gain``); ``rotor.speed_limit``: per-rotor
  ceiling of the normalised rotor speed, n <= limit (``sim.rotor_speed_limit``).
* ``wind.speed`` (m/s) and ``wind.from_deg`` (direction the mean wind blows from, clockwise from
  north): the horizontal mean wind; ``wind.down`` (m/s, NED down component).
* ``init.position`` (m, NED), ``init.attitude`` (rad, roll/pitch/yaw), ``init.rate`` (rad/s, FRD):
  errors of the state the mission starts from (the sim loop's ``initial_error``: a step of the true
  state at the mission's start, after the take-off).

Stack parameters (fixed for every run, not dispersed): ``stack: {node: {param: value}}`` over the flight
stack's configuration (``config/stack.yaml``; dotted names for nested parameters), as ``./quad fly``'s
overrides, e.g. the delay a user would configure for fixes stamped at arrival::

    stack:
      position_observer: {vision_delay.initial: 0.04}

Faults: ``arm_mass`` (mass_kg, rotor, t_s), ``vision_dropout`` (duration_s, t_s), ``rotor_thrust_loss``
(share of the rotor's thrust lost, rotor, t_s); ``t_s`` counts from the mission's start (after take-off).
Each field is a distribution (or a plain value).
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from pathlib import Path

import yaml

__all__ = ["CampaignSpec", "SpecError", "Distribution", "load_spec", "TARGETS", "FAULTS", "FLIGHT_DEFAULTS"]


class SpecError(ValueError):
    """A campaign spec names an unknown target or law, or has a malformed value."""


LAWS = ("fixed", "uniform", "normal", "truncnormal", "lognormal", "choice")
MODES = ("abs", "rel", "scale", "add")

#: flight settings of a run and their defaults
FLIGHT_DEFAULTS = {"mission": "figure8", "sensors": "vicon", "design": "b2", "l1": True,
                   "vehicle": "hummingbird", "laps": 1.0, "speed": None, "altitude": 1.0}

#: fixed targets outside the vehicle / sim namespaces: name -> (size, unit, meaning)
TARGETS = {
    "rotor.gain": (4, "-", "per-rotor thrust factor on k_n (sim.rotor_gain)"),
    "rotor.moment_gain": (4, "-", "per-rotor factor on the yaw-moment constant k_m (sim.rotor_moment_gain)"),
    "rotor.speed_limit": (4, "-", "per-rotor ceiling of the normalised rotor speed (sim.rotor_speed_limit)"),
    "wind.speed": (1, "m/s", "horizontal mean wind speed"),
    "wind.from_deg": (1, "deg", "direction the mean wind blows from, clockwise from north"),
    "wind.down": (1, "m/s", "vertical mean wind, NED down"),
    "init.position": (3, "m", "initial position error, NED"),
    "init.attitude": (3, "rad", "initial roll, pitch, yaw error"),
    "init.rate": (3, "rad/s", "initial body-rate error, FRD"),
}

#: faults and their fields (field -> default value)
FAULTS = {
    "arm_mass": {"mass_kg": 0.18, "rotor": 1, "t_s": 2.0, "below_m": 0.0},
    "vision_dropout": {"duration_s": 1.0, "t_s": 2.0},
    "rotor_thrust_loss": {"share": 0.2, "rotor": 1, "t_s": 2.0},
}


@dataclass(frozen=True)
class Distribution:
    """One law with its parameters, modifiers ``size`` and ``mode``."""
    law: str
    args: tuple
    size: int = 1
    mode: str = "abs"

    @classmethod
    def parse(cls, where: str, raw) -> "Distribution":
        if not isinstance(raw, dict):
            return cls("fixed", (raw,))
        laws = [k for k in raw if k in LAWS]
        extra = [k for k in raw if k not in LAWS and k not in ("size", "mode")]
        if len(laws) != 1 or extra:
            raise SpecError(f"{where}: give exactly one law of {list(LAWS)} plus optional size/mode, got {raw!r}")
        law = laws[0]
        a = raw[law]
        args = tuple(a) if isinstance(a, (list, tuple)) else (a,)
        need = {"fixed": 1, "uniform": 2, "normal": 2, "truncnormal": 4, "lognormal": 2}
        if law in need and len(args) != need[law]:
            raise SpecError(f"{where}: '{law}' takes {need[law]} values, got {a!r}")
        if law == "choice" and not args:
            raise SpecError(f"{where}: 'choice' needs at least one value")
        if law != "choice" and law != "fixed":
            if not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in args):
                raise SpecError(f"{where}: '{law}' values must be finite numbers, got {a!r}")
        if law == "uniform" and args[1] < args[0]:
            raise SpecError(f"{where}: uniform [lo, hi] needs lo <= hi")
        if law in ("normal", "lognormal", "truncnormal") and args[1] < 0:
            raise SpecError(f"{where}: standard deviation must be >= 0")
        if law == "truncnormal" and not args[2] <= args[3]:
            raise SpecError(f"{where}: truncnormal [mean, std, lo, hi] needs lo <= hi")
        size = raw.get("size", 1)
        if not (isinstance(size, int) and 1 <= size <= 16):
            raise SpecError(f"{where}: size must be an integer in 1..16")
        mode = raw.get("mode", "abs")
        if mode not in MODES:
            raise SpecError(f"{where}: mode must be one of {list(MODES)}")
        return cls(law, args, size, mode)

    def sample(self, rng):
        """One draw (a float / choice, or a list of ``size`` of them) from the numpy Generator ``rng``."""
        vals = [self._one(rng) for _ in range(self.size)]
        return vals[0] if self.size == 1 else vals

    def _one(self, rng):
        a = self.args
        if self.law == "fixed":
            return a[0]
        if self.law == "uniform":
            return float(rng.uniform(a[0], a[1]))
        if self.law == "normal":
            return float(rng.normal(a[0], a[1]))
        if self.law == "lognormal":
            return float(rng.lognormal(a[0], a[1]))
        if self.law == "truncnormal":
            for _ in range(1000):
                x = float(rng.normal(a[0], a[1]))
                if a[2] <= x <= a[3]:
                    return x
            return float(min(max(a[0], a[2]), a[3]))   # guard: a window far in the tail
        return a[int(rng.integers(len(a)))]          # choice

    def combine(self, nominal, x):
        """The value the draw ``x`` stands for given the nominal value (``mode``)."""
        if self.mode == "abs":
            return x
        if isinstance(nominal, (list, tuple)):
            xs = x if isinstance(x, list) else [x] * len(nominal)
            if len(xs) != len(nominal):
                raise SpecError(f"draw of size {len(xs)} for a nominal of size {len(nominal)}")
            return [self._comb(float(n), float(v)) for n, v in zip(nominal, xs)]
        if isinstance(x, list):
            return [self._comb(float(nominal), float(v)) for v in x]
        return self._comb(float(nominal), float(x))

    def _comb(self, n: float, x: float) -> float:
        if self.mode == "rel":
            return n * (1.0 + x)
        if self.mode == "scale":
            return n * x
        return n + x


@dataclass
class CampaignSpec:
    name: str
    runs: int
    seed: int
    flight: dict
    failure: dict
    dispersions: dict = field(default_factory=dict)      # target -> Distribution
    faults: dict = field(default_factory=dict)           # fault -> {"probability": p, field: Distribution}
    stack: dict = field(default_factory=dict)            # node -> {param: value}: fixed stack overrides
    description: str = ""
    raw: dict = field(default_factory=dict)               # the document as loaded (written next to the records)

    def with_overrides(self, runs: int | None = None, seed: int | None = None) -> "CampaignSpec":
        s = copy.deepcopy(self)
        if runs is not None:
            s.runs = int(runs)
            s.raw["runs"] = int(runs)
        if seed is not None:
            s.seed = int(seed)
            s.raw["seed"] = int(seed)
        return s

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.raw, sort_keys=False)


def _target_known(name: str) -> bool:
    if name in TARGETS:
        return True
    ns, _, key = name.partition(".")
    if ns == "vehicle":
        from quad_common.vehicle import VEHICLE_PARAMS
        return any(s.name == key for s in VEHICLE_PARAMS)
    if ns == "sim":
        from quad_sim.simulator import SIM_PARAMS
        return any(s.name == key for s in SIM_PARAMS)
    return False


def _parse_stack(raw, flight: dict, where: str) -> dict:
    """The spec's ``stack`` overrides, checked as the flight stack checks its parameters: every sensor
    profile, design and vehicle the flight section names builds a stack with them (``SpecError`` with the
    parameter layer's message otherwise), so no run can fail on a refused parameter."""
    if raw is None:
        return {}
    from quad_bringup.flight_stack import STACK_NODES, FlightStack, load_params
    from quad_common.params import ParamError

    if not isinstance(raw, dict):
        raise SpecError(f"{where}: stack must be a mapping of node -> {{parameter: value}}")
    stack = {}
    for node, params in raw.items():
        if node not in STACK_NODES:
            raise SpecError(f"{where}: stack.{node}: unknown node (known: {list(STACK_NODES)})")
        if not isinstance(params, dict) or not all(isinstance(k, str) for k in params):
            raise SpecError(f"{where}: stack.{node} must be a mapping of parameter -> value")
        stack[node] = dict(params)

    def values(k):
        v = flight[k]
        return list(v) if isinstance(v, (list, tuple)) else [v]
    for sensors in values("sensors"):
        for design in values("design"):
            for vehicle in values("vehicle"):
                try:
                    vp, params = load_params(str(sensors), str(design), True, str(vehicle), overrides=stack)
                    FlightStack(vp, params, str(sensors), str(design), True)
                except (ParamError, ValueError, KeyError, TypeError) as e:
                    raise SpecError(f"{where}: stack: {e}") from None
    return stack


def parse_spec(doc: dict, where: str = "spec") -> CampaignSpec:
    if not isinstance(doc, dict):
        raise SpecError(f"{where}: a mapping expected")
    known = {"name", "description", "runs", "seed", "flight", "failure", "dispersions", "faults", "stack"}
    bad = sorted(set(doc) - known)
    if bad:
        raise SpecError(f"{where}: unknown top-level keys {bad} (known: {sorted(known)})")
    flight = dict(FLIGHT_DEFAULTS)
    fl = doc.get("flight") or {}
    bad = sorted(set(fl) - set(FLIGHT_DEFAULTS))
    if bad:
        raise SpecError(f"{where}: unknown flight keys {bad} (known: {sorted(FLIGHT_DEFAULTS)})")
    flight.update(fl)
    for k, v in flight.items():
        if isinstance(v, (list, tuple)) and not v:
            raise SpecError(f"{where}: flight.{k} is an empty list")
    for k in ("laps", "altitude"):
        vals = flight[k] if isinstance(flight[k], (list, tuple)) else [flight[k]]
        if not all(isinstance(v, (int, float)) and 0.0 < float(v) <= 100.0 for v in vals):
            raise SpecError(f"{where}: flight.{k} must be a number in (0, 100]")
    disp = {}
    for name, raw in (doc.get("dispersions") or {}).items():
        if not _target_known(name):
            raise SpecError(f"{where}: unknown dispersion target '{name}' (vehicle.<field>, sim.<parameter> or "
                            f"one of {sorted(TARGETS)})")
        d = Distribution.parse(f"{where}: dispersions.{name}", raw)
        want = TARGETS.get(name, (None,))[0]
        if want is not None and want > 1 and d.size not in (1, want) and d.mode == "abs":
            raise SpecError(f"{where}: dispersions.{name} has {want} components, size {d.size} given")
        disp[name] = d
    faults = {}
    for name, raw in (doc.get("faults") or {}).items():
        if name not in FAULTS:
            raise SpecError(f"{where}: unknown fault '{name}' (known: {sorted(FAULTS)})")
        raw = dict(raw or {})
        p = raw.pop("probability", 1.0)
        if not (isinstance(p, (int, float)) and 0.0 <= p <= 1.0):
            raise SpecError(f"{where}: faults.{name}.probability must be in [0, 1]")
        bad = sorted(set(raw) - set(FAULTS[name]))
        if bad:
            raise SpecError(f"{where}: unknown fields {bad} of fault '{name}' (known: {sorted(FAULTS[name])})")
        f = {"probability": float(p)}
        for k, dflt in FAULTS[name].items():
            f[k] = Distribution.parse(f"{where}: faults.{name}.{k}", raw.get(k, dflt))
        faults[name] = f
    failure = dict(doc.get("failure") or {})
    for k, v in failure.items():
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise SpecError(f"{where}: failure.{k} must be a positive number")
    runs = doc.get("runs", 100)
    seed = doc.get("seed", 1)
    if not (isinstance(runs, int) and runs >= 1):
        raise SpecError(f"{where}: runs must be a positive integer")
    if not (isinstance(seed, int) and seed >= 0):
        raise SpecError(f"{where}: seed must be a non-negative integer")
    stack = _parse_stack(doc.get("stack"), flight, where)
    return CampaignSpec(name=str(doc.get("name", "campaign")), runs=runs, seed=seed, flight=flight,
                        failure=failure, dispersions=disp, faults=faults, stack=stack,
                        description=str(doc.get("description", "")), raw=copy.deepcopy(doc))


def load_spec(path: str | Path) -> CampaignSpec:
    """Read and check a campaign spec (raises :class:`SpecError` with the offending key)."""
    p = Path(path)
    return parse_spec(yaml.safe_load(p.read_text()), where=str(p))
