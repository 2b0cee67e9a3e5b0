"""select-grasp: skeleton -> 3D shape -> grasp, measured against the simulator's truth and on
synthetic frames whose geometry is known exactly; bad input refused."""

import cv2
import numpy as np
import pytest

from dlo import artifacts
from dlo.errors import ActionError, InputError
from dlo.geometry import Intrinsics
from dlo.perception.grasp import SelectGraspConfig
from dlo.perception.segmenter import SegmentConfig
from dlo.perception.evaluate import score_grasp
from dlo.perception.skeleton import longest_path, path_length
from dlo.schema import Frame, FrameTruth, Grasp, Segmentation
from dlo.stages.frame_import import looking_down
from dlo.stages.segment import segment_frame
from dlo.stages.select_grasp import select_grasp
from tests.conftest import run_dlo

F = 600.0  # px
CAM_HEIGHT = 1.0  # m above the world's z = 0, looking straight down
D = 0.011


def frame_with(cables, floor_height=0.0, size=(240, 320), workspace_floor=()):
    """A frame looking down at straight cables: each (x0, y0, x1, y1) px and its axis height, m.

    Depth is the cylinder's top surface (pinhole, exact across the cable); returns the frame
    and one mask per cable (the pixels where that cable is the nearest surface)."""
    H, W = size
    K = Intrinsics.centred(W, H, F)
    v, u = np.mgrid[0:H, 0:W].astype(float)
    depth = np.full((H, W), CAM_HEIGHT - floor_height)
    owner = np.full((H, W), -1)
    for k, ((x0, y0, x1, y1), height) in enumerate(cables):
        z_axis = CAM_HEIGHT - height
        a, b = np.array([x0, y0], float), np.array([x1, y1], float)
        t = (b - a) / np.linalg.norm(b - a)
        along = (u - a[0]) * t[0] + (v - a[1]) * t[1]
        across = np.abs(-(u - a[0]) * t[1] + (v - a[1]) * t[0]) * z_axis / F
        on = (along >= 0) & (along <= np.linalg.norm(b - a)) & (across < D / 2)
        d = np.where(on, z_axis - np.sqrt(np.clip((D / 2) ** 2 - across ** 2, 0, None)), np.inf)
        nearer = d < depth
        depth[nearer], owner[nearer] = d[nearer], k
    T = looking_down(CAM_HEIGHT).tolist()
    frame = Frame(camera="test", model="test", intrinsics=K, T_world_camera=T, source="real",
                  workspace_floor=[list(p) for p in workspace_floor],
                  rgb=np.full((H, W, 3), 128, np.uint8), depth=depth.astype(np.float32))
    masks = np.array([owner == k for k in range(len(cables))])
    return frame, masks


def segmentation_of(masks):
    H, W = masks.shape[1:]
    return Segmentation(backend="test", width=W, height=H, masks=masks, scores=np.ones(len(masks)),
                        prompts=np.zeros((0, 2)), top_layer=masks.any(0))


def pixel_to_world(frame, x, y, z_world):
    K = frame.intrinsics
    d = CAM_HEIGHT - z_world
    return np.array([(x - K.cx) * d / K.fx, -(y - K.cy) * d / K.fy, z_world])


@pytest.mark.parametrize("name", ["small", "medium", "paper"])
def test_grasp_lies_on_an_uncovered_cable_of_the_fixture_bins(scenes, name):
    frame = artifacts.load(Frame, scenes / name / "top")
    truth = artifacts.load(FrameTruth, scenes / name / "top.truth")
    seg = segment_frame(frame, SegmentConfig())
    g = select_grasp(seg, frame, SelectGraspConfig())
    r = score_grasp(g, truth)
    assert r["on_cable"] and r["top_layer"], r
    # measured: shape error 1.0-2.1 mm mean, 3.7-6.5 mm max; o_gz 0.3-9 deg
    assert r["shape_error_mean_mm"] < 3.0 and r["shape_error_max_mm"] < 8.0, r
    assert r["yaw_error_deg"] < 12.0, r
    S = g.shape
    steps = np.linalg.norm(np.diff(S, axis=0), axis=1)
    assert np.allclose(steps, steps.mean(), rtol=0.05) and abs(steps.mean() - 0.005) < 0.001
    assert -np.pi / 2 < g.chosen.yaw <= np.pi / 2


