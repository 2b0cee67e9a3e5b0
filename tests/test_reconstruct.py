"""reconstruct + correct: the held cable's shape from the inclined view, corrected by touch,
measured against the simulator's truth; the algorithm's pieces on synthetic points; bad input."""

import dataclasses

import numpy as np
import pytest

from dlo import artifacts
from dlo.errors import InputError
from dlo.perception.correct import CorrectConfig
from dlo.perception.held import ReconstructConfig
from dlo.perception import held
from dlo.perception.evaluate import centreline_error
from dlo.schema import HeldShape
from dlo.stages.capture import CaptureConfig, capture
from dlo.stages.capture_tactile import TactileCaptureConfig, capture_tactile
from dlo.stages.correct import correct
from dlo.stages.new_held import NewHeldConfig, new_held
from dlo.stages.reconstruct import reconstruct
from tests.conftest import run_dlo


@pytest.fixture(scope="module")
def held_cell():
    world = new_held(NewHeldConfig(seed=2))
    tf, tt = capture_tactile(world, "ur10e", TactileCaptureConfig())
    return world, tf, tt


def test_reconstruction_follows_the_true_centreline(held_cell):
    """Without calibration error the visual shape lies on the cable: every observed point within
    3 mm of the true centreline on average, bridged points where the jaws hide it."""
    world, tf, _ = held_cell
    cap = capture(world, "inclined", CaptureConfig(extrinsic_trans_sigma=0.0, extrinsic_rot_sigma_deg=0.0))
    rec = reconstruct(cap.frame, tf, ReconstructConfig())
    s, truth = rec.shape, cap.truth.centreline_of(0)
    observed = centreline_error(s.points[s.observed], truth)
    assert observed["mean"] < 0.003
    assert centreline_error(s.points, truth)["coverage"] > 0.9
    assert (~s.observed).any() and s.observed.mean() > 0.7
    # the bridge lies where the jaws are
    tcp = np.asarray(tf.T_world_tcp)[:3, 3]
    assert np.linalg.norm(s.points[~s.observed] - tcp, axis=1).min() < 0.01
    assert s.clusters >= 2 and len(s.raw) == len(s.raw_cluster)


def test_correction_removes_the_calibration_drift(held_cell):
    """With the inclined camera's default calibration error (8 mm, 0.3 deg), the visual shape is
    off by about a centimetre; the tactile correction brings it within 5 mm and moves it by the
    drift's size."""
    world, tf, tt = held_cell
    cap = capture(world, "inclined", CaptureConfig())
    rec = reconstruct(cap.frame, tf, ReconstructConfig())
    cor = correct(rec.shape, tf, CorrectConfig())
    truth = cap.truth.centreline_of(0)
    before = centreline_error(rec.shape.points, truth)["mean"]
    after = centreline_error(cor.points, truth)["mean"]
    assert before > 0.008 and after < 0.005 and after < before
    assert cor.corrected and cor.matched_on == "interpolated"
    assert np.allclose(cor.points - rec.shape.points, cor.correction, atol=1e-6)
    # p_c from touch and proprioception lies on the true axis (within 3 mm)
    assert np.linalg.norm(np.asarray(cor.grasp_centre) - tt.axis_point) < 0.003
    # the camera sees the jaws where the drift puts them along the cable (within 3 mm)
    T_true, T_seen = np.asarray(cap.truth.T_world_camera_true), np.asarray(cap.frame.T_world_camera)
    tcp = np.asarray(tt.T_world_tcp_true)
    drift = (T_seen @ np.linalg.inv(T_true) @ np.r_[tcp[:3, 3], 1.0])[:3] - tcp[:3, 3]
    assert abs((np.asarray(rec.shape.jaws_offset) - drift) @ tcp[:3, 1]) < 0.003


def test_chain_joins_two_hanging_ends_at_the_jaws():
    """Both ends of a held cable hang down side by side: ordering the clusters along their
    principal axis would mix them; the least-gap chain joins them where they meet, at the top."""
    s = np.linspace(0, 1, 40)[:, None]
    left_top, left_bottom = np.array([-0.02, 0, 0.5]), np.array([-0.05, 0, 0.2])
    right_top, right_bottom = np.array([0.02, 0, 0.5]), np.array([0.05, 0, 0.15])
    left_upper = left_bottom + (left_top - left_bottom) * (0.5 + 0.5 * s)
    left_lower = left_bottom + (left_top - left_bottom) * (0.45 * s)
    right = right_top + (right_bottom - right_top) * s
    order = held.chain([right, left_lower, left_upper[::-1]])
    joined = np.vstack(order)
    ends = {tuple(np.round(joined[0], 3)), tuple(np.round(joined[-1], 3))}
    assert ends == {tuple(np.round(left_bottom, 3)), tuple(np.round(right_bottom, 3))}


