"""Position designs (thesis ch. 6): the one registry, the attitude laws of their inner loops, and the shared
pieces (:mod:`designs.base`).

Registry (the position-controller node, the outer loop of the flight core and the benches select a design
by name through it, nothing else builds one):

* :data:`REGISTRY` ``{name: class}``: ``'b2'`` (default, RD3 NDI + RD1, §6.1.2, :mod:`designs.b2`),
  ``'b1g'`` / ``'b1e'`` (RD2 + RD2 with the gravity vector / Euler angles, §6.1.1, :mod:`designs.b1`),
  ``'a'`` (non-cascaded RD4, §6.1.3, :mod:`designs.a`), ``'g1'``, ``'g2'`` (Backstepping with command
  filter, §6.2.1-6.2.2), ``'h'`` (command-filtered Backstepping, §6.2.3).
* :func:`make_position_controller` ``(design, vehicle, params=None, gains=None, heading_params=None)``;
  :func:`position_specs` ``(design)`` (the ``position.*`` parameter block); :data:`POSITION_DESIGNS`;
  :data:`INNER_MODE` (the inner-loop command mode of each design).
* :func:`make_attitude_law` ``(name, params=None)`` for the inner-loop attitude laws of the MODE_GRAVITY /
  MODE_ATTITUDE commands: ``'gravity_a'`` (default), ``'gravity_c'``, ``'gravity_c0'`` (c without the
  modification term), ``'gravity_d'`` (ch. 5 designs) and ``'euler'`` (§5.2); :func:`attitude_law_for`
  picks the one a position design needs.

Every design is a :class:`designs.base.PositionDesign`::

    ctrl = make_position_controller("g1", vehicle, params)
    ctrl.reset(f_b=None, thrust=None)        # also accepts a NavState as first argument
    cmd = ctrl.step(nav, ref, dt)            # -> InnerCommand (owned by ctrl, updated in place)
    ctrl.status()                            # dict of diagnostics

Adding a design: a new file ``designs/<name>.py`` with a ``PositionDesign`` subclass (``NAME``, ``MODE``,
``PARAMS = COMMON_PARAMS + [...]``, ``setup``, ``law``), one line in :data:`REGISTRY`; the node, the flight
core and the benches pick it up by name (see docs/architecture.md).

:class:`designs.stack.DesignStack` / :func:`designs.stack.closed_loop`: a design + its attitude law + the
rate loop on an ideal plant, for the design-comparison tests.
"""
from __future__ import annotations

from quad_common.types import MODE_ATTITUDE, MODE_GRAVITY
from quad_common.vehicle import VehicleParams

from .a import PositionRD4
from .b1 import PositionB1Euler, PositionB1Gravity
from .b2 import PositionControllerRD3
from .base import (COMMON_PARAMS, AccelConditioner, DesignInputs, LimitSet, PositionDesign,  # noqa: F401
                   accel_world, b2_bandwidth, limit_accel, pos_omega_spec, read_inputs, reset_args, spec_subset,
                   transpose9)
from .g1 import BacksteppingG1
from .g2 import BacksteppingG2
from .h import CommandFilteredBacksteppingH

#: the one design registry: name -> PositionDesign subclass
REGISTRY: dict[str, type[PositionDesign]] = {
    "b2": PositionControllerRD3,
    "b1g": PositionB1Gravity,
    "b1e": PositionB1Euler,
    "a": PositionRD4,
    "g1": BacksteppingG1,
    "g2": BacksteppingG2,
    "h": CommandFilteredBacksteppingH,
}
POSITION_DESIGNS = tuple(REGISTRY)
INNER_MODE = {name: cls.MODE for name, cls in REGISTRY.items()}
ATTITUDE_LAWS = ("gravity_a", "gravity_c", "gravity_c0", "gravity_d", "euler")


def design_class(design: str) -> type[PositionDesign]:
    try:
        return REGISTRY[design]
    except KeyError:
        raise ValueError(f"unknown position design {design!r}; known: {list(POSITION_DESIGNS)}") from None


def position_specs(design: str) -> list:
    """Parameter specs of a position design (the ``position.*`` block)."""
    return list(design_class(design).PARAMS)


def make_position_controller(design: str, vehicle: VehicleParams, params: dict | None = None, gains=None,
                             heading_params: dict | None = None) -> PositionDesign:
    """Position controller of ``design`` (see :data:`REGISTRY`)."""
    return design_class(design)(vehicle, params, gains=gains, heading_params=heading_params)


def make_attitude_law(name: str = "gravity_a", params: dict | None = None):
    """Inner-loop attitude law object with ``angular_accel(cmd, q, omega, dt)`` and ``reset(q, omega)``."""
    if name == "euler":
        from ..attitude_euler import EulerNDI
        return EulerNDI(params)
    if name.startswith("gravity_"):
        from ..attitude_gravity import make_gravity_attitude_law
        return make_gravity_attitude_law(name[len("gravity_"):], params)
    raise ValueError(f"unknown attitude law {name!r}; known: {list(ATTITUDE_LAWS)}")


def attitude_law_for(design: str, gravity_law: str = "gravity_a", params: dict | None = None):
    """The attitude law a position design's inner loop needs (None for rate / angular-acceleration modes)."""
    mode = INNER_MODE.get(design)
    if mode is None:
        raise ValueError(f"unknown position design {design!r}; known: {list(POSITION_DESIGNS)}")
    if mode == MODE_GRAVITY:
        return make_attitude_law(gravity_law, params)
    if mode == MODE_ATTITUDE:
        return make_attitude_law("euler", params)
    return None



from .stack import ClosedLoopLog, DesignStack, closed_loop  # noqa: E402,F401  (uses the registry above)
