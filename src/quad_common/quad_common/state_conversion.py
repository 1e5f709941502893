"""Moved: the flatness conversions are :mod:`quad_reference.flatness`. This name re-exports them only for
``bench/thesis.py``, which still imports it."""
from quad_reference.flatness import *  # noqa: F401,F403
from quad_reference.flatness import THRUST_GUARD_FRACTION, flat9, thrust_guard  # noqa: F401
