"""ROS messages <-> plain Python data and YAML, as ros2cli's ``rosidl_runtime_py`` does (that package is not in
the wheels): :func:`to_data` for ``topic echo`` / ``service call`` output, :func:`fill` for the YAML values
of ``service call`` / ``topic pub``, :func:`to_yaml` for the printed block."""
from __future__ import annotations

import array
import math

import yaml


def is_message(x) -> bool:
    return hasattr(type(x), "get_fields_and_field_types") and hasattr(x, "get_fields_and_field_types")


def _scalar(v, no_str: bool, trunc: int | None):
    if isinstance(v, float):
        return v if math.isfinite(v) else str(v)   # YAML would print .nan; keep the ros2cli spelling
    if isinstance(v, str):
        if no_str:
            return "<string length: <%d>>" % len(v)
        if trunc is not None and len(v) > trunc:
            return v[:trunc] + "..."
        return v
    if isinstance(v, bytes):
        return list(v)
    return v


def to_data(msg, *, no_arr: bool = False, no_str: bool = False, truncate: int | None = 128):
    """A message as nested dicts/lists of Python scalars (field order kept); arrays longer than ``truncate``
    are cut and marked with '...'; ``no_arr`` / ``no_str`` print only their length."""
    if is_message(msg):
        return {f: to_data(getattr(msg, f), no_arr=no_arr, no_str=no_str, truncate=truncate)
                for f in msg.get_fields_and_field_types()}
    if isinstance(msg, (list, tuple, array.array)) or type(msg).__name__ == "ndarray":
        seq = list(msg.tolist() if hasattr(msg, "tolist") else msg)
        if no_arr:
            return "<sequence type: , length: %d>" % len(seq)
        cut = truncate is not None and len(seq) > truncate
        out = [to_data(x, no_arr=no_arr, no_str=no_str, truncate=truncate) for x in seq[: truncate if cut else None]]
        if cut:
            out.append("...")
        return out
    return _scalar(msg, no_str, truncate)


class _Dumper(yaml.SafeDumper):
    pass


def _repr_str(dumper, s):
    return dumper.represent_scalar("tag:yaml.org,2002:str", s, style="'" if s == "" or s.strip() != s else None)


_Dumper.add_representer(str, _repr_str)


def to_yaml(data, flow: bool = False) -> str:
    """Block YAML in field order (``flow``: one line per message)."""
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False, default_flow_style=flow, width=10 ** 6,
                     allow_unicode=True)


def get_field(data, path: str):
    """``a.b.c`` inside the data of a message (``topic echo --field``): KeyError names the missing part."""
    cur = data
    for part in path.split("."):
        if isinstance(cur, dict) and part in cur:
            cur = cur[part]
        else:
            raise KeyError(part)
    return cur


def parse_values(text: str | None) -> dict:
    """The VALUES argument: a YAML mapping ('{data: true}' or 'data: true'); empty -> {}."""
    if text is None or not text.strip():
        return {}
    try:
        v = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ValueError(f"not YAML ({str(e).splitlines()[0]})") from None
    if v is None:
        return {}
    if not isinstance(v, dict):
        raise ValueError("must be a YAML mapping such as \"{field: value}\"")
    return v


def fill(msg, values: dict, where: str = ""):
    """Set the fields of ``msg`` from a mapping (nested mappings for nested messages); ValueError names a field
    that does not exist or a value of the wrong type."""
    fields = msg.get_fields_and_field_types()
    for k, v in values.items():
        name = f"{where}{k}"
        if k not in fields:
            raise ValueError(f"'{name}' is not a field of {type(msg).__name__} (fields: {', '.join(fields)})")
        cur = getattr(msg, k)
        if is_message(cur):
            if not isinstance(v, dict):
                raise ValueError(f"'{name}' is a {type(cur).__name__} message: give a mapping")
            fill(cur, v, name + ".")
            continue
        ftype = fields[k]
        if isinstance(v, list) and "<" in ftype and "/" in ftype.split("<", 1)[1]:
            # sequence of messages
            inner = ftype.split("<", 1)[1].rstrip(">").split(",")[0]
            pkg, typ = inner.split("/")
            import importlib

            cls = getattr(importlib.import_module(f"{pkg}.msg"), typ)
            items = []
            for i, x in enumerate(v):
                m = cls()
                fill(m, x if isinstance(x, dict) else {}, f"{name}[{i}].")
                items.append(m)
            v = items
        elif isinstance(cur, float) and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        try:
            setattr(msg, k, v)
        except (TypeError, ValueError, AssertionError) as e:
            raise ValueError(f"'{name}' ({ftype}): {e}") from None
    return msg
