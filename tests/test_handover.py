"""handover: the Panda takes the held cable over — the planned trajectory executed in the simulated
cell, the ViTac gap measured against the simulator's truth, re-grasps that close the gap, the
holder letting go, collisions seen on the simulator's contacts; bad input refused."""

import dataclasses

import numpy as np
import pytest

from dlo.errors import InputError
from dlo.perception.correct import CorrectConfig
from dlo.perception.held import ReconstructConfig
from dlo.model.kinematics import Arm
from dlo.sim.cell import SimCell
from dlo.sim.contacts import ContactWatch
from dlo.sim.robot import SimArm
from dlo.stages.capture import CaptureConfig, capture
from dlo.stages.capture_tactile import TactileCaptureConfig, capture_tactile
from dlo.stages.correct import correct
from dlo.control.vitac_grasp import HANDOVER_GAP, VitacGraspConfig
from dlo.stages.handover import HandoverConfig, handover
from dlo.stages.new_held import NewHeldConfig, new_held
from dlo.stages.plan_handover import PlanHandoverConfig, plan_handover
from dlo.stages.reconstruct import reconstruct
from tests.conftest import run_dlo


@pytest.fixture(scope="module")
def held():
    world = new_held(NewHeldConfig(seed=1))
    tf, _ = capture_tactile(world, "ur10e", TactileCaptureConfig())
    frame = capture(world, "inclined", CaptureConfig()).frame
    raw = reconstruct(frame, tf, ReconstructConfig()).shape
    return world, raw, correct(raw, tf, CorrectConfig())


def test_handover_with_correction_holds_the_cable_at_the_tcp(held):
    world, _, shape = held
    plan = plan_handover(world, shape, PlanHandoverConfig(l_g=0.10))
    after, log, truth = handover(world, plan, HandoverConfig())
    assert log.outcome == "held" and log.released and truth.held
    assert truth.gaps[-1] < HANDOVER_GAP
    # the ViTac's gap is the true one, to the tactile estimate's accuracy
    assert log.tries[-1].contact and abs(log.tries[-1].gap - truth.gaps[-1]) < 0.003
    assert truth.collisions == []
    # the new world: the Panda's jaws on the cable, the UR's open
    assert after.gripper_opening["panda_a"] < world.cables[0].diameter
    assert after.gripper_command["ur10e"] > world.cables[0].diameter
    assert [t.state for t in log.transitions][:3] == ["transfer", "approach", "closed"]


def _plan_with_cable_at(world, shape, depth):
    """A plan aimed so that the cable lands ``depth`` m from the TCP along the fingers (negative:
    towards the palm): the first grasp of the plan on the shape as it is says where the cable lies
    (the ViTac's tcp_p_g), and the shape is shifted along the approach by the difference."""
    plan = plan_handover(world, shape, PlanHandoverConfig(l_g=0.10))
    _, log, _ = handover(world, plan, HandoverConfig(grasp=VitacGraspConfig(correction=False), release=False))
    assert log.tries[0].contact, "the unshifted plan's grasp should see the cable"
    approach = np.asarray(plan.T_world_grasp)[:3, 2]
    shift = (log.tries[0].centre_in_tcp[2] - depth) * approach
    moved = dataclasses.replace(shape, points=shape.points + shift,
                                grasp_centre=(np.asarray(shape.grasp_centre) + shift).tolist())
    return plan_handover(world, moved, PlanHandoverConfig(l_g=0.10))


def test_regrasp_moves_the_tcp_by_the_measured_displacement(held):
    """A plan aimed 8 mm beside the cable (towards the palm): the first grasp holds it off the TCP;
    each re-grasp moves the TCP by the displacement the ViTac measured (the arrow of Fig. 2b), and
    the loop stops when the gap is within the threshold or the tries are used up. (Whether the
    re-grasps close the gap is the handover experiment's figure: where closing pushes a slanted
    cable along the jaws they need not, see README; one that pushes the cable out of the jaws hands
    over to the search after a miss.)"""
    world, _, shape = held
    plan = _plan_with_cable_at(world, shape, -0.008)
    cfg = HandoverConfig(grasp=VitacGraspConfig(regrasp_above=0.003), release=False)
    _, log, truth = handover(world, plan, cfg)
    # off by more than the re-grasp threshold (aimed 8 mm off; the held shape's error makes it 5-8)
    assert len(log.tries) >= 2 and truth.gaps[0] > cfg.grasp.regrasp_above
    regrasps = [(a, b) for a, b in zip(log.tries[:-1], log.tries[1:]) if a.contact]
    assert regrasps
    for before, after in regrasps:
        assert before.move is not None and np.linalg.norm(before.move) > 0.002
        expected = np.asarray(before.T_world_tcp) @ np.r_[before.move, 1.0]
        assert np.linalg.norm(np.asarray(after.T_world_tcp)[:3, 3] - expected[:3]) < 0.0015
    # a re-grasp that pushed the cable out of the jaws hands over to the search (no ViTac, no move)
    assert all(t.move is None for t in log.tries if not t.contact)
    last = log.tries[-1]
    assert last.move is None
    g = cfg.grasp
    assert len(log.tries) <= 1 + g.max_regrasps + len(cfg.search)
    assert log.outcome == "held" or len(log.tries) >= 1 + g.max_regrasps or not last.contact
    # without correction the same plan keeps its first grasp
    _, log0, truth0 = handover(world, plan, HandoverConfig(grasp=VitacGraspConfig(correction=False), release=False))
    assert len(log0.tries) == 1 and truth0.gaps[0] == pytest.approx(truth.gaps[0], abs=0.002)


