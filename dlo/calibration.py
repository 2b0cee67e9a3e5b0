"""What the cell's calibration (the world, not the truth) says about a camera's image: where the
bin's floor lies in it. Simulated and real captures both attach it to their frames."""

from __future__ import annotations

import numpy as np

from dlo.schema import World


def bin_floor(world: World) -> np.ndarray:
    """The bin's inner floor outline in the world (4 x 3, counter-clockwise seen from above)."""
    L, W, _ = world.bin.inner_size
    cx, cy = world.bin.centre
    return np.array([[cx + sx * L / 2, cy + sy * W / 2, world.bin.floor_z]
                     for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))])


def bin_floor_polygon(world: World, intr, T_world_camera: np.ndarray) -> list[list[float]]:
    """The bin's inner floor outline in the image, from the cell's calibration (not the truth).
    At floor height the polygon leaves out the inner wall faces, which perspective shows."""
    from dlo.geometry import project

    uv, z = project(intr.matrix(), T_world_camera, bin_floor(world))
    return [] if np.any(z <= 0) else uv.round(2).tolist()
