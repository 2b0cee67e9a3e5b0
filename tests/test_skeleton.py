"""Skeleton paths and equidistant prompts on hand-drawn skeletons."""

import numpy as np

from dlo.perception.skeleton import path_length, sample_equidistant, skeleton_paths, skeletonize


def _steps(path: np.ndarray) -> np.ndarray:
    return np.abs(np.diff(path, axis=0)).max(1)


def test_a_cross_is_cut_at_its_junction_into_four_ordered_arms():
    skel = np.zeros((41, 41), bool)
    skel[20, 5:36] = True
    skel[5:36, 20] = True
    paths = skeleton_paths(skel, min_length=5)
    assert len(paths) == 4
    for p in paths:
        assert np.all(_steps(p) == 1)  # ordered end to end: every step to a neighbouring pixel
        assert 13 <= path_length(p) <= 15
        assert not np.any((p[:, 0] == 20) & (p[:, 1] == 20))  # the junction belongs to no arm


def test_a_thick_arc_is_one_path_through_every_skeleton_pixel():
    import cv2

    mask = np.zeros((120, 160), np.uint8)
    cv2.ellipse(mask, (80, 100), (60, 60), 0, 200, 340, 1, 7)
    skel = skeletonize(mask.astype(bool))
    (path,) = skeleton_paths(skel)
    assert len(path) == skel.sum()
    assert np.all(_steps(path) == 1)
    assert path_length(path) > 0.9 * np.radians(140) * 60


def test_a_closed_loop_is_one_path_through_all_its_pixels():
    import cv2

    mask = np.zeros((60, 60), np.uint8)
    cv2.circle(mask, (30, 30), 20, 1, 5)
    skel = skeletonize(mask.astype(bool))
    (path,) = skeleton_paths(skel)
    assert len(path) == skel.sum()
    assert np.all(_steps(path) == 1)


def test_prompts_are_equidistant_and_never_bridge_two_paths():
    a = np.column_stack([np.arange(0, 101), np.zeros(101)]).astype(float)
    b = np.column_stack([np.zeros(51), 200 + np.arange(0, 51)]).astype(float)
    prompts = sample_equidistant([a, b], 6)
    on_a = prompts[:, 1] == 0
    assert on_a.sum() == 4  # 100 of 150 px: two thirds of the prompts
    np.testing.assert_allclose(prompts[on_a, 0], [12.5, 37.5, 62.5, 87.5])
    np.testing.assert_allclose(prompts[~on_a, 1], [212.5, 237.5])
    assert sample_equidistant([], 5).shape == (0, 2)


def test_a_short_path_that_the_equidistant_prompts_skip_gets_one_at_its_middle():
    long = np.column_stack([np.arange(0, 501), np.zeros(501)]).astype(float)
    short = np.column_stack([np.zeros(61), 100 + np.arange(0, 61)]).astype(float)
    spur = np.column_stack([np.full(21, 300.0), 100 + np.arange(0, 21)]).astype(float)
    assert not (sample_equidistant([long, short, spur], 2)[:, 1] > 0).any()  # 2 over 580 px: both on the long
    prompts = sample_equidistant([long, short, spur], 2, min_path=50)
    assert len(prompts) == 3
    np.testing.assert_allclose(prompts[2], [0, 130])  # the short path's middle; the spur (20 px) gets none
    assert len(sample_equidistant([long, short], 8, min_path=50)) == 8  # one fell on it already


def test_the_thinning_gives_scikit_images_skeleton_pixel_for_pixel():
    import cv2
    import pytest

    reference = pytest.importorskip("skimage.morphology", reason="scikit-image (the dev extra) is absent").skeletonize

    from dlo import artifacts
    from dlo.schema import Frame
    from tests.conftest import SCENES

    rng = np.random.default_rng(3)
    masks = [np.zeros((7, 9), bool), np.ones((7, 9), bool), np.ones((1, 12), bool)]
    for i in range(400):  # noise, opened and dilated: every neighbourhood code in both sub-iterations
        m = rng.random((24, 31)) < rng.uniform(0.2, 0.95)
        if i % 3:
            m = (cv2.dilate if i % 3 == 1 else cv2.erode)(m.astype(np.uint8), np.ones((2, 2), np.uint8)) > 0
        masks.append(m)
    frame = artifacts.load(Frame, SCENES / "paper" / "top")
    near = np.isfinite(frame.depth) & (frame.depth < np.nanpercentile(frame.depth, 30))
    masks += [near, cv2.dilate(near.astype(np.uint8), np.ones((9, 9), np.uint8)) > 0]  # wide blobs, the image edge
    for m in masks:
        assert np.array_equal(skeletonize(m), reference(m))
