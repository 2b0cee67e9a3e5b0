"""sim new-held: a cell in which one robot holds one cable, settled: the UR10e in the handover area (its
ViTac finger on), or a Panda as the handover leaves it.

The world the handover-area stages start from when they are exercised without a pick: the cable
is laid straight through the closed jaws (along the TCP's y, the direction the finger pads are
wide in), at ``grasp_at`` of its length, with a random offset along the fingers, then the jaws
squeeze it under the force limit and the cable sags and settles. Nothing fixes the cable to the
fingers: it hangs by friction, as after a real pick.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from dlo.config import field
from dlo.errors import ActionError, InputError
from dlo.holding import EMPTY_FRACTION
from dlo.model.kinematics import Arm, top_down_tcp
from dlo.schema import World
from dlo.sim.cell import SimCell
from dlo.sim.robot import SimArm
from dlo.world import BinSpec, CableSpec, SimParams, default_cell, vitac_jaws

# A softer cable than the bin's (EI 0.015 N m^2): the paper's tracking experiment uses "a more
# flexible DLO with lower stiffness" so that random moves deform it.
SOFT_BENDING_STIFFNESS = 0.002
# ... which creeps less down the jaws while it settles: laid 5 mm back (the stiff cable's value) it
# came to rest towards the gel's palm end and slid off it in the random moves (192 of 400 frames
# without an imprint); laid 3 mm back, 28 of the same 30 frames were read.
SOFT_IN_HAND_CENTRE = -0.003


@dataclasses.dataclass
class NewHeldConfig:
    seed: int = field(0, "seed of the in-hand offset")
    robot: str = field("ur10e", "who holds it: the UR10e (its ViTac jaw on, as for the handover) or a Panda "
                       "(panda_a, panda_b: as a handover leaves it, for mounting)")
    cable: CableSpec = field(CableSpec(), "the held cable's physical parameters")
    grasp_at: float = field(0.7, "where the jaws hold the cable, fraction of its length from its first end")
    tcp: tuple[float, float, float] = field(
        (0.80, -0.60, 0.55), "the UR10e's TCP in the handover area, world, m (under the inclined camera)")
    yaw: float = field(
        0.0, "direction of the held cable in the XY plane, rad (0: along x, across the inclined camera's view)",
        signed=True)
    in_hand_centre: float = field(
        -0.005, "the cable is laid this far from the TCP along the fingers (negative: towards the palm), m: "
        "under pybullet's friction a squeezed cable creeps towards the fingertips while it settles (by 5.2 mm on "
        "average over the handover experiment's 32 cells, 0-12 mm), so it is laid this far back to come to rest "
        "on the gel's centre; laid at -3 mm one in 32 ended 8.7 mm down the gel, half its imprint off it. "
        "The softer tracking cable: SOFT_IN_HAND_CENTRE")
    in_hand_offset: float = field(
        0.003, "... plus a uniform random offset up to this, m: where a bin grasp leaves it varies")
    settle_time: float = field(2.0, "simulated time for the cable to sag in the jaws, s")
    still_time: float = field(
        6.0, "then at most this long for it to come to rest, s: a held cable is perceived and grasped at rest; "
        "after 2 s alone its long end still swung 7 cm")
    still_motion: float = field(0.002, "at rest: no point of the cable moves more than this in 0.5 s, m")
    still_damping: tuple[float, float] = field(
        (0.3, 1.0), "linear and angular damping of the cable while it comes to rest (the world's otherwise)")
    bin: BinSpec = field(BinSpec(), "the load carrier (part of the cell, empty here)")
    sim: SimParams = field(SimParams(), "physics engine settings")


def new_held(config: NewHeldConfig, progress: Callable[[str], None] | None = None) -> World:
    if not 0.05 <= config.grasp_at <= 0.95:
        raise InputError(f"grasp_at must lie in [0.05, 0.95], got {config.grasp_at}")
    if config.cable.length <= 0 or config.cable.diameter <= 0:
        raise InputError("cable length and diameter must be positive")
    robots, cameras, board, clips = default_cell(config.bin)
    names = [r.name for r in robots]
    if config.robot not in names:
        raise InputError(f"unknown robot {config.robot!r}; the cell has {', '.join(names)}")
    at = names.index(config.robot)
    holder = robots[at]
    gripper = holder.gripper if holder.gripper.vitac_finger else vitac_jaws(holder.gripper)
    if config.cable.diameter >= gripper.stroke:
        raise InputError(f"a {1000 * config.cable.diameter:.0f} mm cable does not fit the {1000 * gripper.stroke:.0f} mm jaws")
    robots[at] = dataclasses.replace(holder, gripper=gripper)
    world = World(backend="sim", seed=config.seed, bin=config.bin, cables=[dataclasses.replace(config.cable)],
                  robots=robots, cameras=cameras, board=board, clips=clips, sim=config.sim,
                  gripper_opening={holder.name: min(gripper.stroke, config.cable.diameter + 0.004)})
    kin = Arm.for_robot(robots[at])
    T_tcp = top_down_tcp(np.asarray(config.tcp, float), config.yaw)
    r = kin.ik(T_tcp, holder.home, restarts=16, seed=config.seed)
    if r.q is None:
        raise ActionError(f"the TCP pose {tuple(config.tcp)} is out of the {holder.name}'s reach "
                          f"(IK: {1000 * r.position_error:.0f} mm off)")
    world.robot_q = {holder.name: [float(v) for v in r.q]}
    rng = np.random.default_rng(config.seed)
    offset = config.in_hand_centre + rng.uniform(-1, 1) * config.in_hand_offset
    along, down = T_tcp[:3, 1], T_tcp[:3, 2]
    L = config.cable.length
    s = np.linspace(0, L, config.cable.n_segments + 1) - config.grasp_at * L
    nodes = T_tcp[:3, 3] + s[:, None] * along + offset * down
    with SimCell(world) as cell:
        cell.add_cable(0, nodes)
        arm = SimArm(cell, holder.name, kin, rng)
        if progress:
            progress("closing the jaws")
        arm.grip(0.0)
        if progress:
            progress(f"settling {config.settle_time:.1f} s")
        arm.hold(config.settle_time)
        still = arm.wait_still(config.still_time, config.still_motion, damping=config.still_damping)
        out = cell.to_world(settle={"sim_time": arm.steps * config.sim.timestep, "in_hand_offset": float(offset),
                                    "still_after": still})
        opening = arm.opening()
    if opening < EMPTY_FRACTION * config.cable.diameter:
        raise ActionError("the cable slipped out of the jaws while settling")
    return out
