"""Real data from other groups (../shared/datasets beside the checkout, present in CI) through the
commands a user runs, each asserting the floor a user relies on, so that a change that breaks a
real-data path fails CI. Skipped, with the path, only where the data is absent (a fresh clone).

Floors, not hashes: the figures they guard are in the README and docs/perception.md (grasp selection, wire-harness depth images)."""

import json

import numpy as np
import pytest

from dlo import artifacts
from dlo.schema import ShapeSeries
from tests.conftest import ROOT, run_dlo

DATASETS = ROOT.parent / "shared" / "datasets"


def _present(path):
    if not path.exists():
        pytest.skip(f"{path} is absent (the shared datasets live beside the project, not in it)")
    return path


# -- wire-harness bins: recorded depth without calibration, segment -> select-grasp ------------------

def test_wire_harness_depth_images_give_grasps_on_top(tmp_path):
    """The README's command: a grasp on >= 19 of the 20 images, and on >= 18 the automatic check
    holds (the surface at p_g within one cable diameter of the highest within a jaw length). A score
    that drops the masks of cables whose length nobody gave (6bf9920: 0 of 20) fails here."""
    folder = _present(DATASETS / "wire-harness-bins" / "depth")
    out = tmp_path / "wire-harness"
    r = run_dlo("experiment", "depth-folder", "--folder", folder, "--out", out, "--depth-encoding", "near-bright",
                "--camera-height", "1.0", "--fx", "1650", "--cable-diameter", "0.014")
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / "depth_folder.json").read_text())["summary"]
    assert summary["images"] == 20, summary
    assert summary["grasps"] >= 19, r.stdout
    assert summary["on_top"] >= 18, r.stdout
    assert f"{summary['grasps']}/20 images with a grasp, {summary['on_top']}/20 on top" in r.stdout
    # each grasp the summary counts was written, with its overlay beside it
    assert len(list(out.glob("depth*.grasp.json"))) == len(list(out.glob("depth*.png"))) == summary["grasps"]


# -- ROS bags: CDCPD's tracked rope, PointCloud2 in ROS1 bags -> shape series -------------------------

@pytest.mark.parametrize("name, messages", [("cdcpd_rope10.bag", 7), ("cdcpd_rope11.bag", 3)])
def test_ros_bag_imports_to_a_plausible_tracked_rope(name, messages, tmp_path):
    """What a user of the shapes relies on: one shape per message, in recorded order, in the
    camera's frame, each an ordered polyline along a rope of plausible length and point spacing,
    the same rope from frame to frame."""
    bag = _present(DATASETS / "ros-bags" / name)
    r = run_dlo("bag", "import", "--bag", bag, "--out", tmp_path / "rope")
    assert r.returncode == 0, r.stderr
    s = artifacts.load(ShapeSeries, tmp_path / "rope.json")
    assert s.topic == "/cdcpd/tracker_points"
    assert len(s.stamps_ns) == messages
    assert s.frame_id.endswith("_optical_frame"), s.frame_id  # points as published, in the camera's frame
    gaps = np.diff(s.stamps_ns)
    assert np.all(gaps > 0) and np.all(gaps < 10**9), gaps  # increasing, a tracker's rate (not seconds)
    lengths = []
    for i in range(messages):
        p = s.shape(i)
        assert len(p) >= 8 and np.isfinite(p).all()
        assert np.all((p[:, 2] > 0.3) & (p[:, 2] < 3.0)), p[:, 2]  # in front of the camera, at a table's range
        step = np.linalg.norm(np.diff(p, axis=0), axis=1)
        assert 0.01 < np.median(step) < 0.10 and step.max() < 2 * np.median(step), step
        # ordered along the rope: each point's nearest other point is its predecessor or successor
        d = np.linalg.norm(p[:, None] - p[None], axis=2)
        np.fill_diagonal(d, np.inf)
        assert np.all(np.abs(d.argmin(axis=1) - np.arange(len(p))) == 1)
        lengths.append(step.sum())
    assert 0.2 < min(lengths) and max(lengths) < 1.5, lengths
    assert max(lengths) - min(lengths) < 0.1 * np.mean(lengths), lengths  # the same rope throughout


# -- Ariadne cable sets (RGB only): the lead's tests go here (for now tests/test_ariadne.py) ----------
