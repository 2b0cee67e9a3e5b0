"""plan-handover: the co-grasp of Eq. 3 on the held cable and a collision-free trajectory to it,
checked on the planner's collision model and against the geometry; bad input refused."""

import dataclasses

import numpy as np
import pytest

from dlo.errors import ActionError, InputError
from dlo.geometry import arc_length, tangents
from dlo.perception.correct import CorrectConfig
from dlo.perception.held import ReconstructConfig
from dlo.planning import motion
from dlo.model.kinematics import Arm
from dlo.planning.scene import PlanningScene
from dlo.stages.capture import CaptureConfig, capture
from dlo.stages.capture_tactile import TactileCaptureConfig, capture_tactile
from dlo.stages.correct import correct
from dlo.stages.new_held import NewHeldConfig, new_held
from dlo.stages.plan_handover import PlanHandoverConfig, plan_handover
from dlo.stages.reconstruct import reconstruct
from tests.conftest import run_dlo


@pytest.fixture(scope="module")
def handover_cell():
    world = new_held(NewHeldConfig(seed=2))
    tf, _ = capture_tactile(world, "ur10e", TactileCaptureConfig())
    frame = capture(world, "inclined", CaptureConfig()).frame
    shape = correct(reconstruct(frame, tf, ReconstructConfig()).shape, tf, CorrectConfig())
    return world, shape


@pytest.mark.parametrize("l_g", [0.08, 0.15])
def test_plan_reaches_the_co_grasp_without_collision(handover_cell, l_g):
    world, shape = handover_cell
    cfg = PlanHandoverConfig(l_g=l_g)
    plan = plan_handover(world, shape, cfg)
    spec = world.robot(cfg.robot)
    assert np.allclose(plan.waypoints[0], world.robot_q.get(cfg.robot, spec.home))
    assert np.all(np.diff(plan.times) > 0)
    # the last waypoint puts the TCP on the co-grasp, which lies L_g along the cable
    kin = Arm.for_robot(spec)
    T = kin.fk(plan.waypoints[-1])
    T_goal = np.asarray(plan.T_world_grasp)
    assert np.linalg.norm(T[:3, 3] - T_goal[:3, 3]) < 1e-3
    s = arc_length(shape.points)
    k0 = int(np.argmin(np.linalg.norm(shape.points - shape.grasp_centre, axis=1)))
    assert abs(abs(s[plan.grasp_index] - s[k0]) - l_g) < 0.006
    # Eq. 3: o_x along the tangent, o_y (the normal) the direction the fingers close, o_z = o_x x o_y
    # the approach; the Panda's jaws close along their TCP's x, so the tangent is the TCP's -y
    t = tangents(shape.points)[plan.grasp_index]
    o_x, o_y, o_z = -T_goal[:3, 1], T_goal[:3, 0], T_goal[:3, 2]
    assert abs(abs(o_x @ t) - 1) < 1e-6 and abs(o_y @ t) < 1e-6
    assert np.allclose(np.cross(o_x, o_y), o_z)
    # every leg is free on the planner's model, the cable near the grasp aside
    scene = PlanningScene(world, cfg.robot, cable=shape.points, cable_radius=shape.diameter / 2,
                          grasp_point=T_goal[:3, 3], keep_clear=cfg.keep_clear)
    for a, b in zip(plan.waypoints[:-1], plan.waypoints[1:]):
        assert motion.segment_free(scene, a, b, step=0.005)
    assert plan.candidates[plan.chosen].planned
    assert plan.cost == pytest.approx(min(c.cost for c in plan.candidates if c.cost is not None), abs=1e-3)


