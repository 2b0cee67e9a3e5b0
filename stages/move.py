"""move: the UR10e moves its TCP to a pose (joint trajectory from IK), carrying whatever it holds,
and waits for the swing to die down. The tracking experiment's random moves, and the carry of a
held cable from the bin to the handover area; in simulation or on the real cell
(``cell``, `dlo move --cell`)."""

from __future__ import annotations

import dataclasses

import numpy as np

from dlo.config import field
from dlo.errors import ActionError, InputError
from dlo.geometry import is_rigid
from dlo.model.kinematics import Arm
from dlo.schema import World
from dlo.sim.cell import SimCell


@dataclasses.dataclass
class MoveConfig:
    joint_speed: float = field(1.0, "the fastest joint's mean speed along each leg, rad/s (peak: pi/2 of it)", gt=0)
    settle_time: float = field(0.8, "wait after the move, s: the carried cable's swing dies down")
    reach_tolerance: float = field(0.01, "a move that ends farther than this from its pose failed, m")


def move(world: World, robot: str, T_world_tcp, config: MoveConfig, cell=None) -> World:
    T = np.asarray(T_world_tcp, float)
    if not is_rigid(T, 1e-6):
        raise InputError("the target TCP pose is not a rigid transform")
    spec = world.robot(robot)
    if spec.model != "ur10e" or spec.gripper is None:
        raise ActionError(f"robot {robot!r}: only the UR10e with its gripper moves here")
    kin = Arm.for_robot(spec)
    q0 = np.asarray(world.robot_q.get(robot, spec.home), float)
    r = kin.ik(T, q0)
    if r.q is None:
        raise ActionError(f"the pose ({T[0, 3]:.3f}, {T[1, 3]:.3f}, {T[2, 3]:.3f}) m is out of the {robot}'s reach "
                          f"(IK: {1000 * r.position_error:.0f} mm off)")
    with (SimCell(world) if cell is None else cell) as cell:
        arm = cell.arm(robot, np.random.default_rng(0), joint_speed=config.joint_speed, kinematics=kin)
        if not cell.simulated:
            cell.check_stands(robot, q0)
        arm.move_to(r.q)
        arm.hold(config.settle_time)
        error = float(np.linalg.norm(arm.tcp()[:3, 3] - T[:3, 3]))
        if error > config.reach_tolerance:
            raise ActionError(f"the {robot} stopped {1000 * error:.0f} mm short of the pose (a collision?)")
        if not cell.simulated:
            return cell.to_world()
        sim_time = world.settle.get("sim_time", 0.0) + arm.steps * world.sim.timestep
        return cell.to_world(settle={**world.settle, "sim_time": sim_time})