def test_longest_path_spans_the_cable_and_drops_spurs():
    m = np.zeros((100, 200), np.uint8)
    cv2.line(m, (10, 50), (190, 50), 1, 7)
    cv2.line(m, (100, 50), (100, 90), 1, 7)  # a shorter branch (a T)
    cv2.line(m, (150, 50), (154, 45), 1, 3)  # a spur from a ragged edge
    p = longest_path(m.astype(bool))
    assert abs(path_length(p) - 180) < 6
    assert {tuple(p[0]), tuple(p[-1])} == {(10.0, 50.0), (190.0, 50.0)} or \
        np.hypot(*(p[0] - (10, 50))) < 4 and np.hypot(*(p[-1] - (190, 50))) < 4


def test_the_shape_is_the_cables_axis_and_the_grasp_its_tangent():
    frame, masks = frame_with([((40, 60, 280, 180), 0.10)])
    g = select_grasp(segmentation_of(masks), frame, SelectGraspConfig())
    assert np.allclose(g.shape[:, 2], 0.10, atol=0.001), "the axis lies one radius below the top"
    a, b = pixel_to_world(frame, 40, 60, 0.10), pixel_to_world(frame, 280, 180, 0.10)
    t = (b - a) / np.linalg.norm(b - a)
    off = np.cross(g.shape - a, t)
    assert np.abs(off).max() < 0.0015, "S lies on the axis"
    true_yaw = np.arctan2(t[1], t[0])
    assert abs((g.chosen.yaw - true_yaw + np.pi / 2) % np.pi - np.pi / 2) < np.radians(2)
    mid = (a + b) / 2
    assert np.linalg.norm(np.array(g.chosen.position) - mid) < 0.01, "R = 0.5: the middle"


def test_r_is_measured_from_the_lower_end():
    frame, masks = frame_with([((40, 120, 280, 120), 0.10)])
    # tilt the cable: its right end 4 cm higher
    x = np.arange(frame.depth.shape[1])
    rise = np.clip((x - 40) / 240, 0, 1) * 0.04
    frame.depth[masks[0]] -= np.broadcast_to(rise, frame.depth.shape)[masks[0]].astype(np.float32)
    g = select_grasp(segmentation_of(masks), frame, SelectGraspConfig(r=0.9))
    S, p = g.shape, np.array(g.chosen.position)
    assert S[0, 2] < S[-1, 2] - 0.03, "S starts at the lower end"
    assert abs(np.linalg.norm(p - S[-1]) - 0.1 * g.length) < 0.01, "R = 0.9: a tenth from the higher end"


def test_a_higher_cable_beside_the_target_blocks_a_finger():
    # the target, and 16 mm beside it (inside the 40 mm jaw's finger footprint) a cable 3 cm higher
    px_per_m = F / (CAM_HEIGHT - 0.10)
    gap = int(round(0.026 * px_per_m))
    frame, masks = frame_with([((40, 100, 280, 100), 0.10), ((40, 100 + gap, 280, 100 + gap), 0.13)])
    seg = segmentation_of(masks[:1])  # only the target was segmented
    with pytest.raises(ActionError, match="higher object under a finger"):
        select_grasp(seg, frame, SelectGraspConfig())
    frame_low, masks_low = frame_with([((40, 100, 280, 100), 0.10), ((40, 100 + gap, 280, 100 + gap), 0.07)])
    g = select_grasp(segmentation_of(masks_low[:1]), frame_low, SelectGraspConfig())
    assert g.chosen.mask == 0, "a lower neighbour leaves room"


