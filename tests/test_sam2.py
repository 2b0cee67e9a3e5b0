"""The SAM2 backend with a randomly initialised hiera-tiny built from its config (no download)."""

import cv2
import numpy as np
import pytest

from dlo import artifacts
from dlo.perception.sam2_backend import Sam2Config, prompt_coordinates
from dlo.schema import Frame
from tests.conftest import run_dlo


def test_prompt_coordinates_map_pixels_to_the_model_frame():
    pts = np.array([[0.0, 0.0], [320.0, 240.0], [639.0, 479.0]])
    out = prompt_coordinates(pts, 480, 640, 1024)
    np.testing.assert_allclose(out, [[0, 0], [512, 512], [639 / 640 * 1024, 479 / 480 * 1024]])


@pytest.fixture(scope="module")
def sam():
    pytest.importorskip("sam2", reason="the sam2 extra is not installed (make setup-sam2)")
    from dlo.perception.sam2_backend import Sam2Segmenter

    import torch

    torch.manual_seed(0)
    return Sam2Segmenter(Sam2Config(random_weights=True, device="cpu"))


def test_one_mask_per_prompt_at_the_image_size(sam, scenes):
    frame = artifacts.load(Frame, scenes / "small" / "top")
    sam.set_image(frame.rgb)
    prompts = np.array([[300.0, 200.0], [350.0, 260.0], [200.0, 300.0]])
    masks, scores = sam.predict(prompts)
    assert masks.shape == (3, 480, 640) and masks.dtype == bool
    assert scores.shape == (3,) and np.all(np.isfinite(scores))


def test_prompts_follow_the_image_when_it_is_resized(sam, scenes):
    """The same scene at two sizes, the prompts scaled with it: the model sees the same input, so a
    correct pixel -> model mapping gives the same masks (a wrong one would move them)."""
    rgb = artifacts.load(Frame, scenes / "small" / "top").rgb
    half = cv2.resize(rgb, (320, 240), interpolation=cv2.INTER_AREA)
    prompts = np.array([[300.0, 200.0], [350.0, 260.0]])
    sam.set_image(rgb)
    full_masks, full_scores = sam.predict(prompts)
    sam.set_image(half)
    half_masks, half_scores = sam.predict(prompts / 2)
    for a, b in zip(full_masks, half_masks):
        a_small = cv2.resize(a.astype(np.uint8), (320, 240), interpolation=cv2.INTER_NEAREST).astype(bool)
        union = (a_small | b).sum()
        assert union == 0 or (a_small & b).sum() / union > 0.8
    np.testing.assert_allclose(full_scores, half_scores, atol=0.05)


def test_segment_with_sam2_keeps_scores_in_order(sam, scenes):
    from dlo.perception.segmenter import SegmentConfig
    from dlo.stages import segment as stage

    frame = artifacts.load(Frame, scenes / "small" / "top")
    cfg = SegmentConfig(backend="sam2", sam2=Sam2Config(random_weights=True, device="cpu"))
    result = stage.segment(frame.rgb, frame.depth, frame.intrinsics, cfg, frame.workspace)
    assert len(result.raw_scores) == len(result.prompts) == 20
    assert list(result.scores) == sorted(result.scores, reverse=True)
    assert result.backend == "sam2"


def test_missing_checkpoint_is_bad_input(tmp_path, scenes):
    r = run_dlo("segment", "--frame", scenes / "small" / "top.json", "--backend", "sam2",
                "--checkpoint", tmp_path / "sam2.1_hiera_tiny.pt", "--out", tmp_path / "seg")
    assert r.returncode == 2, r.stderr
    assert "no such SAM2 checkpoint" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "seg.json").exists()