def test_a_cable_off_the_gel_is_found_towards_the_palm(held):
    """Aimed so that the cable lands 15 mm towards the palm, off the gel (which ends 9.3 mm from the
    TCP): the jaws hold it but see no imprint; the hand backs off by half the gel and looks again."""
    world, _, shape = held
    plan = _plan_with_cable_at(world, shape, -0.015)
    _, log, truth = handover(world, plan, HandoverConfig(grasp=VitacGraspConfig(regrasp_above=0.003), release=False))
    assert not log.tries[0].contact and truth.gaps[0] > HANDOVER_GAP
    assert log.tries[0].move == pytest.approx([0.0, 0.0, -world.robot("panda_a").gripper.vitac.sensing_area[1] / 2])
    assert log.outcome == "held" and log.tries[-1].contact and truth.gaps[-1] < HANDOVER_GAP


def test_contact_watch_sees_a_finger_in_the_bench(held):
    """The executed-motion check is the simulator's: an arm driven into the bench is a collision
    (the planner's model agrees: tests/test_plan_handover.py), whatever the plan said."""
    world, _, _ = held
    spec = world.robot("panda_a")
    with SimCell(world) as cell:
        watch = ContactWatch(cell, ["panda_a"])
        watch.phase = "transfer"
        arm = SimArm(cell, "panda_a", Arm.for_robot(spec), np.random.default_rng(0))
        arm.follow([np.array([0.0, 1.7, 0.0, -0.1, 0.0, 1.571, 0.785])])
        hits = watch.collisions()
    assert any(h.other == "bench" and h.phase == "transfer" and h.robot == "panda_a" for h in hits)
    # and standing still there is none
    with SimCell(world) as cell:
        watch = ContactWatch(cell, ["panda_a", "ur10e"])
        watch.grasping = {"ur10e"}
        cell.step(60)
        assert watch.collisions() == []


def test_bad_input(held, tmp_path):
    from dlo import artifacts

    world, _, shape = held
    plan = plan_handover(world, shape, PlanHandoverConfig(l_g=0.10))
    empty = dataclasses.replace(world, gripper_command={**world.gripper_command, "ur10e": 0.085})
    with pytest.raises(InputError, match="holds no cable"):
        handover(empty, plan, HandoverConfig())
    elsewhere = dataclasses.replace(world, robot_q={**world.robot_q, "panda_a": [0.3] * 7})
    with pytest.raises(InputError, match="plan starts where"):
        handover(elsewhere, plan, HandoverConfig())
    prov = artifacts.Provenance(stage="test")
    artifacts.save(world, tmp_path / "world", prov)
    artifacts.save(elsewhere, tmp_path / "other", prov)
    artifacts.save(dataclasses.replace(plan, world_hash=artifacts.content_hash(tmp_path / "world.json")),
                   tmp_path / "plan", prov)
    r = run_dlo("handover", "--world", tmp_path / "other.json", "--plan", tmp_path / "plan", "--out", tmp_path / "o")
    assert r.returncode == 2 and "planned on another world" in r.stderr and not (tmp_path / "o").exists()
    r = run_dlo("handover", "--world", tmp_path / "world.json", "--plan", tmp_path / "plan", "--out",
                tmp_path / "ok", "--truth", tmp_path / "ok.truth", "--overlay", tmp_path / "vitac.png")
    assert r.returncode == 0, r.stderr
    assert "handover: held" in r.stderr and "0 collision(s)" in r.stderr
    assert (tmp_path / "ok" / "world.json").exists() and (tmp_path / "vitac.png").stat().st_size > 1000


def test_a_cable_beyond_the_fingertips_is_found_by_the_search():
    # An assembly experiment's seed 18 (fixtures/handovers/beyond-the-fingertips: the world after the
    # UR's carry and the plan): the uncorrected shape put the cable 8 mm short of where it hung, and
    # swinging it came to lie 16 mm beyond the TCP, past the fingertips (12 mm), 8 mm across. The jaws
    # close on nothing; the search comes in again as wide open as on the approach. (Opened a
    # re-grasp's 21.5 mm, a finger met the cable on the way in and pushed it ahead: missed at every
    # offset of the search, the cable 24-47 mm from the TCP.)
    from dlo import artifacts
    from dlo.schema import HandoverPlan, World
    from tests.conftest import SCENES

    folder = SCENES.parent / "handovers" / "beyond-the-fingertips"
    world, plan = artifacts.load(World, folder / "carried"), artifacts.load(HandoverPlan, folder / "plan")
    _, log, truth = handover(world, plan, HandoverConfig())
    assert not log.tries[0].contact and truth.gaps[0] > 0.015
    assert "search" in [t.state for t in log.transitions]
    assert log.outcome == "held" and truth.held and truth.gaps[-1] < 0.01
