"""The clip fixtures: where they stand, how a cable snaps into one and stays, what the planner sees.

The push: the two mounting robots press the co-grasped cable into a clip with a feedforward force
(paper, Sec. III-C). Here one kinematic body stands in for their fingers: two pads straddling the
clip along the cable, driven down at 20 mm/s by a constraint whose force limit is the push, to the
seated cable's top (so it stalls there instead of pressing on). Its weight is cancelled: the push
is the constraint's force alone. Then it is taken away and the cable left to settle.
"""

import contextlib

import numpy as np
import pytest

from dlo import artifacts
from dlo.geometry import apply, matrix_to_quat
from dlo.schema import World
from dlo.model import clips
from dlo.sim.cell import SimCell
from dlo.world import BinSpec, CableSpec, SimParams, default_cell, FULL_RUN_CABLE_DIAMETER
from tests.conftest import SCENES

PUSH_SPEED = 0.02  # m/s
PUSHER_MASS = 0.2  # kg
PAD_HALF = (0.010, 0.006, 0.005)  # m: across the cable, along it, height
PUSH_BELOW = 0.009  # m: MountConfig.push_below
BELOW_9_5, ABOVE_9_5 = 6.0, 8.0  # N: the 9.5 mm cable stays out under 6 N, seats under 8 N (onto the floor, 6.8 mm
# under the lips)
BELOW_11, ABOVE_11 = 16.0, 20.0  # N: the stiffer 11 mm bin cable: out under 16 N, in under 20 N
HOLDS_9_5, PULLED_OUT_9_5 = 6.0, 8.0  # N: a seated 9.5 mm cable stays under a pull of 6 N up, comes out under 8 N
FULL_RUN_CABLE = CableSpec(length=0.60, diameter=FULL_RUN_CABLE_DIAMETER, mass=0.10)


def cell_world(cables=(), bin_spec=None, only=None) -> World:
    """The default cell; ``only``: keep just that clip (index) on the board."""
    bin_spec = bin_spec or BinSpec()
    robots, cameras, board, clip_specs = default_cell(bin_spec)
    if only is not None:
        clip_specs = [clip_specs[only]]
    return World(backend="sim", seed=0, bin=bin_spec, cables=list(cables), robots=robots, cameras=cameras,
                 board=board, clips=clip_specs, sim=SimParams())


