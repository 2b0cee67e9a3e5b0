"""The simulated cell against what it promises: physics, determinism, kinematics, truth."""


import numpy as np
import pytest

from dlo import artifacts
from dlo.schema import Frame, FrameTruth
from dlo.geometry import quat_to_matrix
from dlo.schema import World
from dlo.world import BinSpec, CableSpec, SimParams, default_cell
from dlo.sim.cell import SimCell
from dlo.sim.binfill import inside_bin
from dlo.sim.truth import sample_centrelines, visible_samples
from tests.conftest import run_dlo

SCENE_NAMES = ["small", "medium", "paper"]


def empty_world(cables=()):
    robots, cameras, board, clips = default_cell(BinSpec())
    return World(backend="sim", seed=0, bin=BinSpec(), cables=list(cables), robots=robots, cameras=cameras,
                 board=board, clips=clips, sim=SimParams())


def test_pybullet_world_frame_torque_is_world_frame():
    """The spring model applies torques in WORLD_FRAME; older pybullets swapped the flags (bullet3 #1949)."""
    with SimCell(empty_world()) as cell:
        p = cell.p
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=[0.1, 0.05, 0.02], physicsClientId=cell.client)
        body = p.createMultiBody(1, col, -1, [0, 0, 1], p.getQuaternionFromEuler([0, np.pi / 2, 0]),
                                 physicsClientId=cell.client)
        p.setGravity(0, 0, 0, physicsClientId=cell.client)
        p.applyExternalTorque(body, -1, [1, 0, 0], p.WORLD_FRAME, physicsClientId=cell.client)
        p.stepSimulation(physicsClientId=cell.client)
        w = np.array(p.getBaseVelocity(body, physicsClientId=cell.client)[1])
    assert w[0] > 0 and abs(w[1]) < 1e-9 and abs(w[2]) < 1e-9


def test_cantilever_deflection_matches_bending_stiffness():
    """A clamped horizontal cable sags as an Euler-Bernoulli cantilever of stiffness EI: delta = w L^4 / (8 EI)."""
    spec = CableSpec(length=0.20, segment_length=0.02, connector_mass=0.0, connector_size=(0.002, 0.002, 0.002),
                     mass=0.0625, bending_stiffness=0.03)  # small deflection: ~8 % of the length
    with SimCell(empty_world([spec])) as cell:
        n = spec.n_segments
        nodes = np.column_stack([np.linspace(0, spec.length, n + 1), np.zeros(n + 1), np.full(n + 1, 0.6)])
        cable = cell.add_cable(0, nodes)
        p, kw = cell.p, {"physicsClientId": cell.client}
        root = cable.body_ids[0]
        pos, orn = p.getBasePositionAndOrientation(root, **kw)
        p.createConstraint(root, -1, -1, -1, p.JOINT_FIXED, [0, 0, 0], [0, 0, 0], pos, childFrameOrientation=orn, **kw)
        cell.step(1440)
        tip = cell.cable_nodes()[0][-1]
    w = spec.mass * 9.81 / spec.length
    L = spec.length - spec.length / n / 2  # the clamp holds the first segment at its centre
    expected = w * L**4 / (8 * spec.bending_stiffness)
    sag = 0.6 - tip[2]
    assert sag == pytest.approx(expected, rel=0.10), (sag, expected)


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_fixture_bin_is_settled_and_inside(scenes, name):
    world = artifacts.load(World, scenes / name / "world")
    assert world.settle["all_inside"] and world.settle["max_stretch"] <= 0.05
    assert world.settle["kinetic_energy"] < 2e-7 * len(world.cables)
    with SimCell(world) as cell:
        nodes = cell.cable_nodes()
        assert inside_bin(nodes, world.bin, [c.radius for c in world.cables])
        assert cell.joint_stretch() <= 0.05


