"""The one parameters module: typed, ranged parameter specs and YAML loading.

A :class:`ParamSpec` carries the name, default, range/choices and description of one
parameter. Pure cores validate plain dicts with :func:`validate`; nodes declare the
same specs as ROS parameters through ``quad_common.ros_params``. YAML files in
``config/`` are ROS 2 parameter files: ``/**`` (all nodes) and ``<node_name>``
sections holding ``ros__parameters``; nested mappings flatten to dotted names.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable, Mapping


class ParamError(ValueError):
    """A parameter value is of the wrong type, out of range, or unknown."""


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: Any
    description: str
    lo: float | None = None
    hi: float | None = None
    choices: tuple | None = None
    read_only: bool = False

    @property
    def kind(self) -> type:
        d = self.default
        if isinstance(d, bool):
            return bool
        if isinstance(d, int):
            return int
        if isinstance(d, float):
            return float
        if isinstance(d, str):
            return str
        if isinstance(d, (list, tuple)):
            return list
        raise TypeError(f"unsupported default for {self.name}: {d!r}")

    def check(self, value: Any) -> Any:
        """Return the value coerced to the spec's type, or raise ParamError with a clear message."""
        k = self.kind
        where = f"parameter '{self.name}'"
        if k is bool:
            if not isinstance(value, bool):
                raise ParamError(f"{where} must be a bool, got {value!r}")
            return value
        if k is str:
            if not isinstance(value, str):
                raise ParamError(f"{where} must be a string, got {value!r}")
            if self.choices is not None and value not in self.choices:
                raise ParamError(f"{where} must be one of {list(self.choices)}, got {value!r}")
            return value
        if k is list:
            if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
                raise ParamError(f"{where} must be a list, got {value!r}")
            n = len(self.default)
            if n and len(value) != n:
                raise ParamError(f"{where} must have {n} elements, got {len(value)}")
            out = []
            for x in value:
                if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                    raise ParamError(f"{where} elements must be finite numbers, got {x!r}")
                self._range(float(x))
                out.append(float(x))
            return out
        # numeric
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParamError(f"{where} must be a number, got {value!r}")
        if k is int and not float(value).is_integer():
            raise ParamError(f"{where} must be an integer, got {value!r}")
        if not math.isfinite(value):
            raise ParamError(f"{where} must be finite, got {value!r}")
        self._range(float(value))
        return int(value) if k is int else float(value)

    def _range(self, x: float) -> None:
        if (self.lo is not None and x < self.lo) or (self.hi is not None and x > self.hi):
            raise ParamError(
                f"parameter '{self.name}' = {x!r} is out of range [{self.lo}, {self.hi}]: {self.description}")


def validate(specs: Iterable[ParamSpec], values: Mapping[str, Any], *, allow_unknown: bool = False,
             prefix: str = "") -> dict:
    """Check ``values`` against ``specs`` and return a complete dict (defaults filled in).

    Keys are spec names (optionally under ``prefix``). Unknown keys raise ParamError unless
    ``allow_unknown``.
    """
    specs = list(specs)
    out = {s.name: s.default for s in specs}
    byname = {s.name: s for s in specs}
    for key, val in values.items():
        name = key[len(prefix):] if prefix and key.startswith(prefix) else key
        if name not in byname:
            if prefix and not key.startswith(prefix):
                continue
            if allow_unknown:
                continue
            raise ParamError(f"unknown parameter '{key}' (known: {sorted(byname)})")
        out[name] = byname[name].check(val)
    return out


def unknown_keys(specs: Iterable[ParamSpec], values: Mapping[str, Any]) -> list[str]:
    names = {s.name for s in specs}
    return sorted(k for k in values if k not in names)


def flatten(d: Mapping[str, Any], prefix: str = "") -> dict:
    """{'a': {'b': 1}} -> {'a.b': 1}."""
    out: dict = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


def load_yaml(path: str, node_name: str | None = None) -> dict:
    """Read a ROS 2 parameter file and return the flattened parameters a node would get.

    Merges the ``/**`` section and (if given) the ``node_name`` section; the node's own
    section wins.
    """
    import yaml

    with open(path, encoding="utf-8") as f:
        doc = yaml.safe_load(f) or {}
    if not isinstance(doc, Mapping):
        raise ParamError(f"{path}: top level must be a mapping")
    out: dict = {}
    for section in ("/**", node_name):
        if section is None or section not in doc:
            continue
        body = doc[section]
        if not isinstance(body, Mapping) or "ros__parameters" not in body:
            raise ParamError(f"{path}: section '{section}' has no 'ros__parameters'")
        out.update(flatten(body["ros__parameters"] or {}))
    return out