def lay_cable(cell: SimCell, spec: CableSpec):
    """A straight cable along the row of clips, centred on the middle one, just above their lips."""
    clip = cell.world.clips[len(cell.world.clips) // 2]
    T = np.asarray(clip.T_world_clip)
    lip_top = clip.base_height + clip.slot_depth
    above = lip_top + np.sqrt(spec.radius**2 - (clip.slot_width / 2) ** 2) + 0.0015
    s = np.linspace(-spec.length / 2, spec.length / 2, spec.n_segments + 1)
    nodes = T[:3, 3] + s[:, None] * T[:3, 1] + above * T[:3, 2]
    return cell.add_cable(0, nodes)


@contextlib.contextmanager
def laid_over_one_clip(spec: CableSpec):
    """One clip alone on the board (the middle one), the cable laid over it and settled: the cell
    and the clip."""
    with SimCell(cell_world([spec], only=1)) as cell:
        lay_cable(cell, spec)
        cell.step(120)
        yield cell, cell.world.clips[0]


def push(cell: SimCell, clip, force: float, radius: float) -> None:
    """Press the cable into ``clip`` under a push of at most ``force`` N, then take the pusher away."""
    p, kw = cell.p, cell._kw
    T = np.asarray(clip.T_world_clip)
    gap = clip.length / 2 + 0.004 + PAD_HALF[1]  # the pads' centres either side of the clip
    col = p.createCollisionShapeArray([p.GEOM_BOX] * 2, halfExtents=[PAD_HALF] * 2,
                                      collisionFramePositions=[[0, gap, 0], [0, -gap, 0]], **kw)
    quat = matrix_to_quat(T[:3, :3]).tolist()
    start = T[:3, 3] + (clip.base_height + clip.slot_depth + 2 * radius + 0.01 + PAD_HALF[2]) * T[:3, 2]
    # the pads stop with the cable's axis under them PUSH_BELOW under the lips' underside, as the
    # mounting robots' hands push it
    end_z = T[2, 3] + clip.base_height + clip.slot_depth - clip.lip_height - PUSH_BELOW + radius + PAD_HALF[2]
    body = p.createMultiBody(PUSHER_MASS, col, -1, start.tolist(), quat, **kw)
    drive = p.createConstraint(body, -1, -1, -1, p.JOINT_FIXED, [0, 0, 0], [0, 0, 0], start.tolist(),
                               childFrameOrientation=quat, **kw)
    z = start[2]
    for _ in range(int(((start[2] - end_z) / PUSH_SPEED + 0.5) / cell.world.sim.timestep)):
        at = p.getBasePositionAndOrientation(body, **kw)[0]
        # the target runs at most 2 mm ahead of the pads: a stalled push does not wind up
        z = max(z - PUSH_SPEED * cell.world.sim.timestep, end_z, at[2] - 0.002)
        p.changeConstraint(drive, [start[0], start[1], z], maxForce=force, **kw)
        p.applyExternalForce(body, -1, [0, 0, PUSHER_MASS * 9.81], at, p.WORLD_FRAME, **kw)
        cell.step(1)
    p.removeBody(body, **kw)


def pull_up(cell: SimCell, clip, force: float, seconds: float = 1.0) -> None:
    """Pull the cable's segments over ``clip`` (within 2 cm of its ends) straight up with ``force`` N
    in all, ramped up over half of ``seconds``, as a cable bent elsewhere pulls on a clip."""
    p, kw = cell.p, cell._kw
    at = np.asarray(clip.T_world_clip)[:3, 3]
    reach = clip.length / 2 + 0.02
    over = [b for b in cell.body_ids
            if np.abs(np.asarray(p.getBasePositionAndOrientation(b, **kw)[0][:2]) - at[:2]).sum() < reach]
    steps = int(seconds / cell.world.sim.timestep)
    for k in range(steps):
        for b in over:
            where = p.getBasePositionAndOrientation(b, **kw)[0]
            p.applyExternalForce(b, -1, [0.0, 0.0, force * min(1.0, 2 * k / steps) / len(over)], where, p.WORLD_FRAME,
                                 **kw)
        cell.step(1)


def seats(cell: SimCell) -> list[clips.Seat]:
    nodes = cell.cable_nodes()[0]
    return [clips.seat(nodes, c) for c in cell.world.clips]


def test_default_clips_stand_in_a_row_on_the_board():
    """The three clips share one cable direction and lie on one line along it, on the board's top."""
    for bin_spec in (BinSpec(), BinSpec(centre=(0.1, -0.2))):
        w = cell_world(bin_spec=bin_spec)
        Ts = [np.asarray(c.T_world_clip) for c in w.clips]
        y = Ts[0][:3, 1]
        Tb = np.asarray(w.board.T_world_board)
        sx, sy, sz = w.board.size
        top = Tb[2, 3] + sz / 2
        for T, clip in zip(Ts, w.clips):
            assert T[:3, 1] @ y == pytest.approx(1.0)  # same cable direction
            assert T[:3, 2] == pytest.approx([0, 0, 1])  # upright
            offset = T[:3, 3] - Ts[0][:3, 3]
            assert np.linalg.norm(np.cross(offset, y)) < 1e-9  # on the line through the first, along y
            assert T[2, 3] == pytest.approx(top)  # standing on the board's top
            for box in clips.clip_boxes(clip):  # every corner over the board
                corners = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]) * box.half_extents
                pts = apply(T @ box.T_clip_box, corners)
                local = apply(np.linalg.inv(Tb), pts)
                assert np.all(np.abs(local[:, 0]) <= sx / 2) and np.all(np.abs(local[:, 1]) <= sy / 2)
                assert np.all(pts[:, 2] >= top - 1e-9)
        spacing = np.diff([(T[:3, 3] - Ts[0][:3, 3]) @ y for T in Ts])
        assert spacing == pytest.approx([0.10, 0.10])


def test_seat_geometry():
    """seat() on hand-made centrelines: through the pocket, over the lips, beside the clip, dipping in."""
    clip = cell_world().clips[1]
    T = np.asarray(clip.T_world_clip)
    s = np.linspace(-0.05, 0.05, 21)

    def line(z, x=0.0):
        return T[:3, 3] + s[:, None] * T[:3, 1] + z * T[:3, 2] + x * T[:3, 0]

    ceiling = clip.base_height + clip.slot_depth - clip.lip_height
    inside = clips.seat(line(ceiling - 0.003), clip)
    assert inside.mounted and inside.covered == 1.0 and inside.depth == pytest.approx(0.003)
    assert not clips.mounted(line(ceiling + 0.004), clip)  # resting on the lips
    assert not clips.mounted(line(ceiling - 0.003, x=0.02), clip)  # beside it
    assert clips.seat(line(0.05) + [0, 0, 1.0], clip).depth is not None
    far = T[:3, 3] + (s[:, None] + 0.2) * T[:3, 1]
    assert clips.seat(far, clip).depth is None  # does not cross the clip's length
    # in at one end, out again before the other: a U dipping into the pocket is not mounted
    u = line(ceiling - 0.003)
    u[s > 0.004] += 0.02 * T[:3, 2]
    assert not clips.mounted(u, clip)


