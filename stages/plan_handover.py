"""plan-handover: the mounting robot's co-grasp on the held cable and a collision-free way there
(paper, Sec. III-B, Eq. 3, Fig. 2c).

grasp point L_g along the corrected shape from the holding grasp (dlo/planning/handover.py) -> the
co-grasp's candidates, IK and OMPL path (dlo/planning/cograsp.py).
"""

from __future__ import annotations

import time

import numpy as np

from dlo.errors import InputError
from dlo.model.kinematics import Arm
from dlo.planning import cograsp, handover, motion
from dlo.planning.cograsp import PlanHandoverConfig
from dlo.schema import HandoverPlan, HeldShape, World

__all__ = ["PlanHandoverConfig", "plan_handover"]


def plan_handover(world: World, shape: HeldShape, config: PlanHandoverConfig, holder: str = "ur10e",
                  shape_hash: str | None = None, world_hash: str | None = None) -> HandoverPlan:
    t0 = time.perf_counter()
    if config.planner not in motion.PLANNERS:
        raise InputError(f"unknown planner {config.planner!r}; one of {', '.join(motion.PLANNERS)}")
    if not 0 < config.l_g:
        raise InputError(f"L_g must be positive, got {config.l_g}")
    spec = world.robot(config.robot)
    if spec.model != "panda":
        raise InputError(f"robot {config.robot!r} is a {spec.model}; the co-grasp is planned for a Panda")
    if len(shape.points) < 3:
        raise InputError("the shape has fewer than 3 points")
    if shape.grasp_centre is not None:
        held_at = np.asarray(shape.grasp_centre, float)
    else:
        h = world.robot(holder)
        held_at = Arm.for_robot(h).fk(world.robot_q.get(holder, h.home))[:3, 3]
    k, _ = handover.grasp_on_shape(shape.points, held_at, config.l_g, config.toward)
    result = cograsp.plan_cograsp(world, shape.points, shape.diameter, k, config)
    return HandoverPlan(shape_hash=shape_hash, world_hash=world_hash, l_g=config.l_g, grasp_index=k,
                        planning_s=round(time.perf_counter() - t0, 4), **result)
