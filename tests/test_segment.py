"""segment on the simulator's bins, measured against the truth; bad input refused."""

import cv2
import numpy as np
import pytest

from dlo import artifacts
from dlo.errors import InputError
from dlo.perception.segmenter import SegmentConfig
from dlo.perception.evaluate import score_against_labels, summary
from dlo.schema import Frame, FrameTruth, Segmentation
from dlo.stages.segment import floor_cutoff, segment_frame
from tests.conftest import run_dlo


@pytest.mark.parametrize("name", ["small", "medium", "paper"])
def test_masks_match_the_truth_on_the_fixture_bins(scenes, name):
    frame = artifacts.load(Frame, scenes / name / "top")
    truth = artifacts.load(FrameTruth, scenes / name / "top.truth")
    result = segment_frame(frame, SegmentConfig())
    assert result.masks.shape[1:] == frame.rgb.shape[:2] and len(result.prompts) == 20
    rows = score_against_labels(result.masks, truth.cable_ids, truth.top_layer)
    s = summary(rows)
    # Regression floor at what the embedded segmenter achieves today (issue 3 asks for more).
    assert s["top_layer_hit"] and s["top_layer_best_iou"] >= 0.75, rows
    best = max((r for r in rows if r["top_layer"]), key=lambda r: r["iou"])
    assert best["purity"] >= 0.9, best
    assert s["pure_fraction"] >= 0.9, rows



def test_a_nearly_empty_bins_top_layer_stays_off_the_floor():
    # A bug: with one cable left (1600 px, A_threshold 3750) the threshold search went on into the
    # floor around it: 8 % of the top layer lay on the cable, and the prompts on the floor.
    import dataclasses

    from dlo.stages.capture import CaptureConfig, capture
    from dlo.stages.new_bin import NewBinConfig, new_bin

    cap = capture(new_bin(NewBinConfig(cables=1, seed=41)), "top", CaptureConfig(seed=1))
    on_cable = cap.truth.cable_ids >= 0
    result = segment_frame(cap.frame, SegmentConfig())
    top = result.top_layer
    assert (top & on_cable).sum() / top.sum() >= 0.95
    x, y = np.round(result.prompts).astype(int).T
    assert on_cable[y, x].all()
    assert len(result.masks) == 1

    # nothing but the floor: refused, not prompted
    bare = dataclasses.replace(cap.frame, depth=floor_cutoff(cap.frame, 0.0))
    with pytest.raises(InputError, match="nothing stands above the bin's floor"):
        segment_frame(bare, SegmentConfig())