@pytest.mark.parametrize("spec", [FULL_RUN_CABLE, CableSpec()], ids=["9.5mm", "11mm"])
def test_cable_laid_over_the_clips_rests_on_the_lips(spec):
    """Laid on the clips without a push, a cable wider than the entrance stays on top of the lips."""
    with SimCell(cell_world([spec])) as cell:
        lay_cable(cell, spec)
        cell.step(360)
        for s in seats(cell):
            assert not s.mounted and s.covered == 0.0
            assert s.depth < -0.002  # the axis well above the lips' underside


@pytest.mark.parametrize("spec,below,above", [(FULL_RUN_CABLE, BELOW_9_5, ABOVE_9_5), (CableSpec(), BELOW_11, ABOVE_11)],
                         ids=["9.5mm", "11mm"])
def test_push_seats_the_cable_above_a_threshold_and_it_stays(spec, below, above):
    """One clip alone on the board (with its neighbours 10 cm away the cable laid over them bends
    between their lips, and what a pad push does depends on the whole span: the robots push every
    clip): it holds against a push too weak to squeeze the cable through its entrance and lets it in
    under a stronger one; once in, the cable stays under the lips. Thresholds measured with the
    default clip (lip stiffness 12000 N/m), the push stepped by 2 N: see BELOW_9_5 and the rest."""
    with laid_over_one_clip(spec) as (cell, middle):
        push(cell, middle, below, spec.radius)
        cell.step(240)
        assert not any(s.mounted for s in seats(cell))
        push(cell, middle, above, spec.radius)
        cell.step(240)
        first = seats(cell)
        cell.step(480)
        later = seats(cell)
        assert [s.mounted for s in later] == [True]
        assert first[0].mounted
        s = later[0]
        assert 0.0 < s.depth < 0.008 and s.lateral < 0.0015 and s.covered == 1.0
        assert abs(s.depth - first[0].depth) < 0.0005  # settled, not creeping out
        assert clips.mounted(cell.cable_nodes()[0], middle)


@pytest.mark.parametrize("force,stays", [(HOLDS_9_5, True), (PULLED_OUT_9_5, False)], ids=["holds", "pulled-out"])
def test_a_seated_cable_holds_against_a_pull(force, stays):
    """Once seated, the lips keep the cable against a pull up of 6 N (the cable's own spring-back
    beside a clip: at 6000 N/m the clip let it go under 4 N, and a seated cable sprang out as the
    mounting hand beside it opened), and give it back under 8 N: the contact gives both ways alike."""
    with laid_over_one_clip(FULL_RUN_CABLE) as (cell, clip):
        push(cell, clip, ABOVE_9_5, FULL_RUN_CABLE.radius)
        cell.step(240)
        assert seats(cell)[0].mounted
        pull_up(cell, clip, force)
        assert seats(cell)[0].mounted == stays


def test_planning_scene_clip_boxes_are_the_simulated_boxes():
    """The planner's clip obstacles are the boxes pybullet collides with."""
    from dlo.planning.scene import PlanningScene

    w = cell_world()
    scene = PlanningScene(w, "panda_a")
    T_world_base = np.asarray(w.robot("panda_a").T_world_base)
    planned = {}
    for g in scene.collision.geometryObjects:
        if g.name.startswith("clip"):
            T = T_world_base @ g.placement.homogeneous
            planned.setdefault(g.name.split("/")[0], []).append((T[:3, 3], T[:3, :3], 2 * np.asarray(g.geometry.halfSide)))
    with SimCell(w) as cell:
        p, kw = cell.p, cell._kw
        simulated = {}
        for clip in w.clips:
            body = cell.static_ids[clip.name]
            frame = p.getBasePositionAndOrientation(body, **kw)
            for shape in p.getCollisionShapeData(body, -1, **kw):
                assert shape[2] == p.GEOM_BOX
                pos, orn = p.multiplyTransforms(frame[0], frame[1], shape[5], shape[6])
                R = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
                simulated.setdefault(clip.name, []).append((np.array(pos), R, np.array(shape[3])))
    assert sorted(planned) == sorted(simulated) == [c.name for c in w.clips]
    for name, boxes in simulated.items():
        assert len(boxes) == len(planned[name]) == 5
        for pos, R, size in boxes:
            match = [b for b in planned[name] if np.linalg.norm(b[0] - pos) < 1e-6]
            assert len(match) == 1, name
            # a box is the same whichever way round its axes are labelled: compare world extents
            assert np.abs(R) @ size == pytest.approx(np.abs(match[0][1]) @ match[0][2], abs=1e-6)


def test_older_worlds_load_with_the_default_clip_shape():
    """Worlds saved before the clip's shape fields existed load with the defaults and build."""
    from dlo.world import ClipSpec

    for scene in ("fullrun", "small"):
        world = artifacts.load(World, SCENES / scene / "world.json")
        default = ClipSpec("default", np.eye(4).tolist())
        assert world.clips and all(c.lip_stiffness == default.lip_stiffness for c in world.clips)
        with SimCell(world) as cell:
            assert all(c.name in cell.static_ids for c in world.clips)