def test_restored_world_reads_back_and_steps_deterministically(scenes):
    world = artifacts.load(World, scenes / "small" / "world")
    with SimCell(world) as cell:
        pos, quat, lin, ang = cell.read_bodies()
    np.testing.assert_allclose(pos, world.seg_pos, atol=1e-9)
    np.testing.assert_allclose(quat, world.seg_quat, atol=1e-9)
    runs = []
    for _ in range(2):
        with SimCell(world) as cell:
            cell.step(120)
            runs.append(cell.to_world())
    np.testing.assert_array_equal(runs[0].seg_pos, runs[1].seg_pos)
    # A restored pile has lost pybullet's contact warm-start, and relaxes once by up to ~2.5 mm
    # (measured on the fixtures); anything larger means the restore itself is wrong.
    moved = np.abs(runs[0].seg_pos - world.seg_pos).max()
    assert moved < 0.004, f"a settled bin moved {moved * 1000:.1f} mm in 0.5 s after restore"


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_visible_centreline_lies_in_its_own_mask(scenes, name):
    frame = artifacts.load(Frame, scenes / name / "top")
    truth = artifacts.load(FrameTruth, scenes / name / "top.truth")
    C = len(truth.cable_radius)
    nodes = [truth.centreline_of(i) for i in range(C)]
    pts, owner = sample_centrelines(nodes)
    vis, uv = visible_samples(pts, owner, np.array(truth.cable_radius), frame.intrinsics.matrix(),
                              np.asarray(truth.T_world_camera_true), truth.depth_true)
    assert vis.sum() > 0.3 * len(pts)
    ids = truth.cable_ids[uv[vis, 1], uv[vis, 0]]
    wrong = np.flatnonzero(ids != owner[vis])
    assert len(wrong) == 0, f"{len(wrong)} of {vis.sum()} visible samples fall outside their cable's mask"
    for i in truth.top_layer:
        assert not truth.covered_by[i].any()
    assert truth.top_layer, "every bin has a top layer"
    assert artifacts.content_hash(scenes / name / "top") == truth.frame_hash


def test_ur10e_forward_kinematics_match_published_dh():
    from dlo.model.robots import UR10E_DH as dh

    world = empty_world()
    rng = np.random.default_rng(0)
    with SimCell(world) as cell:
        p, kw = cell.p, {"physicsClientId": cell.client}
        body = cell.robot_ids["ur10e"]
        arm = cell.arm_joints("ur10e")
        tool0 = cell.joint_index("ur10e", "wrist_3_link-tool0_fixed_joint")
        base = p.getLinkState(body, cell.joint_index("ur10e", "base_link-base_fixed_joint"), **kw)
        T_world_base = np.eye(4)  # the UR controller's "base" frame, where the DH chain starts
        T_world_base[:3, :3] = quat_to_matrix(np.array(base[5]))
        T_world_base[:3, 3] = base[4]
        for _ in range(5):
            q = rng.uniform(-np.pi, np.pi, 6)
            for j, v in zip(arm, q):
                p.resetJointState(body, j, v, **kw)
            st = p.getLinkState(body, tool0, computeForwardKinematics=True, **kw)
            got = np.linalg.inv(T_world_base) @ np.r_[np.array(st[4]), 1.0]
            expected = _ur_dh_fk(q, dh)[:, 3]
            np.testing.assert_allclose(got[:3], expected[:3], atol=1e-5)


def _ur_dh_fk(q, dh):
    a = [0, dh["a2"], dh["a3"], 0, 0, 0]
    d = [dh["d1"], 0, 0, dh["d4"], dh["d5"], dh["d6"]]
    alpha = [np.pi / 2, 0, 0, np.pi / 2, -np.pi / 2, 0]
    T = np.eye(4)
    for i in range(6):
        ct, st, ca, sa = np.cos(q[i]), np.sin(q[i]), np.cos(alpha[i]), np.sin(alpha[i])
        T = T @ np.array([[ct, -st * ca, st * sa, a[i] * ct], [st, ct * ca, -ct * sa, a[i] * st],
                          [0, sa, ca, d[i]], [0, 0, 0, 1]])
    return T


def test_depth_noise_grows_with_distance_and_edges_drop():
    from dlo.sim.camera import apply_sensor_model
    from dlo.world import SensorNoise

    rng = np.random.default_rng(0)
    depth = np.full((200, 200), 0.5, np.float32)
    depth[:, 100:] = 1.5
    rgb = np.zeros((200, 200, 3), np.uint8)
    noise = SensorNoise(edge_dropout=1.0, random_dropout=0.0, extrinsic_trans_sigma=0.01)
    _, noisy, T = apply_sensor_model(rgb, depth, np.eye(4), noise, rng)
    near, far = noisy[:, 10:90] - 0.5, noisy[:, 110:190] - 1.5
    assert np.nanstd(far) / np.nanstd(near) == pytest.approx(
        (noise.depth_sigma0 + noise.depth_sigma_z2 * 1.5**2) / (noise.depth_sigma0 + noise.depth_sigma_z2 * 0.25),
        rel=0.1)
    assert np.isnan(noisy[:, 99:101]).all() and not np.isnan(noisy[:, 10:90]).any()
    assert 0 < np.linalg.norm(T[:3, 3]) < 0.06