def test_masks_are_as_wide_as_the_cables(scenes):
    # A bug: the half-width came from each pixel's own depth, which beside a cable is the floor's,
    # and the masks covered 80 % of the cables' width. Along the stretch a mask covers, it must
    # take the cable's full width and little of its neighbours'.
    frame = artifacts.load(Frame, scenes / "paper" / "top")
    truth = artifacts.load(FrameTruth, scenes / "paper" / "top.truth")
    result = segment_frame(frame, SegmentConfig())
    width, purity = [], []
    for m in result.masks:
        ids = truth.cable_ids[m]
        cable = truth.cable_ids == np.bincount(ids[ids >= 0]).argmax()
        near = cv2.dilate(m.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
        width.append((m & cable).sum() / (cable & near).sum())
        purity.append((m & cable).sum() / m.sum())
    # the bug's masks: 0.81 on average (0.78-0.85); now 0.88 (0.86-0.90)
    assert np.mean(width) >= 0.85 and min(width) >= 0.8, width
    assert min(purity) >= 0.93, purity


def test_segment_command_is_reproducible_and_writes_an_overlay(tmp_path, scenes):
    for d in ("a", "b"):
        r = run_dlo("segment", "--frame", scenes / "small" / "top.json", "--out", tmp_path / d / "seg",
                    "--overlay", tmp_path / d / "seg.png")
        assert r.returncode == 0, r.stderr
    assert artifacts.content_hash(tmp_path / "a" / "seg") == artifacts.content_hash(tmp_path / "b" / "seg")
    s = artifacts.load(Segmentation, tmp_path / "a" / "seg")
    assert s.masks.dtype == bool and s.prompts.shape == (20, 2) and len(s.scores) == len(s.masks)
    assert list(s.scores) == sorted(s.scores, reverse=True)
    r = run_dlo("eval", "segment", "--seg", tmp_path / "a" / "seg", "--truth", scenes / "small" / "top.truth",
                "--out", tmp_path / "eval.json")
    assert r.returncode == 0 and "purity" in r.stdout and (tmp_path / "eval.json").exists()


def test_rgb_only_on_a_plain_background(tmp_path):
    img = np.full((240, 320, 3), 235, np.uint8)
    x = np.linspace(20, 300, 60)
    red_line = np.column_stack([x, 60 + 25 * np.sin(x / 60)])
    blue_line = np.column_stack([x, 200 - 0.004 * (x - 160) ** 2 - 60 * np.exp(-((x - 160) / 50) ** 2)])
    cv2.polylines(img, [red_line.astype(np.int32)], False, (200, 40, 30), 7)  # two cables, two colours
    cv2.polylines(img, [blue_line.astype(np.int32)], False, (30, 60, 200), 7)
    cv2.imwrite(str(tmp_path / "cables.png"), img)
    r = run_dlo("segment", "--rgb", tmp_path / "cables.png", "--out", tmp_path / "seg")
    assert r.returncode == 0, r.stderr
    s = artifacts.load(Segmentation, tmp_path / "seg")
    blue = np.all(img == (30, 60, 200), axis=2)
    red = np.all(img == (200, 40, 30), axis=2)
    for cable in (red, blue):
        best = max(((m & cable).sum() / (m | cable).sum() for m in s.masks), default=0)
        assert best > 0.6


def _cable_photo(shift=(0, 0), cable_value=240):
    """A grey background, one cable with its shadow beside it (lit from the upper left), and its
    label drawn ``shift`` px off the cable (numbers in 1/16 px: cv2's sub-pixel shift)."""
    img = np.full((200, 260, 3), 130, np.uint8)
    x = np.linspace(30, 230, 50)
    line = np.column_stack([x, 100 + 40 * np.sin(x / 45)])
    fixed = lambda p: np.round(p * 16).astype(np.int32)  # noqa: E731
    cv2.polylines(img, [fixed(line + 4)], False, (70, 70, 70), 7, cv2.LINE_AA, 4)  # the shadow
    cv2.polylines(img, [fixed(line)], False, (cable_value,) * 3, 8, cv2.LINE_AA, 4)
    label = np.zeros(img.shape[:2], np.uint8)
    cv2.polylines(label, [fixed(line + np.array(shift))], False, 255, 8, cv2.LINE_8, 4)
    return img, label > 0


def test_a_label_off_its_cable_is_measured_and_its_shadow_does_not_pull_it():
    from dlo.perception.evaluate import label_offset, moved_label_iou

    img, on = _cable_photo()
    assert np.allclose(label_offset(img, on), (0, 0), atol=0.25)
    img, off = _cable_photo(shift=(-1, -1))  # drawn a pixel left of and above the cable
    dx, dy = label_offset(img, off)
    assert abs(dx - 1) <= 0.25 and abs(dy - 1) <= 0.25
    assert 0.6 < moved_label_iou(off, (dx, dy)) < 0.85  # what an exact mask scores against it
    img, dark = _cable_photo(cable_value=60)  # a dark cable cannot be told from its shadow
    assert label_offset(img, dark) is None


def test_eval_labels_measures_a_dataset_and_refuses_a_broken_one(tmp_path):
    img, label = _cable_photo(shift=(-1, -1))
    cv2.imwrite(str(tmp_path / "00000.png"), img)  # lossless: the offset is exact
    (tmp_path / "00000.png").rename(tmp_path / "00000.jpg")
    cv2.imwrite(str(tmp_path / "00000_mask_0.png"), label.astype(np.uint8) * 255)
    cv2.imwrite(str(tmp_path / "00000_mask_all.png"), label.astype(np.uint8) * 255)
    r = run_dlo("eval", "labels", "--dataset", tmp_path, "--out", tmp_path / "labels.json")
    assert r.returncode == 0, r.stderr
    assert "1 of 1 cables" in r.stdout and "dx 1.00, dy 1.00" in r.stdout, r.stdout
    cv2.imwrite(str(tmp_path / "00000_mask_1.png"), np.zeros((10, 10), np.uint8))
    _one_line(run_dlo("eval", "labels", "--dataset", tmp_path, "--out", tmp_path / "again.json"), 2,
              "not a mask of 00000.jpg's size")
    assert not (tmp_path / "again.json").exists()


def _one_line(r, code, needle):
    assert r.returncode == code, (r.returncode, r.stderr)
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and needle in lines[0], r.stderr


def test_bad_input_is_refused_and_writes_nothing(tmp_path, scenes):
    rgb = np.zeros((60, 80, 3), np.uint8)
    cv2.imwrite(str(tmp_path / "rgb.png"), rgb)
    np.save(tmp_path / "depth.npy", np.ones((50, 80), np.float32))
    _one_line(run_dlo("segment", "--rgb", tmp_path / "rgb.png", "--depth", tmp_path / "depth.npy",
                      "--out", tmp_path / "s1"), 2, "depth is 80x50 but the RGB image is 80x60")
    np.save(tmp_path / "nan.npy", np.full((60, 80), np.nan, np.float32))
    _one_line(run_dlo("segment", "--rgb", tmp_path / "rgb.png", "--depth", tmp_path / "nan.npy",
                      "--out", tmp_path / "s2"), 2, "all NaN")
    _one_line(run_dlo("segment", "--rgb", tmp_path / "rgb.png", "--out", tmp_path / "s3"), 2, "no foreground")
    (tmp_path / "broken.png").write_bytes(b"not an image")
    _one_line(run_dlo("segment", "--rgb", tmp_path / "broken.png", "--out", tmp_path / "s4"), 2, "cannot read")
    _one_line(run_dlo("segment", "--frame", scenes / "small" / "world.json", "--out", tmp_path / "s5"), 2,
              "expected dlo.frame")
    assert not list(tmp_path.glob("s*.json"))


ARIADNE = __import__("pathlib").Path(__file__).resolve().parents[2] / "shared" / "datasets" / "ariadne-cables"


@pytest.mark.skipif(not ARIADNE.is_dir(), reason="../shared/datasets/ariadne-cables is absent (a fresh clone has none)")
def test_rgb_only_on_real_photos_of_cables():
    from pathlib import Path

    from dlo.experiments.segmentation import segment_on_dataset

    lines = list(segment_on_dataset(Path(ARIADNE / "cable_dataset_simple"), SegmentConfig(), 5, print))
    mean = float(lines[-1].split("mean matched IoU per cable ")[1].split(",")[0])
    assert mean >= 0.55, lines  # floor under today's 0.63 on these 5 scenes (0.575 on all 60); issue 3 asks 0.7


def test_bench_segment_times_both_implementations_on_photos_and_says_when_there_are_none(tmp_path):
    img = np.full((240, 320, 3), 25, np.uint8)
    x = np.linspace(20, 300, 60)
    cv2.polylines(img, [np.column_stack([x, 120 + 60 * np.sin(x / 50)]).astype(np.int32)], False, (230, 200, 60), 9)
    cv2.imwrite(str(tmp_path / "00000.jpg"), img)
    r = run_dlo("bench", "segment", "--no-fixtures", "--repeats", "1", "--folder", tmp_path)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0].startswith("import: ") and "from process start" in lines[0] and lines[1].startswith("photos: 1 of")
    for size in ("896x672", "640x480"):
        (row,) = [line for line in lines if line.startswith(f"{size}  00000.jpg")]
        graph, walk = map(float, row.split()[2:])
        assert 0 < graph < 10 and 0 < walk < 10
    assert "size     image       graph     walk" in lines
    r = run_dlo("bench", "segment", "--no-fixtures", "--folder", tmp_path / "none")
    assert r.returncode == 0 and "the real-image timing is skipped" in r.stdout.splitlines()[1], r.stdout