def test_bridge_of_a_straight_gap_stays_on_the_line():
    line = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    a = np.linspace(0, 0.1, 21)[:, None] * line
    b = np.linspace(0.15, 0.25, 21)[:, None] * line
    filled = held.bridge(a, b, 5, 20, 100)
    assert len(filled) == 100
    off = filled - (filled @ line)[:, None] * line
    assert np.abs(off).max() < 1e-9
    assert (filled @ line).min() > 0.1 and (filled @ line).max() < 0.15


def test_estimate_drops_outliers_and_marks_bridged_points():
    t = np.linspace(0, 0.12, 100)[:, None]
    a = np.hstack([t, np.zeros_like(t), np.zeros_like(t)])
    b = a + [0.16, 0, 0]
    stray = np.array([[0.1, 0.3, 0.0], [0.5, 0.5, 0.5]])
    est = held.estimate([a, stray, b], eps=0.02, min_samples=10, gap_min=0.01, order=5, support=20, fill=100,
                        spacing=0.005, diameter=0.011)
    assert est.clusters == 2
    assert (est.labels[100:102] == -1).all()  # the two stray points are noise
    assert np.abs(est.points[:, 1:]).max() < 1e-3  # the shape stays on the line
    bridged = est.points[~est.observed, 0]
    assert bridged.min() > 0.115 and bridged.max() < 0.165


def test_fewer_points_than_dbscan_needs_are_refused():
    with pytest.raises(InputError, match="min samples"):
        held.estimate([np.zeros((5, 3))], eps=0.02, min_samples=10, gap_min=0.01, order=5, support=20,
                      fill=100, spacing=0.005, diameter=0.011)


def test_no_cable_at_the_gripper_is_refused(held_cell):
    world, tf, _ = held_cell
    cap = capture(world, "inclined", CaptureConfig())
    T = np.asarray(tf.T_world_tcp, float).copy()
    T[:3, 3] += [0.0, 0.0, 0.6]  # proprioception says the gripper is far above anything in view
    with pytest.raises(InputError, match="no cable visible"):
        reconstruct(cap.frame, dataclasses.replace(tf, T_world_tcp=T.tolist()), ReconstructConfig())


def test_a_tcp_pose_that_is_not_rigid_is_refused(held_cell):
    world, tf, _ = held_cell
    cap = capture(world, "inclined", CaptureConfig())
    T = np.asarray(tf.T_world_tcp, float).copy()
    T[:3, :3] *= 1.1
    with pytest.raises(InputError, match="not a rigid transform"):
        reconstruct(cap.frame, dataclasses.replace(tf, T_world_tcp=T.tolist()), ReconstructConfig())
    rec = reconstruct(cap.frame, tf, ReconstructConfig())
    with pytest.raises(InputError, match="not a rigid transform"):
        correct(rec.shape, dataclasses.replace(tf, T_world_tcp=T.tolist()), CorrectConfig())