def test_new_bin_is_deterministic_and_seeded(tmp_path):
    for d in ("a", "b"):
        r = run_dlo("sim", "new-bin", "--cables", 31, "--seed", 7, "--out", tmp_path / d)
        assert r.returncode == 0, r.stderr
    ha, hb = (artifacts.content_hash(tmp_path / d / "world") for d in ("a", "b"))
    assert ha == hb
    r = run_dlo("sim", "new-bin", "--cables", 31, "--seed", 8, "--out", tmp_path / "c")
    assert r.returncode == 0, r.stderr
    assert artifacts.content_hash(tmp_path / "c" / "world") != ha
    wa, wc = (artifacts.load(World, tmp_path / d / "world") for d in ("a", "c"))
    assert np.abs(wa.seg_pos - wc.seg_pos).max() > 0.05


def test_capture_from_a_saved_world_is_reproducible(tmp_path, scenes):
    for d in ("a", "b"):
        r = run_dlo("capture", "--world", scenes / "small" / "world.json", "--camera", "top",
                    "--out", tmp_path / d / "top", "--truth", tmp_path / d / "truth")
        assert r.returncode == 0, r.stderr
    assert artifacts.content_hash(tmp_path / "a" / "top") == artifacts.content_hash(tmp_path / "b" / "top")
    assert artifacts.content_hash(tmp_path / "a" / "top") == artifacts.content_hash(scenes / "small" / "top")


def test_a_live_cells_frame_is_the_capture_stages_frame(scenes):
    # the acting stages read cameras mid-stage through SimCell.frame: the same render and sensor
    # model (noise, calibration error, bin outline) as `dlo capture`
    from dlo.sim.cell import SimCell
    from dlo.stages.capture import CaptureConfig, capture

    world = artifacts.load(World, scenes / "small" / "world")
    captured = capture(world, "inclined", CaptureConfig(seed=5)).frame
    with SimCell(world, physics=False) as cell:
        live = cell.frame("inclined", seed=5)
    assert np.array_equal(live.rgb, captured.rgb)
    assert np.array_equal(live.depth, captured.depth, equal_nan=True)
    assert live.T_world_camera == captured.T_world_camera
    assert live.workspace == captured.workspace


def test_rendered_cable_has_its_true_width():
    """capture draws each cable as a tube mesh: its mask is as wide as the cable's projected diameter."""
    from dlo.sim.camera import render

    spec = CableSpec()
    widths, expected = [], []
    n = spec.n_segments
    for y in np.linspace(0.0, 0.004, 9):  # sub-pixel offsets: the mean width has no quantisation bias
        nodes = np.column_stack([np.linspace(-0.25, 0.25, n + 1), np.full(n + 1, y), np.full(n + 1, 0.0205)])
        with SimCell(empty_world([spec])) as cell:
            cell.add_cable(0, nodes)
            world = cell.to_world()
        cam = world.camera("top")
        with SimCell(world, physics=False) as cell:
            _, _, seg = render(cell.client, cam)
            tube = cell.cables[0].body_ids[0]
        widths.append((seg[:, 280:360] == tube).sum(0).mean())
        top_distance = cam.T_world_camera[2][3] - (0.0205 + spec.radius)
        expected.append(spec.diameter * cam.intrinsics.fy / top_distance)
    assert np.mean(widths) == pytest.approx(np.mean(expected), abs=0.5), (widths, expected)


def test_wrist_ft_sensor_carries_the_gripper():
    """At rest the F/T joint carries the gripper's weight: the signal pick's entanglement check builds on."""
    with SimCell(empty_world()) as cell:
        p, kw = cell.p, {"physicsClientId": cell.client}
        body = cell.robot_ids["ur10e"]
        ft = cell.joint_index("ur10e", "ft_sensor_joint")
        cell.step(240)
        force = np.array(p.getJointState(body, ft, **kw)[2][:3])
        below = [j for j in range(ft + 1, p.getNumJoints(body, **kw))]
        mass = sum(p.getDynamicsInfo(body, j, **kw)[0] for j in [ft] + below)
    assert np.linalg.norm(force) == pytest.approx(mass * 9.81, rel=0.05)


