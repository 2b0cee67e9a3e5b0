"""The mounting robot's co-grasp on a cable and a collision-free way there (paper, Sec. III-B,
Eq. 3, Fig. 2c): shared by plan-handover (the Panda taking the cable from the UR10e) and mount (the
second Panda joining at a clip).

candidates at a point of the shape (tangent both ways x rolls about it, Eq. 3) -> for each: IK of
the pre-grasp (backed off along the approach) and of the grasp, both collision-free, and the
straight approach between them free -> OMPL from the robot's present configuration to the
pre-grasp, in order of the candidates' least possible cost (the straight joint distance), stopping
when no remaining candidate can beat the best path found -> the feasible candidate with the lowest
joint path cost. Collisions: dlo/planning/scene.py (the robot itself, the cell, the other robots
as they stand, the cable except at the grasp).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from dlo.config import field
from dlo.errors import ActionError
from dlo.geometry import backed_off
from dlo.schema import GraspCandidate, World

# m: the offsets L_g of the co-grasp from the holding grasp that the paper's handover experiment
# spans (Sec. IV-B)
L_G_RANGE = (0.08, 0.15)


@dataclasses.dataclass
class PlanHandoverConfig:
    robot: str = field("panda_a", "the mounting robot that takes the cable over", choices=("panda_a", "panda_b"))
    l_g: float = field(0.10, "the co-grasp's offset along the shape from the holding grasp, m", "Sec. IV-B (L_G_RANGE)",
                       gt=0)
    toward: str = field("longer", "which way along the shape: towards its longer free end (longer), first or last",
                        choices=("longer", "first", "last"))
    rolls_deg: tuple[float, ...] = field((-60.0, -30.0, 0.0, 30.0, 60.0), "rolls of the normal about the tangent, "
                                         "deg (each with the tangent both ways: both sides of the cable)")
    pregrasp: float = field(0.08, "the pre-grasp backs off this far along the approach, m")
    planner: str = field("RRTConnect", "OMPL planner (RRTConnect, RRT, RRTstar, PRM, BITstar, AORRTC, KPIECE1)")
    time_limit: float = field(0.5, "planner time per candidate, s", gt=0)
    resolution: float = field(0.01, "motions are checked for collision every this much joint-space distance, rad")
    ik_restarts: int = field(8, "random restarts of the pre-grasp's IK (the Panda's redundancy needs them)")
    keep_clear: float = field(0.03, "the cable within this of the grasp point is not an obstacle, m")
    cable_margin: float = field(0.005, "the cable's capsules are this much thicker than the cable, m")
    joint_speed: float = field(1.0, "the fastest joint's mean speed along each leg, rad/s (peak: pi/2 of it)", gt=0)
    seed: int = field(0, "seed of the IK restarts and the planner")


def plan_cograsp(world: World, points: np.ndarray, diameter: float, k: int, config: PlanHandoverConfig) -> dict:
    """Plan ``config.robot``'s grasp at ``points[k]`` of the cable's shape (N x 3, world). Returns
    the HandoverPlan fields that the plan itself decides (robot, grasp and pre-grasp poses, the
    chosen candidate, cost, planner, candidates, stats, waypoints, times); exit 1 (ActionError)
    when no candidate is reachable or no path is found."""
    from dlo.planning import handover, motion
    from dlo.model.kinematics import Arm
    from dlo.planning.scene import PlanningScene
    from dlo.model import robots

    spec = world.robot(config.robot)
    shape_points = np.asarray(points, float)
    p_g = shape_points[k]
    scene = PlanningScene(world, config.robot, cable=shape_points, cable_radius=diameter / 2, grasp_point=p_g,
                          keep_clear=config.keep_clear, cable_margin=config.cable_margin)
    q_start = np.asarray(world.robot_q.get(config.robot, spec.home), float)
    if scene.collides(q_start):
        raise ActionError(f"the {config.robot}'s start configuration is in collision ({scene.first_contact(q_start)})")
    kin = Arm.for_robot(spec)
    rolls = [np.radians(r) for r in config.rolls_deg]
    candidates, feasible = [], []
    closing = robots.closing_axis(spec)
    for i, (T_eq3, roll, sign) in enumerate(handover.candidate_poses(shape_points, k, rolls)):
        T = handover.tcp_pose(T_eq3, closing)
        pre = backed_off(T, config.pregrasp)
        r_pre = kin.ik(pre, q_start, restarts=config.ik_restarts, seed=config.seed + i)
        cand = GraspCandidate(roll=round(roll, 4), tangent_sign=sign, ik="", ik_iterations=r_pre.iterations)
        candidates.append(cand)
        if r_pre.q is None:
            cand.ik = f"pre-grasp out of reach ({1000 * r_pre.position_error:.0f} mm)"
            continue
        r_g = kin.ik(T, r_pre.q, restarts=2, seed=config.seed + i)
        cand.ik_iterations += r_g.iterations
        if r_g.q is None:
            cand.ik = f"grasp out of reach ({1000 * r_g.position_error:.0f} mm)"
        elif scene.collides(r_pre.q):
            cand.ik = f"pre-grasp in collision ({scene.first_contact(r_pre.q)})"
        elif scene.collides(r_g.q):
            cand.ik = f"grasp in collision ({scene.first_contact(r_g.q)})"
        elif not motion.segment_free(scene, r_pre.q, r_g.q):
            cand.ik = "approach in collision"
        else:
            cand.ik = "ok"
            bound = float(np.linalg.norm(r_pre.q - q_start) + np.linalg.norm(r_g.q - r_pre.q))
            feasible.append((bound, i, r_pre.q, r_g.q, T, pre))
    if not feasible:
        reasons = sorted({c.ik for c in candidates})
        raise ActionError(f"no co-grasp {100 * config.l_g:.0f} cm along the cable is reachable without collision "
                          f"({'; '.join(reasons)})")
    best = None
    planner_stats = {"plans": 0, "checks": 0, "states": 0}
    for bound, i, q_pre, q_g, T, pre in sorted(feasible, key=lambda f: f[0]):
        if best is not None and bound >= best[0]:
            break  # no path to this one can be shorter than the best found
        if motion.segment_free(scene, q_start, q_pre):
            path = [q_start, q_pre]
            result = motion.PathResult(path, "straight", 0.0, 0.0, 0, motion.path_cost(path), 2, "straight")
        else:
            result = motion.plan(scene, q_start, q_pre, planner=config.planner, time_limit=config.time_limit,
                                 resolution=config.resolution, seed=config.seed + i)
        planner_stats["plans"] += 1
        planner_stats["checks"] += result.checks
        planner_stats["states"] += result.states
        candidates[i].plan_s = round(result.solve_s + result.simplify_s, 4)
        if result.path is None:
            continue
        cost = result.cost + float(np.linalg.norm(q_g - q_pre))
        candidates[i].planned, candidates[i].cost = True, round(cost, 4)
        if best is None or cost < best[0]:
            best = (cost, i, result, q_g, T, pre)
    if best is None:
        raise ActionError(f"{config.planner} found no collision-free path to any of {len(feasible)} reachable "
                          f"co-grasps in {config.time_limit:.1f} s each")
    cost, i, result, q_g, T, pre = best
    waypoints = np.array(result.path + [q_g])
    return dict(
        robot=config.robot, T_world_grasp=T.round(9).tolist(), T_world_pregrasp=pre.round(9).tolist(), chosen=i,
        cost=round(cost, 5), planner=result.planner, candidates=candidates,
        stats={**planner_stats, "scene_pairs": scene.stats.pairs, "scene_obstacles": scene.stats.obstacles,
               "collision_checks": scene.stats.checks},
        waypoints=waypoints, times=motion.timed(list(waypoints), config.joint_speed),
    )