def test_cli_chain_and_bad_input(tmp_path):
    """The commands in a row, as a user runs them; then bad input: one line, exit 2, nothing
    written."""
    def ok(*args):
        r = run_dlo(*args)
        assert r.returncode == 0, r.stderr
        return r

    ok("sim", "new-held", "--out", tmp_path / "h", "--seed", "3")
    w = tmp_path / "h" / "world.json"
    ok("capture", "--world", w, "--camera", "inclined", "--out", tmp_path / "inc", "--truth", tmp_path / "inc.truth")
    ok("capture-tactile", "--world", w, "--out", tmp_path / "tac", "--truth", tmp_path / "tac.truth",
       "--overlay", tmp_path / "tac.png")
    ok("reconstruct", "--frame", tmp_path / "inc.json", "--tactile", tmp_path / "tac.json", "--out", tmp_path / "raw",
       "--overlay", tmp_path / "raw.png")
    ok("correct", "--shape", tmp_path / "raw", "--tactile", tmp_path / "tac", "--out", tmp_path / "cor",
       "--overlay", tmp_path / "cor.png")
    raw = ok("eval", "held-shape", "--shape", tmp_path / "raw", "--truth", tmp_path / "inc.truth").stdout
    cor = ok("eval", "held-shape", "--shape", tmp_path / "cor", "--truth", tmp_path / "inc.truth",
             "--out", tmp_path / "cor.eval.json").stdout
    assert "visual shape" in raw and "corrected shape" in cor
    for png in ("tac.png", "raw.png", "cor.png", "cor-tactile.png"):
        assert (tmp_path / png).stat().st_size > 1000

    # a tactile frame whose image shows no contact: exit 2, one line, no output
    from dlo.schema import TactileFrame

    tf = artifacts.load(TactileFrame, tmp_path / "tac")
    artifacts.save(dataclasses.replace(tf, image=tf.reference.copy()), tmp_path / "blank",
                   artifacts.Provenance(stage="test"))
    r = run_dlo("correct", "--shape", tmp_path / "raw", "--tactile", tmp_path / "blank", "--out", tmp_path / "bad")
    assert r.returncode == 2 and "no contact" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "bad.json").exists()
    # ... unless told to keep the visual shape then (the full run's config): S~ unchanged, uncorrected
    r = ok("correct", "--shape", tmp_path / "raw", "--tactile", tmp_path / "blank", "--set", 'without_contact="keep"',
           "--out", tmp_path / "kept", "--overlay", tmp_path / "kept.png")
    kept, visual = artifacts.load(HeldShape, tmp_path / "kept"), artifacts.load(HeldShape, tmp_path / "raw")
    assert "uncorrected" in r.stderr and not kept.corrected and np.array_equal(kept.points, visual.points)
    assert (tmp_path / "kept.png").stat().st_size > 1000
    # correcting twice is refused
    r = run_dlo("correct", "--shape", tmp_path / "cor", "--tactile", tmp_path / "tac", "--out", tmp_path / "bad")
    assert r.returncode == 2 and "corrected already" in r.stderr
    # a frame of another camera with nothing of the cable near the gripper
    ok("capture", "--world", w, "--camera", "top", "--out", tmp_path / "top")
    r = run_dlo("reconstruct", "--frame", tmp_path / "top.json", "--tactile", tmp_path / "tac.json",
                "--out", tmp_path / "bad")
    assert r.returncode == 2 and "no cable visible" in r.stderr
    assert not (tmp_path / "bad.json").exists()


def test_tracking_experiment_small(tmp_path):
    """One trial of two random moves: every frame scored, the table and the Fig. 4a/b plots written."""
    import json

    r = run_dlo("experiment", "tracking", "--trials", "1", "--frames", "2", "--out", tmp_path)
    assert r.returncode == 0, r.stderr
    doc = json.loads((tmp_path / "tracking.json").read_text())
    assert doc["summary"]["scored"] == 2 and len(doc["frames"]) == 2
    for row in doc["frames"]:  # the calibration drift of this cell is ~15 mm
        assert row["after_mean_mm"] < 6.0 < row["before_mean_mm"]
    assert "mean correction" in (tmp_path / "tracking.md").read_text()
    assert (tmp_path / "fig4_large_correction.png").stat().st_size > 1000


def test_move_carries_the_held_cable(tmp_path):
    """move: the TCP ends at the pose, the cable still in the jaws and moved along; a pose out of
    reach is exit 1 with nothing written."""
    from dlo.model.kinematics import Arm
    from dlo.schema import World
    from dlo.geometry import resample
    from dlo.model.cable import world_centrelines

    r = run_dlo("sim", "new-held", "--out", tmp_path / "h", "--seed", "1")
    assert r.returncode == 0, r.stderr
    r = run_dlo("move", "--world", tmp_path / "h" / "world.json", "--to", "0.85", "-0.55", "0.60",
                "--yaw", "0.3", "--out", tmp_path / "moved")
    assert r.returncode == 0, r.stderr
    before, after = artifacts.load(World, tmp_path / "h" / "world"), artifacts.load(World, tmp_path / "moved")
    ur = after.robot("ur10e")
    tcp = Arm.for_robot(ur).fk(after.robot_q["ur10e"])
    assert np.linalg.norm(tcp[:3, 3] - [0.85, -0.55, 0.60]) < 0.01
    assert after.gripper_opening["ur10e"] > 0.5 * after.cables[0].diameter
    near = lambda w, p: np.linalg.norm(resample(world_centrelines(w)[0], 0.001) - p, axis=1).min()  # noqa: E731
    assert near(after, tcp[:3, 3]) < 0.01  # the cable came along
    r = run_dlo("move", "--world", tmp_path / "h" / "world.json", "--to", "3.0", "0.0", "0.5",
                "--out", tmp_path / "far")
    assert r.returncode == 1 and "out of the ur10e's reach" in r.stderr and not (tmp_path / "far.json").exists()
    assert near(before, tcp[:3, 3]) > 0.03  # and it was elsewhere before