def test_a_cable_beside_another_does_not_cover_it():
    # A bug: any sample of another cable within r_i + r_j + 1 mm in XY and higher by any amount
    # counted as covering, so two cables lying side by side, one a millimetre higher, hid each
    # other's top-layer status, and bins had no uncovered cable at all.
    from types import SimpleNamespace

    from dlo.sim.truth import covered_by
    from dlo.world import CableSpec

    world = SimpleNamespace(cables=[CableSpec(), CableSpec(), CableSpec()])
    r = CableSpec().radius
    x = np.linspace(-0.1, 0.1, 41)
    lying = np.column_stack([x, np.zeros_like(x), np.full_like(x, r)])
    beside = np.column_stack([x, np.full_like(x, 2 * r), np.full_like(x, r + 0.001)])  # touching, 1 mm higher
    across = np.column_stack([np.zeros_like(x), x, np.full_like(x, 3 * r)])  # lies across both
    points = np.vstack([lying, beside, across])
    owner = np.repeat([0, 1, 2], len(x))
    cover = covered_by(world, points, owner)
    assert not cover[0, 1] and not cover[1, 0], "side by side is not on top"
    assert cover[0, 2] and cover[1, 2], "the crossing cable covers both"
    assert not cover[2].any()


def test_spring_torques_are_the_matrix_formulas():
    # the quaternion evaluation against tau = -R_i K log(R_i^T R_j) - c (w_j - w_i) through rotation
    # matrices (the cable module's docstring); a quaternion and its negative are one rotation
    from scipy.spatial.transform import Rotation

    from dlo.sim.cable import SpringNetwork

    rng = np.random.default_rng(3)
    n = 40
    springs = SpringNetwork(1 / 240)
    springs.body_i = [i for i in range(n - 1) if i % 10 != 9]
    springs.body_j = [i + 1 for i in springs.body_i]
    springs.k = rng.uniform(0.5, 2.0, (len(springs.body_i), 3)).tolist()
    springs.c = rng.uniform(0.0, 0.1, len(springs.body_i)).tolist()
    quats = (Rotation.random(n, random_state=3) * Rotation.from_rotvec(rng.normal(0, 0.4, (n, 3)))).as_quat()
    quats[::3] *= -1
    quats[5] = quats[4]  # no bend at all
    spins = rng.normal(size=(n, 3))

    bi, bj = np.array(springs.body_i), np.array(springs.body_j)
    R = quat_to_matrix(quats)
    theta = Rotation.from_matrix(np.einsum("nji,njk->nik", R[bi], R[bj])).as_rotvec()
    tau = -np.einsum("nij,nj->ni", R[bi], np.array(springs.k) * theta) \
        - np.array(springs.c)[:, None] * (spins[bj] - spins[bi])
    expected = np.zeros((n, 3))
    np.add.at(expected, bj, tau)
    np.add.at(expected, bi, -tau)
    assert np.allclose(springs.torques(quats, spins), expected, atol=1e-12)


def test_a_cable_pressed_into_the_floor_is_inside_one_through_it_is_not():
    # A bug: the bottom cable of seed 205's pile, pressed 2.1 mm into the floor by the 30 above it
    # (soft contacts), made the bin 'settled with a cable outside the bin' at a 2 mm tolerance.
    from dlo.sim.binfill import outside_bin

    b = BinSpec()
    r = 0.0055
    cx, cy = b.centre
    line = np.column_stack([np.linspace(cx - 0.1, cx + 0.1, 5), np.full(5, cy), np.full(5, b.floor_z + r)])
    assert outside_bin([line - [0, 0, 0.0021]], b, [r]) is None
    assert "sank" in outside_bin([line - [0, 0, 0.008]], b, [r])
    assert "wall" in outside_bin([line + [0, b.inner_size[1] / 2, 0]], b, [r])
    assert "rim" in outside_bin([line + [0, 0, b.rim_z]], b, [r])
