"""The RGB-only segmenter on real photos: the Ariadne cable sets in ../shared/datasets, through the
command a user runs (`dlo eval segment --dataset`), each asserting the floor it stands at, so a
change that breaks segmentation on real images fails CI. Skipped only where ../shared is absent.

The floors sit a little under the figures measured at the commit that set them (docs/perception.md,
Segmentation); the labels themselves are a pixel or two off the cables (`dlo eval labels`), which
bounds the IoU, not the boundary F-score at 2 px."""

import json
from pathlib import Path

import pytest

from tests.conftest import run_dlo

ARIADNE = Path(__file__).resolve().parents[1].parent / "shared" / "datasets" / "ariadne-cables"

# set: (matched IoU per cable, boundary F at 2 px, foreground IoU) floors
FLOORS = {
    "cable_dataset_simple": (0.55, 0.63, 0.45),
    "cable_dataset_hard": (0.38, 0.52, 0.30),
}


@pytest.mark.parametrize("name", sorted(FLOORS))
def test_ariadne_set_stays_above_its_floor(name, tmp_path):
    folder = ARIADNE / name
    if not folder.is_dir():
        pytest.skip(f"{folder} is absent (the shared datasets are not beside this checkout)")
    out = tmp_path / "scores.json"
    done = run_dlo("eval", "segment", "--dataset", folder, "--out", out)
    assert done.returncode == 0, done.stderr
    summary, = (s["summary"] for s in json.loads(out.read_text())["sets"])
    iou, boundary_f, fg = FLOORS[name]
    assert summary["scenes"] == len(list(folder.glob("[0-9]*.jpg")))
    assert summary["mean_iou"] >= iou, summary
    assert summary["mean_boundary_f"] >= boundary_f, summary
    assert summary["mean_foreground_iou"] >= fg, summary


def test_a_crossing_whose_skeleton_splits_in_two_joined_nodes_keeps_both_cables_whole():
    # simple/00014: where the black cable passes under the blue one the skeleton has two junction
    # clusters a one-pixel branch apart; read as a loop on one of them and deleted, it cut the
    # graph there, and the blue cable came back continued by the black one (IoU 0.46 and 0.21).
    from dlo.geometry import Intrinsics
    from dlo.perception.segmenter import SegmentConfig
    from dlo.perception.evaluate import matched_scores
    from dlo.stages.segment import segment

    from dlo.experiments.segmentation import dataset_scenes

    folder = ARIADNE / "cable_dataset_simple"
    if not folder.is_dir():
        pytest.skip(f"{folder} is absent (the shared datasets are not beside this checkout)")
    path, rgb, truth = next((p, r, t) for p, r, t in dataset_scenes(folder, 15) if p.stem == "00014")
    seg = segment(rgb, None, Intrinsics.centred(rgb.shape[1], rgb.shape[0]), SegmentConfig())
    black, blue = matched_scores(seg.masks, truth)["iou"][:2]
    assert black >= 0.55 and blue >= 0.55, (black, blue)
