"""Filling a bin: cables dropped from random poses in batches, then settled.

Each cable starts as a random smooth curve (a random walk in curvature, which gives arcs, S-bends
and loose loops) lying inside the bin's footprint, tilted slightly, and is released from above the
current pile. Batches of a few cables fall together, so cables land across each other and their
connectors snag, as in a bin filled by hand. After the last batch the pile settles.

Settled (all must hold, checked every 0.1 s of simulated time):
* every segment's centreline inside the bin's inner volume (walls and floor),
* no segment joint stretched more than ``max_stretch`` (default 5 %),
* the cables' translational kinetic energy below ``ke_per_cable`` per cable (default 2e-7 J:
  a whole 0.13 kg cable moving at 1.75 mm/s). Rotational energy is left out because the segments'
  rotational inertia is scaled for stability (see dlo/sim/cable.py) and would not be physical.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from dlo.config import field
from dlo.errors import ActionError
from dlo.sim.cell import SimCell
from dlo.world import BinSpec, CableSpec


@dataclasses.dataclass
class SettleConfig:
    batch_size: int = field(6, "cables dropped together")
    batch_time: float = field(0.5, "simulated time between batches, s")
    drop_clearance: float = field(0.02, "height of the lowest dropped cable above the pile, m")
    layer_gap: float = field(0.015, "vertical spacing of the cables within a batch, m")
    max_tilt_deg: float = field(8.0, "largest random tilt of a dropped cable, deg")
    max_time: float = field(20.0, "simulated time allowed for the final settling, s")
    ke_per_cable: float = field(2e-7, "settled: translational kinetic energy per cable below this, J")
    max_stretch: float = field(0.05, "settled: no joint gap above this fraction of a segment")


def random_curve(spec: CableSpec, bin_spec: BinSpec, rng: np.random.Generator, margin: float) -> np.ndarray:
    """A random planar cable shape ((n+1) x 2 nodes) inside the bin footprint shrunk by ``margin``."""
    n = spec.n_segments
    seg = spec.length / n
    L, W, _ = bin_spec.inner_size
    half = np.array([L / 2 - margin, W / 2 - margin])
    for attempt in range(200):
        # Mean curvature grows with the attempt so that a cable that cannot fit straight coils.
        k0 = rng.normal(0.0, 2.0 + attempt * 0.1)
        kappa = k0 + np.cumsum(rng.normal(0.0, 1.5, n))
        heading = rng.uniform(0, 2 * np.pi) + np.concatenate([[0.0], np.cumsum(kappa[:-1] * seg)])
        pts = np.concatenate([[[0.0, 0.0]], np.cumsum(seg * np.column_stack([np.cos(heading), np.sin(heading)]), 0)])
        pts -= (pts.min(0) + pts.max(0)) / 2
        extent = (pts.max(0) - pts.min(0)) / 2
        slack = half - extent
        if np.all(slack >= 0):
            return pts + rng.uniform(-slack, slack) + np.asarray(bin_spec.centre)
    raise ActionError(f"could not fit a {spec.length} m cable into the bin footprint")


def _tilt(nodes2d: np.ndarray, z: float, max_tilt: float, rng: np.random.Generator) -> np.ndarray:
    c = nodes2d.mean(0)
    a, b = rng.uniform(-max_tilt, max_tilt, 2)
    rel = nodes2d - c
    dz = np.tan(a) * rel[:, 0] + np.tan(b) * rel[:, 1]
    return np.column_stack([nodes2d, z + dz - dz.min()])


def outside_bin(nodes: list[np.ndarray], bin_spec: BinSpec, radius_of: list[float], tol: float = 0.002) -> str | None:
    """Why a cable is not inside the bin (the first one found), or None when all are: through a
    wall (beyond ``tol``), above the rim, or sunk into the floor by more than its radius. Under
    a 31-cable pile the bottom cables press into the floor by about 2 mm (the contacts are soft):
    one bin settled with one 2.1 mm in, and was refused as 'outside' at a 2 mm tolerance."""
    L, W, _ = bin_spec.inner_size
    cx, cy = bin_spec.centre
    for i, (pts, r) in enumerate(zip(nodes, radius_of)):
        if np.any(np.abs(pts[:, 0] - cx) > L / 2 - r + tol) or np.any(np.abs(pts[:, 1] - cy) > W / 2 - r + tol):
            return f"cable {i} lies through a wall"
        if np.any(pts[:, 2] > bin_spec.rim_z):
            return f"cable {i} rises above the rim"
        sunk = bin_spec.floor_z + r - float(pts[:, 2].min())
        if sunk > r:
            return f"cable {i} sank {1000 * sunk:.1f} mm into the floor"
    return None


def inside_bin(nodes: list[np.ndarray], bin_spec: BinSpec, radius_of: list[float], tol: float = 0.002) -> bool:
    return outside_bin(nodes, bin_spec, radius_of, tol) is None


def fill_and_settle(
    cell: SimCell, config: SettleConfig, rng: np.random.Generator, progress: Callable[[str], None] | None = None
) -> dict[str, float]:
    """Drop every cable of ``cell.world`` into the bin and settle; returns the settle report."""
    world = cell.world
    dt = world.sim.timestep
    steps = 0
    max_tilt = np.radians(config.max_tilt_deg)
    n = len(world.cables)
    for start in range(0, n, config.batch_size):
        nodes_now = cell.cable_nodes() if cell.cables else []
        top = max([pts[:, 2].max() for pts in nodes_now], default=world.bin.floor_z)
        for k, index in enumerate(range(start, min(n, start + config.batch_size))):
            spec = world.cables[index]
            margin = spec.radius + max(spec.connector_size[1:]) / 2 + 0.005
            xy = random_curve(spec, world.bin, rng, margin)
            z = top + config.drop_clearance + k * config.layer_gap
            cell.add_cable(index, _tilt(xy, z, max_tilt, rng))
        batch_steps = int(round(config.batch_time / dt))
        cell.step(batch_steps)
        steps += batch_steps
        if progress:
            progress(f"dropped {min(n, start + config.batch_size)}/{n} cables")
    check_every = int(round(0.1 / dt))
    settled_time = None
    for k in range(int(np.ceil(config.max_time / 0.1))):
        cell.step(check_every)
        steps += check_every
        ke = cell.kinetic_energy()
        if ke < config.ke_per_cable * n:
            settled_time = (k + 1) * 0.1
            break
    stretch = cell.joint_stretch()
    nodes = cell.cable_nodes()
    outside = outside_bin(nodes, world.bin, [c.radius for c in world.cables])
    inside = outside is None
    report = {
        "sim_time": round(steps * dt, 6),
        "steps": steps,
        "kinetic_energy": ke,
        "max_stretch": stretch,
        "all_inside": inside,
    }
    if settled_time is None:
        raise ActionError(f"bin did not settle within {config.max_time} s (kinetic energy {ke:.2e} J)")
    if stretch > config.max_stretch:
        raise ActionError(f"bin settled with a joint stretched {stretch:.1%} (limit {config.max_stretch:.0%})")
    if not inside:
        raise ActionError(f"bin settled with a cable outside the bin: {outside}")
    return report