def test_a_cable_side_by_side_with_the_target_inside_the_jaws_refuses_the_position():
    # two cables touching along their length (axes 13 mm apart, the second inside the 40 mm jaws):
    # the closing fingers would sweep both in; a second one 30 mm off is outside the gap
    px_per_m = F / (CAM_HEIGHT - 0.10)
    close, far = (int(round(d * px_per_m)) for d in (0.013, 0.030))
    frame, masks = frame_with([((40, 100, 280, 100), 0.10), ((40, 100 + close, 280, 100 + close), 0.10)])
    with pytest.raises(ActionError, match="another cable between the fingers"):
        select_grasp(segmentation_of(masks[:1]), frame, SelectGraspConfig())
    # where the neighbour is shorter than the target, the grasp moves along to where it is not
    frame, masks = frame_with([((40, 100, 280, 100), 0.10), ((40, 100 + close, 175, 100 + close), 0.10)])
    g = select_grasp(segmentation_of(masks[:1]), frame, SelectGraspConfig())
    assert g.chosen.r != 0.5 and g.rejected["another cable between the fingers"] > 0
    x_end = pixel_to_world(frame, 175, 100, 0.10)[0]
    assert g.chosen.position[0] > x_end, "beyond the neighbour's end"
    # out of the jaws; or a layer lower (its top below the target's axis: in Table I's bins such
    # neighbours stayed behind)
    for offset, height in ((far, 0.10), (close, 0.10 - D)):
        frame, masks = frame_with([((40, 100, 280, 100), 0.10), ((40, 100 + offset, 280, 100 + offset), height)])
        g = select_grasp(segmentation_of(masks[:1]), frame, SelectGraspConfig())
        assert g.chosen.r == 0.5 and "another cable between the fingers" not in g.rejected


def test_a_grasp_by_the_wall_gives_way_to_an_alternative():
    # the bin's wall 16 mm from the first cable's axis: the open finger's outside is 32 mm out
    empty, _ = frame_with([])
    corners = [pixel_to_world(empty, x, y, 0.0) for x, y in ((20, 20), (300, 20), (300, 220), (20, 220))]
    frame, masks = frame_with([((60, 30, 260, 30), 0.05), ((60, 160, 260, 160), 0.05)], workspace_floor=corners)
    g = select_grasp(segmentation_of(masks), frame, SelectGraspConfig())
    assert g.chosen.mask == 1 and g.rejected["bin wall"] > 0


def test_the_last_cable_lying_on_the_floor_is_grasped_and_the_bare_floor_is_not():
    # Table I's bin 2 (seed 2) ended with one cable on the floor and "every mask lies on the bin's
    # floor": its axis, a radius above the floor, sat right at the cut-off
    empty, _ = frame_with([])
    corners = [pixel_to_world(empty, x, y, 0.0) for x, y in ((10, 10), (310, 10), (310, 230), (10, 230))]
    frame, masks = frame_with([((60, 120, 260, 120), D / 2)], workspace_floor=corners)
    frame.depth[masks[0]] += np.float32(0.0005)  # the depth a little far: noise, the median filter
    g = select_grasp(segmentation_of(masks), frame, SelectGraspConfig())
    assert g.chosen.mask == 0 and abs(g.chosen.position[2] - D / 2) < 0.002
    floor_walk = np.zeros_like(masks)
    floor_walk[0, 135:230, 100:108] = True  # a "mask" painted on the bare floor
    with pytest.raises(ActionError, match="lies on the bin's floor"):
        select_grasp(segmentation_of(floor_walk[:1]), frame, SelectGraspConfig())


def test_a_cable_that_goes_under_another_gives_way_to_a_free_one():
    # A (160 px, on the floor) ends under B (120 px, lying across A's end): the paper's rule takes
    # the longer A, whose lifting would drag B along; the free B is preferred
    frame, masks = frame_with([((40, 120, 211, 120), D / 2), ((210, 60, 210, 180), 1.5 * D)])
    assert masks[0][:, 207:].sum() == 0, "A's end is hidden under B"
    g = select_grasp(segmentation_of(masks), frame, SelectGraspConfig())
    assert g.chosen.mask == 1 and list(g.covered) == ["0"]
    x, y = (int(v) for v in g.covered["0"].split("(")[1].rstrip(")").split(", "))
    assert 206 <= x <= 214 and y == 120, "where B lies on A"
    paper = select_grasp(segmentation_of(masks), frame, SelectGraspConfig(prefer_free=False))
    assert paper.chosen.mask == 0 and paper.covered == {}
    # B across A's middle: A is seen in two pieces
    frame, masks = frame_with([((40, 120, 280, 120), D / 2), ((160, 60, 160, 180), 1.5 * D)])
    g = select_grasp(segmentation_of(masks), frame, SelectGraspConfig())
    assert g.chosen.mask == 1 and g.covered == {"0": "mask in 2 pieces"}


