"""mount: the two Pandas press a held cable into the clips; the simulator judges where it lies after
they let go. A world in which panda_a holds the full-run cable (0.60 m, 9.5 mm) by its middle,
as a handover leaves it; bad input refused with the world left as it was."""

import dataclasses

import numpy as np
import pytest

from dlo import artifacts
from dlo.errors import ActionError, InputError
from dlo.schema import World
from dlo.sim import clips
from dlo.sim.cable import world_centrelines
from dlo.world import CableSpec, FULL_RUN_CABLE_DIAMETER
from dlo.holding import holders
from stages.mount import MountConfig, mount
from stages.new_held import NewHeldConfig, new_held
from tests.conftest import SCENES, run_dlo

FULL_RUN_CABLE = CableSpec(length=0.60, diameter=FULL_RUN_CABLE_DIAMETER, mass=0.10)


@pytest.fixture(scope="module")
def held_by_panda():
    return new_held(NewHeldConfig(robot="panda_a", cable=FULL_RUN_CABLE, grasp_at=0.5, tcp=(0.88, -0.60, 0.50)))


def test_the_fixture_world_has_panda_a_holding_the_cable(held_by_panda):
    assert holders(held_by_panda) == {"panda_a": 0}


def test_one_clip_mount(held_by_panda):
    """One clip: the carrier before it, the helper joins just beyond it (leaning away, the hands 6 cm
    apart), both push; the cable's true centreline runs through the pocket after both let go."""
    after, log, truth = mount(held_by_panda, None, MountConfig(clips=("clip2",)))
    assert log.outcome == "mounted", log.failure
    assert log.released and [p.seated for p in log.pushes] == [True]
    assert truth.mounted == {"clip2": True}
    assert truth.depth["clip2"] > 0  # under the lips
    assert truth.collisions == []
    assert holders(after) == {}  # both let go
    assert clips.mounted(world_centrelines(after)[0], after.clips[1])


def test_three_clip_mount(held_by_panda):
    """The row: the helper joins beyond the last clip, the first is pushed by both, the carrier walks
    to the middle one, the helper to the last; every clip holds the cable after both let go, and no
    arm touched anything but the cable (the simulator's contacts)."""
    after, log, truth = mount(held_by_panda, None, MountConfig())
    assert log.outcome == "mounted", log.failure
    assert [p.clip for p in log.pushes] == ["clip1", "clip2", "clip3"]
    assert all(p.seated for p in log.pushes)
    assert truth.mounted == {"clip1": True, "clip2": True, "clip3": True}
    assert truth.collisions == []
    for p in log.pushes:  # every grasp beside a clip ended with the cable near the TCP
        assert p.grasp and p.grasp[-1].gap is not None and p.grasp[-1].gap < 0.0093


def test_a_world_where_no_panda_holds_a_cable_is_refused():
    world = artifacts.load(World, SCENES / "small" / "world.json")
    with pytest.raises(InputError, match="no Panda holds a cable"):
        mount(world, None, MountConfig())


def test_unknown_clip_is_refused(held_by_panda):
    with pytest.raises(InputError, match="unknown clip"):
        mount(held_by_panda, None, MountConfig(clips=("clip9",)))


def test_a_clip_out_of_reach_fails_before_anything_moves(held_by_panda):
    far = dataclasses.replace(held_by_panda, clips=[dataclasses.replace(
        c, T_world_clip=(np.asarray(c.T_world_clip) + np.pad([[3.0], [0], [0]], ((0, 1), (3, 0)))).tolist())
        for c in held_by_panda.clips])
    with pytest.raises(ActionError, match="out of the .* reach"):
        mount(far, None, MountConfig(clips=("clip1",)))


def test_cli_bad_input_exits_2_and_writes_nothing(tmp_path, held_by_panda):
    from cli.common import provenance

    world = artifacts.save(held_by_panda, tmp_path / "held", provenance("test", MountConfig()))
    r = run_dlo("mount", "--world", SCENES / "small" / "world.json", "--out", tmp_path / "a")
    assert r.returncode == 2 and "no Panda holds a cable" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = run_dlo("mount", "--world", world, "--clips", "clip9", "--out", tmp_path / "b")
    assert r.returncode == 2 and "unknown clip" in r.stderr
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
