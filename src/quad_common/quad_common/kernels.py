"""Optional compiled kernels: ``numba`` ``@njit(cache=True)`` when it is installed and enabled, else nothing.

The hot per-sample arithmetic of a core (the plant's RK4 step, an estimator's covariance propagation)
can be written once as a kernel on flat float64 arrays and compiled by numba. The core object keeps
its interface and its pure-Python code path; it calls the compiled kernel only when :func:`enabled`
says so, and the two paths give the same results (tests compare them to 1e-12).

* numba is optional: it is not among the pinned requirements, and without it every core runs its
  pure-Python path.
* Opt-in: ``QUAD_KERNELS=1`` in the environment enables the compiled kernels where numba is
  importable; unset or ``0``, every core runs its Python path. The setting is read once, at import.
  (The kernels cover the plant's RK4 step and the AHRS covariance propagation: about 1.1x on a whole
  sim-loop flight, docs/campaign.md "Throughput".)
* ``cache=True``: the machine code is cached next to the module (``__pycache__``), so only the first
  process after an edit pays the compile time; :func:`status` reports whether numba is in use.
* No fastmath: the compiled code does the same IEEE operations in the same order as the Python one
  (no reassociation, no fused multiply-add), so the two paths agree to rounding.
"""
from __future__ import annotations

import os

try:                                    # optional dependency
    import numba as _numba
except ImportError:                     # pragma: no cover - depends on the environment
    _numba = None

_WANTED = os.environ.get("QUAD_KERNELS", "0").strip().lower() not in ("0", "false", "no", "off")
_ENABLED = _numba is not None and _WANTED


def enabled() -> bool:
    """True when the compiled kernels are in use (numba importable and ``QUAD_KERNELS=1``)."""
    return _ENABLED


def njit(fn):
    """``numba.njit(cache=True)`` of ``fn`` when the kernels are enabled; ``fn`` unchanged otherwise."""
    if not _ENABLED:
        return fn
    return _numba.njit(cache=True, fastmath=False, error_model="numpy")(fn)


def status() -> dict:
    """{"numba": version or None, "enabled": bool} (what a benchmark records)."""
    return {"numba": getattr(_numba, "__version__", None), "enabled": _ENABLED}


__all__ = ["enabled", "njit", "status"]
