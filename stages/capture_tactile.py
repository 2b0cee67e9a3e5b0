"""capture-tactile: a ViTac frame of a gripper's finger and the TCP pose from proprioception.

The TCP pose comes from the joint angles through the kinematic model, as on the real robot, with
a configurable kinematic error (DESIGN.md: sensor noise is part of the model): each joint reads
with a calibration offset (drawn once per world: the same robot, the same offsets) plus reading
noise. The image is rendered from the true state. Both in dlo/sim/tactile.py (``sense``), which
the handover's re-grasp loop reads the Panda's finger with too. On the real cell (``cell``) the
GelSight's image against its recorded reference, and the TCP from the robot's encoders.
"""

from __future__ import annotations

from dlo.schema import TactileFrame, TactileTruth, World
from dlo.model.gel import TactileCaptureConfig
from dlo.sim.tactile import sense

__all__ = ["TactileCaptureConfig", "capture_tactile"]


def capture_tactile(world: World, robot: str, config: TactileCaptureConfig,
                    world_hash: str | None = None, cell=None) -> tuple[TactileFrame, TactileTruth | None]:
    if cell is None:
        return sense(world, robot, config, world_hash)
    with cell:
        frame = cell.tactile_frame(robot, config)
    frame.world_hash = world_hash
    return frame, None