def test_planner_finds_a_way_around_an_obstacle(handover_cell):
    """RRTConnect on the scene: the arm stretched out low swings about its base, and the straight
    joint move would sweep it through the cell; the planned path is free leg by leg."""
    world, _ = handover_cell
    scene = PlanningScene(world, "panda_a")
    q0 = np.array([0.95, 1.4, 0.0, -0.4, 0.0, 1.57, 0.78])
    q1 = np.array([-2.49, 1.4, 0.0, -0.4, 0.0, 1.57, 0.78])
    assert not scene.collides(q0) and not scene.collides(q1) and not motion.segment_free(scene, q0, q1)
    assert scene.collides([0.0, 1.7, 0.0, -0.1, 0.0, 1.571, 0.785])  # a finger in the bench
    r = motion.plan(scene, q0, q1, time_limit=2.0)
    assert r.path is not None and np.allclose(r.path[0], q0) and np.allclose(r.path[-1], q1)
    assert all(motion.segment_free(scene, a, b, step=0.005) for a, b in zip(r.path[:-1], r.path[1:]))
    assert r.cost >= np.linalg.norm(q1 - q0)
    # an arm settled a hair beyond a joint limit (OMPL refuses such a start): planned from the limit,
    # the path from where it stands; far beyond, refused with the reason
    q_over = q0.copy()
    q_over[6] = scene.upper[6] + 0.004
    r = motion.plan(scene, q_over, q1, time_limit=2.0)
    assert r.path is not None and np.allclose(r.path[0], q_over) and np.allclose(r.path[-1], q1)
    q_over[6] = scene.upper[6] + 0.1
    refused = motion.plan(scene, q_over, q1, time_limit=2.0)
    assert refused.path is None and "joint limit" in refused.status


def test_a_search_that_finds_nothing_in_its_budget_is_tried_again_for_longer(handover_cell):
    # The mount gave up on a move when RRTConnect found no way in 0.5 s; a longer second try
    # finds the way around the obstacle that a budget too short for any search cannot.
    world, _ = handover_cell
    scene = PlanningScene(world, "panda_a")
    q0 = np.array([0.95, 1.4, 0.0, -0.4, 0.0, 1.57, 0.78])
    q1 = np.array([-2.49, 1.4, 0.0, -0.4, 0.0, 1.57, 0.78])
    once = motion.plan_within(scene, q0, q1, [1e-6])
    assert once.path is None and once.extra["tries"] == 1
    r = motion.plan_within(scene, q0, q1, [1e-6, 2.0])
    assert r.path is not None and r.extra["tries"] == 2 and np.allclose(r.path[-1], q1)


def test_bad_input(handover_cell, tmp_path):
    world, shape = handover_cell
    with pytest.raises(InputError, match="less than L_g"):
        plan_handover(world, shape, PlanHandoverConfig(l_g=0.6))
    far = dataclasses.replace(shape, points=shape.points + [3.0, 0.0, 0.0],
                              grasp_centre=(np.asarray(shape.grasp_centre) + [3.0, 0, 0]).tolist())
    with pytest.raises(ActionError, match="no co-grasp"):
        plan_handover(world, far, PlanHandoverConfig())
    stuck = dataclasses.replace(world, robot_q={**world.robot_q, "panda_a": [0.0, 1.7, 0.0, -0.1, 0.0, 1.571, 0.785]})
    with pytest.raises(ActionError, match="start configuration is in collision"):
        plan_handover(stuck, shape, PlanHandoverConfig())
    with pytest.raises(InputError, match="unknown planner"):
        plan_handover(world, shape, PlanHandoverConfig(planner="Dijkstra"))


def test_cli(handover_cell, tmp_path):
    from dlo import artifacts

    world, shape = handover_cell
    prov = artifacts.Provenance(stage="test")
    artifacts.save(world, tmp_path / "world", prov)
    artifacts.save(shape, tmp_path / "cor", prov)
    r = run_dlo("plan-handover", "--world", tmp_path / "world.json", "--shape", tmp_path / "cor", "--out",
                tmp_path / "plan", "--overlay", tmp_path / "plan.png", "--l-g", "0.12")
    assert r.returncode == 0, r.stderr
    assert "co-grasp 12 cm" in r.stderr and (tmp_path / "plan.png").stat().st_size > 1000
    r = run_dlo("plan-handover", "--world", tmp_path / "world.json", "--shape", tmp_path / "cor", "--out",
                tmp_path / "bad", "--l-g", "0.6")
    assert r.returncode == 2 and "less than L_g" in r.stderr and not (tmp_path / "bad.json").exists()
