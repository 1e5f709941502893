"""Parameter plumbing the control cores of the flight core share: nested parameter blocks (the node's
``block.name`` parameters as ``{block: {name: value}}``) and a block change at run time that keeps the old
core when the new set is refused."""
from __future__ import annotations

from quad_common.params import validate


def nest_params(params: dict | None, block_names) -> tuple[dict, dict]:
    """Split ``params`` into (top-level keys, {block: dict}); flat ``block.name`` keys are nested too."""
    top, blocks = {}, {}
    for k, v in (params or {}).items():
        if k in block_names:
            blocks.setdefault(k, {}).update(v or {})
        elif "." in k and k.split(".", 1)[0] in block_names:
            b, n = k.split(".", 1)
            blocks.setdefault(b, {})[n] = v
        else:
            top[k] = v
    return top, blocks


def rebuild_block(core, specs, block: str, name: str, value) -> None:
    """Set ``core.blocks[block][name] = value`` (checked against ``specs``) and rebuild the core's law with
    ``core._build()``; a refused set (ParamError / ValueError) restores the old blocks, gains and law and
    raises."""
    old_b, old = core.blocks, (core.gains, core.ctrl)
    core.blocks = {k: dict(v) for k, v in old_b.items()}
    try:
        core.blocks[block] = validate(specs, {**old_b[block], name: value})
        core._build()
    except ValueError:
        core.blocks = old_b
        core.gains, core.ctrl = old
        raise