def test_a_cable_ending_at_the_bin_wall_is_not_under_it():
    # beyond the floor's outline (x > 250 px) the wall, 4 cm higher than the cable, 7 px past its end
    frame, masks = frame_with([((40, 120, 245, 120), D / 2), ((255, 20, 255, 220), 0.05)])
    seg = segmentation_of(masks[:1])
    frame.workspace = [[10.0, 10.0], [250.0, 10.0], [250.0, 230.0], [10.0, 230.0]]
    assert select_grasp(seg, frame, SelectGraspConfig()).covered == {}
    frame.workspace = []
    assert "passes under something" in select_grasp(seg, frame, SelectGraspConfig()).covered["0"]


def test_bad_input_is_refused():
    frame, masks = frame_with([((40, 60, 280, 180), 0.10)])
    with pytest.raises(InputError, match="no masks"):
        select_grasp(segmentation_of(masks[:0]), frame, SelectGraspConfig())
    small = segmentation_of(masks[:, :200, :300])
    with pytest.raises(InputError, match="300x200 but the frame is 320x240"):
        select_grasp(small, frame, SelectGraspConfig())
    frame.depth[cv2.dilate(masks[0].astype(np.uint8), np.ones((25, 25), np.uint8)) > 0] = np.nan
    with pytest.raises(InputError, match="depth is missing under the skeleton"):
        select_grasp(segmentation_of(masks), frame, SelectGraspConfig())


def test_select_grasp_command_writes_a_grasp_an_overlay_and_is_scored(tmp_path, scenes):
    frame = scenes / "small" / "top.json"
    assert run_dlo("segment", "--frame", frame, "--out", tmp_path / "seg").returncode == 0
    for d in ("a", "b"):
        r = run_dlo("select-grasp", "--seg", tmp_path / "seg", "--frame", frame, "--out", tmp_path / d / "grasp",
                    "--overlay", tmp_path / d / "grasp.png")
        assert r.returncode == 0, r.stderr
    assert artifacts.content_hash(tmp_path / "a" / "grasp") == artifacts.content_hash(tmp_path / "b" / "grasp")
    g = artifacts.load(Grasp, tmp_path / "a" / "grasp")
    assert g.alternatives and g.chosen not in g.alternatives
    assert cv2.imread(str(tmp_path / "a" / "grasp.png")).shape[:2] == (480, 640)
    r = run_dlo("eval", "select-grasp", "--grasp", tmp_path / "a" / "grasp", "--truth",
                scenes / "small" / "top.truth", "--out", tmp_path / "eval.json")
    assert r.returncode == 0 and "on the cable: True" in r.stdout, r.stdout + r.stderr
    # a segmentation of another frame is refused, and nothing is written
    r = run_dlo("select-grasp", "--seg", tmp_path / "seg", "--frame", scenes / "paper" / "top.json",
                "--out", tmp_path / "c" / "grasp")
    assert r.returncode == 2 and "another frame" in r.stderr and not (tmp_path / "c").exists()


def test_frame_import_decodes_near_bright_depth_and_refuses_an_empty_one(tmp_path):
    img = np.zeros((40, 60), np.uint8)
    img[10:20, 5:50] = 30  # a cable 30 mm above the reference plane
    img[0, :] = 255  # a frame drawn around the crop: saturated, no data
    cv2.imwrite(str(tmp_path / "d.png"), np.dstack([img] * 3))  # saved grey as colour, like the dataset's
    r = run_dlo("frame", "import", "--depth", tmp_path / "d.png", "--depth-encoding", "near-bright",
                "--camera-height", "1.0", "--fx", "600", "--out", tmp_path / "f")
    assert r.returncode == 0, r.stderr
    f = artifacts.load(Frame, tmp_path / "f")
    assert np.allclose(f.depth[15, 20], 0.970) and np.isnan(f.depth[0]).all() and np.isnan(f.depth[30, 30])
    assert f.intrinsics.fx == 600 and np.allclose(np.asarray(f.T_world_camera)[:3, 3], [0, 0, 1.0])
    cv2.imwrite(str(tmp_path / "empty.png"), np.zeros((40, 60), np.uint8))
    r = run_dlo("frame", "import", "--depth", tmp_path / "empty.png", "--out", tmp_path / "g")
    assert r.returncode == 2 and "no valid pixel" in r.stderr and not (tmp_path / "g.json").exists()
