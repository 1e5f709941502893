"""ROS side of the parameters module: declare ParamSpecs on an rclpy node with ranges and
descriptions, refuse bad values at start and at run time, and report unknown keys."""
from __future__ import annotations

from typing import Iterable

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)

from rclpy.parameter import Parameter

from .params import ParamError, ParamSpec


def _descriptor(spec: ParamSpec) -> ParameterDescriptor:
    d = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
    if spec.choices:
        d.additional_constraints = f"one of {list(spec.choices)}"
    if spec.kind is float and (spec.lo is not None or spec.hi is not None):
        d.floating_point_range = [FloatingPointRange(
            from_value=float(spec.lo if spec.lo is not None else -1e300),
            to_value=float(spec.hi if spec.hi is not None else 1e300), step=0.0)]
    elif spec.kind is int and (spec.lo is not None or spec.hi is not None):
        d.integer_range = [IntegerRange(from_value=int(spec.lo if spec.lo is not None else -2**62),
                                        to_value=int(spec.hi if spec.hi is not None else 2**62), step=1)]
    elif spec.kind is list and (spec.lo is not None or spec.hi is not None):
        d.additional_constraints = f"each element in [{spec.lo}, {spec.hi}]"
    return d


def declare_specs(node, specs: Iterable[ParamSpec], prefix: str = "", on_change=None, check_change=None) -> dict:
    """Declare every spec (name ``prefix + spec.name``) and return {spec.name: value}.

    A bad value from a YAML file or ``-p`` override raises ParamError (the node's main
    turns it into a clear message and a non-zero exit). At run time a bad ``set_parameters``
    is refused with the same message; a good one calls ``on_change(name, value)``.
    """
    specs = list(specs)
    byname = {prefix + s.name: s for s in specs}
    values = {}
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

    overrides = getattr(node, "_parameter_overrides", None)
    for full, s in byname.items():
        ov = overrides.get(full) if overrides else None
        if s.kind is float and ov is not None and ov.type_ == Parameter.Type.INTEGER:
            # `-p thrust_full_scale:=14` or `14` in YAML is an INTEGER for rclpy, which a DOUBLE parameter
            # refuses: a whole number is a valid float, so the override is converted first
            overrides[full] = Parameter(full, Parameter.Type.DOUBLE, float(ov.value))
        try:
            p = node.declare_parameter(full, s.default, _descriptor(s))
        except (InvalidParameterValueException, InvalidParameterTypeException) as e:
            # rclpy's own range/type check fired first: report it in our words, naming the parameter
            ov = (getattr(node, "_parameter_overrides", {}) or {}).get(full)
            if ov is not None:
                bad = ov.value
                try:
                    s.check(bad)
                except ParamError as pe:
                    raise ParamError(f"{pe} (given as '{full}')") from e
            raise ParamError(f"parameter '{full}' refused: {e}") from e
        values[s.name] = s.check(p.value)

    def _cb(params):
        for p in params:
            s = byname.get(p.name)
            if s is None:
                continue
            try:
                v = s.check(p.value)
            except ParamError as e:
                return SetParametersResult(successful=False, reason=str(e))
            if s.read_only:
                return SetParametersResult(successful=False, reason=f"parameter '{p.name}' is read-only")
            if check_change is not None:
                try:
                    check_change(s.name, v)      # e.g. gains that break the time-scale separation
                except (ParamError, ValueError) as e:
                    return SetParametersResult(successful=False, reason=f"parameter '{p.name}' = {v!r} refused: {e}")
            values[s.name] = v
            if on_change is not None:
                on_change(s.name, v)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(_cb)
    return values


def report_unknown_overrides(node, ignore_prefixes: Iterable[str] = ()) -> list[str]:
    """Log and return parameter overrides (from YAML or -p) that no spec declared (keys under
    ``ignore_prefixes``, e.g. the shared ``vehicle.*`` in a node without a vehicle model, are not reported)."""
    overrides = getattr(node, "_parameter_overrides", {}) or {}
    declared = set(node._parameters.keys()) if hasattr(node, "_parameters") else set()
    ignore = tuple(ignore_prefixes)
    unknown = sorted(k for k in overrides if k not in declared and k != "use_sim_time"
                     and not (ignore and k.startswith(ignore)))
    for k in unknown:
        node.get_logger().warn(f"unknown parameter '{k}' in the configuration is ignored")
    return unknown
