"""Which robot holds a cable: what the handover and the mount start from.

In simulation, the cell's own bookkeeping: a robot's jaws are driven closed (``gripper_command``
below the stroke) and a cable's true centreline passes within half a finger's length of its TCP
(the nearest such cable is the one held). On the real cell nothing knows the centreline: a robot
holds a cable when its jaws were driven closed and stopped on something (the opening read at the
end of the last stage wider than ``EMPTY_FRACTION`` of the cable's diameter), and the cable is the
kind the world describes (its first cable: a bin holds one kind).
"""

from __future__ import annotations

from dlo.errors import InputError
from dlo.schema import World

EMPTY_FRACTION = 0.3  # jaws closed narrower than this share of the cable's diameter hold nothing


def holders(world: World) -> dict[str, int]:
    """Robot name -> index of the cable it holds, for every robot that holds one."""
    closed = [spec for spec in world.robots if spec.gripper is not None
              and world.gripper_command.get(spec.name, spec.gripper.stroke) < spec.gripper.stroke]
    if world.backend != "sim":
        if not world.cables:
            raise InputError("the world describes no cable (its diameter and mass are needed)")
        diameter = world.cables[0].diameter
        return {spec.name: 0 for spec in closed
                if world.gripper_opening.get(spec.name, 0.0) > EMPTY_FRACTION * diameter}
    from dlo.geometry import distance_to_polyline
    from dlo.model.kinematics import Arm
    from dlo.model.cable import world_centrelines

    lines = world_centrelines(world)
    out = {}
    for spec in closed:
        tcp = Arm.for_robot(spec).fk(world.robot_q.get(spec.name, spec.home))[:3, 3]
        near = [(distance_to_polyline(tcp[None], line)[0][0], i) for i, line in enumerate(lines)
                if i not in world.removed]
        if near and min(near)[0] < spec.gripper.finger_length / 2:
            out[spec.name] = min(near)[1]
    return out
