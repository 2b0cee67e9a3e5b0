"""Which cell a stage acts on: the simulated one (the default, built by the stage itself) or a
real one (dlo.real.cell.RealCell, from its cell config). Both offer the protocols of
dlo.model.cell; the stages do not know which they got."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from dlo.errors import InputError


def open_cell(cell: Path | None, world, world_path: Path, execute: bool, report: Callable[[str], None]):
    """The real cell for a stage that acts (None: the stage builds the simulated one). The world
    must be of the cell it runs on: a simulated world knows cable states that a real cell does not
    have, and a real world has no physics to simulate. ``report``: where --execute's warning goes."""
    if cell is None:
        if execute:
            raise InputError("--execute needs --cell: it sends motions to a real cell")
        if world.backend != "sim":
            raise InputError(f"{world_path}: a real cell's world (backend {world.backend!r}); give its --cell config")
        return None
    if world.backend != "real":
        raise InputError(f"{world_path}: backend {world.backend!r}; --cell runs on a real cell's world "
                         "(dlo cell world writes one)")
    from dlo.real.cell import RealCell
    from dlo.real.config import load_cell
    from dlo.real.safety import Gate

    cfg = load_cell(cell, [])
    if execute:
        report(f"cell: --execute: motions are sent (speed scale {cfg.safety.speed_scale:g})")
    return RealCell(world, cfg, Gate(execute, cfg.safety, report=report))
