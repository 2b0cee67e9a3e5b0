"""sim new-bin: a small-load carrier filled with cables, settled (DESIGN.md, The world)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from dlo.config import field
from dlo.errors import InputError
from dlo.sim.binfill import SettleConfig, fill_and_settle
from dlo.sim.cell import SimCell
from dlo.schema import World
from dlo.world import BinSpec, CableSpec, SimParams, default_cell, vitac_jaws


@dataclasses.dataclass
class NewBinConfig:
    cables: int = field(31, "number of cables in the bin", "Sec. IV-A (31 per bin)")
    seed: int = field(0, "seed of every random choice (shapes, poses, drop order)")
    cable: CableSpec = field(CableSpec(), "the cables' physical parameters")
    bin: BinSpec = field(BinSpec(), "the load carrier")
    settle: SettleConfig = field(SettleConfig(), "dropping and settling")
    sim: SimParams = field(SimParams(), "physics engine settings")
    handling_jaws: str = field(
        "printed", "the UR10e's jaws: printed (3D-printed, for the bin-picking experiment alone) or vitac (a ViTac "
        "sensor in the left jaw, for a run that goes on to the handover)", "Sec. IV", choices=("printed", "vitac"))
    max_cables: int = field(200, "more cables than this are refused (settling time grows with the square of "
                            "their number: 31 take ~20 s)", ge=1, limit=True)


def new_bin(config: NewBinConfig, progress: Callable[[str], None] | None = None) -> World:
    if config.cables < 1:
        raise InputError(f"--cables must be at least 1, got {config.cables}")
    if config.cables > config.max_cables:
        raise InputError(f"--cables {config.cables} is more than max_cables {config.max_cables} (raise it with "
                         "--set max_cables=N)")
    if config.cable.length <= 0 or config.cable.diameter <= 0 or config.cable.mass <= 2 * config.cable.connector_mass:
        raise InputError("cable length, diameter and mass must be positive, and the mass above the connectors'")
    if config.handling_jaws not in ("printed", "vitac"):
        raise InputError(f"handling_jaws {config.handling_jaws!r}: expected printed or vitac")
    robots, cameras, board, clips = default_cell(config.bin)
    if config.handling_jaws == "vitac":
        robots[0] = dataclasses.replace(robots[0], gripper=vitac_jaws(robots[0].gripper))
    world = World(
        backend="sim",
        seed=config.seed,
        bin=config.bin,
        cables=[dataclasses.replace(config.cable) for _ in range(config.cables)],
        robots=robots,
        cameras=cameras,
        board=board,
        clips=clips,
        sim=config.sim,
    )
    rng = np.random.default_rng(config.seed)
    with SimCell(world) as cell:
        report = fill_and_settle(cell, config.settle, rng, progress)
        return cell.to_world(settle=report)
