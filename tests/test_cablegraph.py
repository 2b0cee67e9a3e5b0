"""The cable graph (dlo/perception/cablegraph.py) on drawn photos: cables of one colour on a dark
cloth, crossing each other and themselves, segmented from the RGB image alone."""

import numpy as np
import pytest

from dlo.geometry import Intrinsics
from dlo.perception.segmenter import SegmentConfig
from dlo.perception import cablegraph, prompts
from dlo.perception.evaluate import hungarian_iou
from dlo.stages.segment import segment

W, H = 640, 480


def _photo(curves, width=11, seed=0):
    """Cables drawn in order (each later one on top), lit from above (brighter along the middle),
    blurred like a lens and with sensor noise; the visible region of each as its truth."""
    import cv2

    rng = np.random.default_rng(seed)
    img = np.full((H, W, 3), (38, 30, 28), np.float32) + rng.normal(0, 3, (H, W, 3)).astype(np.float32)
    visible = []
    for pts in curves:
        body = np.zeros((H, W), np.uint8)
        cv2.polylines(body, [np.round(pts).astype(np.int32)], False, 255, width, cv2.LINE_8)
        inner = cv2.distanceTransform((body > 0).astype(np.uint8), cv2.DIST_L2, 5)
        shade = np.clip(inner / (width / 2), 0, 1) ** 0.5
        colour = np.array((40, 150, 230), np.float32)  # one colour for every cable
        on = body > 0
        img[on] = (0.45 + 0.55 * shade[on, None]) * colour
        for v in visible:
            v &= ~on
        visible.append(on.copy())
    img = cv2.GaussianBlur(img, (3, 3), 0.8)
    return np.clip(img, 0, 255).astype(np.uint8), np.array(visible)


def _line(a, b, n=200):
    t = np.linspace(0, 1, n)[:, None]
    return np.asarray(a, float) * (1 - t) + np.asarray(b, float) * t


def _loop(centre, r, start, end, n=400):
    """A cable that comes in along a straight line, loops once round ``centre`` and leaves: it
    crosses itself once."""
    t = np.linspace(0, 1, n)
    x = start[0] + (end[0] - start[0]) * t + r * np.sin(2 * np.pi * t) * 2.2
    y = centre[1] + r * (1 - np.cos(2 * np.pi * t)) - 0.0 * t
    return np.column_stack([x, y])


def _segment(rgb):
    return segment(rgb, None, Intrinsics.centred(W, H), SegmentConfig())


def test_two_cables_that_cross_come_back_as_two_whole_masks():
    rgb, truth = _photo([_line((40, 60), (600, 420)), _line((40, 420), (600, 60))])
    seg = _segment(rgb)
    ious, mean = hungarian_iou(seg.masks, truth)
    assert len(seg.masks) == 2
    assert ious.min() >= 0.9, ious


def test_cables_crossing_at_a_shallow_angle_are_told_apart():
    # 20 degrees apart: the two share a stretch of skeleton, which the graph merges into one crossing
    rgb, truth = _photo([_line((20, 200), (620, 200)), _line((20, 305), (620, 95))])
    seg = _segment(rgb)
    ious, _ = hungarian_iou(seg.masks, truth)
    assert ious.min() >= 0.85, ious


def test_a_cable_that_loops_over_itself_is_one_mask():
    curve = _loop((320, 240), 70, (60, 170), (580, 170))
    rgb, truth = _photo([curve])
    seg = _segment(rgb)
    ious, _ = hungarian_iou(seg.masks, truth)
    assert ious[0] >= 0.9, ious
    assert len(seg.masks) == 1


def test_three_cables_through_one_point_each_continue_straight():
    rgb, truth = _photo([_line((320, 20), (320, 460)), _line((40, 240), (600, 240)), _line((80, 40), (560, 440))])
    seg = _segment(rgb)
    ious, _ = hungarian_iou(seg.masks, truth)
    assert ious.min() >= 0.85, ious


def test_a_whole_cable_scores_above_a_piece_between_crossings():
    # the vertical cable ends against the horizontal one: one free end, one at a crossing
    rgb, _ = _photo([_line((320, 240), (320, 460)), _line((40, 240), (600, 240))])
    graph = cablegraph.trace(rgb, prompts.foreground_auto(rgb))
    scores = sorted(c.score for c in graph.cables)
    assert scores == [0.75, 1.0]


def test_the_mask_is_as_wide_as_the_cable():
    # the issue this closes: masks a pixel narrower than the cable on each side
    for width in (7, 15):
        rgb, truth = _photo([_line((40, 100), (600, 380))], width=width)
        seg = _segment(rgb)
        assert abs(int(seg.masks[0].sum()) - int(truth[0].sum())) <= 0.08 * truth[0].sum()


def test_the_automatic_foreground_has_no_hole_where_thick_cables_cross():
    rgb, truth = _photo([_line((40, 60), (600, 420)), _line((40, 420), (600, 60))], width=23)
    fg = prompts.foreground_auto(rgb)
    union = truth.any(0)
    assert fg[240, 320]
    assert (fg & union).sum() / (fg | union).sum() >= 0.9


@pytest.mark.parametrize("graph", [True, False])
def test_both_implementations_stay_selectable(graph):
    rgb, truth = _photo([_line((40, 60), (600, 420))])
    cfg = SegmentConfig()
    cfg.embedded.graph = graph
    seg = segment(rgb, None, Intrinsics.centred(W, H), cfg)
    ious, _ = hungarian_iou(seg.masks, truth)
    assert ious[0] >= 0.7


def test_rendered_photos_of_crossing_cables_stay_above_their_floor():
    # Eight photos of the development kind (`dlo sim new-photos`, milder than its defaults: cables
    # 600-1400 px, at most one loop each), automatic foreground. At the commit that set it the
    # mean matched IoU per cable was 0.71 (16 cables); the floor catches a broken pairing or
    # foreground, not a hundredth.
    from dlo.perception.evaluate import matched_scores
    from dlo.sim.photos import PhotoConfig, render_photo

    config = PhotoConfig(length_px=(600.0, 1400.0), loops=(0, 1), ambient=(0.45, 0.65))
    ious = []
    for seed in range(2000, 2008):
        rgb, truth, _ = render_photo(seed, config)
        seg = segment(rgb, None, Intrinsics.centred(rgb.shape[1], rgb.shape[0]), SegmentConfig())
        ious.extend(matched_scores(seg.masks, truth)["iou"].tolist())
    assert np.mean(ious) >= 0.65, np.round(ious, 2)


def test_a_thick_cable_with_two_loops_in_a_row_is_one_mask():
    # Development photo 1039 (`dlo sim new-photos` defaults): a 20 px cable that loops twice, the
    # two self-crossings four widths apart. Merged into one six-branch node they paired wrongly and
    # the cable came back as two masks (IoU 0.53); each node has four branches, so each is a
    # crossing of its own. With a foreground a pixel wider the first node's pairing left the loop
    # between the two nodes open at both ends there (two pieces again, IoU 0.76): a loop coming
    # back to its node unpaired is spliced into the cable that passes it.
    from dlo.perception.evaluate import matched_scores
    from dlo.sim.photos import PhotoConfig, render_photo

    rgb, truth, _ = render_photo(1039, PhotoConfig())
    seg = segment(rgb, None, Intrinsics.centred(rgb.shape[1], rgb.shape[0]), SegmentConfig())
    assert matched_scores(seg.masks, truth)["iou"].min() >= 0.9


def test_a_loop_whose_way_back_lies_on_its_way_in_is_one_mask():
    # Development photo 1029: a 20 px cable loops and comes back along the stretch it went in by,
    # on top of it, so that the skeleton has two three-branch nodes joined by two branches, the
    # shorter no wider than one cable. It came back as a ring and a through-cable (IoU 0.60).
    from dlo.perception.evaluate import matched_scores
    from dlo.sim.photos import PhotoConfig, render_photo

    rgb, truth, _ = render_photo(1029, PhotoConfig())
    seg = segment(rgb, None, Intrinsics.centred(rgb.shape[1], rgb.shape[0]), SegmentConfig())
    assert matched_scores(seg.masks, truth)["iou"].min() >= 0.9


def test_the_shaded_flank_and_the_rim_of_a_cable_on_a_plain_cloth_are_foreground():
    # Lit from one side, a cable's far flank is dim beside its highlight though still lighter than
    # the dark cloth; and every round cable is darkest at its rim, whose outermost pixel ring is
    # partly cable. With the edge at 0.35 of the contrast of the cable's highlight, the automatic
    # foreground of these eight photos (the milder development kind) had a mean IoU of 0.862 with
    # the true one, most of the loss along one side of each cable; at half the step it ends, 0.887,
    # with 52 % of the cables' outermost 1.5 px found; with lighter rim pixels counted from 0.35
    # of it, 0.934 and 77 %.
    import cv2

    from dlo.sim.photos import PhotoConfig, render_photo

    config = PhotoConfig(length_px=(600.0, 1400.0), loops=(0, 1), ambient=(0.45, 0.65))
    ious, rims = [], []
    for seed in range(2000, 2008):
        rgb, truth, _ = render_photo(seed, config)
        t, f = truth.any(0), prompts.foreground_auto(rgb)
        ious.append((t & f).sum() / (t | f).sum())
        rim = t & (cv2.distanceTransform(t.astype(np.uint8), cv2.DIST_L2, 3) <= 1.5)
        rims.append((rim & f).sum() / rim.sum())
    assert np.mean(ious) >= 0.92, np.round(ious, 3)
    assert np.mean(rims) >= 0.72, np.round(rims, 3)


@pytest.mark.parametrize("cable_rgb, shadow_grey", [((200, 40, 40), 130), ((40, 40, 40), 160)])
def test_a_shadow_beside_a_cable_on_a_light_panel_is_no_foreground(cable_rgb, shadow_grey):
    # A shadow is its background darker, right beside the cable that casts it: the lower edge
    # threshold that takes in a cable's rim takes in 71-78 % of these shadows where it applies to
    # darker pixels too; it applies to lighter ones only.
    import cv2

    rgb = np.full((240, 320, 3), 225, np.uint8)
    pts = np.array([[20, 200], [120, 60], [300, 120]], np.int32).reshape(-1, 1, 2)
    shadow = np.zeros((240, 320), np.uint8)
    cv2.polylines(shadow, [pts + 4], False, 255, 10)
    cable = np.zeros((240, 320), np.uint8)
    cv2.polylines(cable, [pts], False, 255, 8)
    rgb[shadow > 0] = shadow_grey
    rgb[cable > 0] = cable_rgb
    rgb = cv2.GaussianBlur(rgb, (0, 0), 0.8)
    fg = prompts.foreground_auto(rgb)
    beside = (shadow > 0) & (cv2.distanceTransform((cable == 0).astype(np.uint8), cv2.DIST_L2, 3) > 1.5)
    assert (fg & (cable > 0)).sum() >= 0.9 * (cable > 0).sum()
    assert (fg & beside).sum() <= 0.05 * beside.sum(), (fg & beside).sum() / beside.sum()


def test_two_cables_leaving_the_image_side_by_side_are_two_cables():
    # Where two cables reach the border touching each other, their foreground joins there and the
    # skeleton ran from one into the other along the border: one U-shaped cable.
    import cv2

    from dlo.perception.evaluate import matched_scores

    H, W = 300, 400
    truth = np.zeros((2, H, W), np.uint8)
    cv2.polylines(truth[0], [np.array([[195, -5], [190, 80], [80, 250]], np.int32).reshape(-1, 1, 2)], False, 1, 12)
    cv2.polylines(truth[1], [np.array([[207, -5], [215, 90], [340, 230]], np.int32).reshape(-1, 1, 2)], False, 1, 12)
    rgb = np.full((H, W, 3), 40, np.uint8)
    rgb[truth.any(0) > 0] = (60, 90, 200)
    rgb = cv2.GaussianBlur(rgb, (0, 0), 0.8)
    graph = cablegraph.trace(rgb, truth.any(0) > 0)
    assert len(graph.cables) == 2
    assert all(c.score == 1.0 for c in graph.cables)  # each from the border to its free end
    seg = segment(rgb, None, Intrinsics.centred(W, H), SegmentConfig())
    assert matched_scores(seg.masks, truth > 0)["iou"].min() >= 0.8


def test_a_loop_touching_the_border_stays_in_its_cable():
    # Milder development photo 2029: a cable's small loop touches the image's bottom border at a
    # glancing angle. Cut there as two cables leaving the image would be, the loop came back as a
    # third mask and the cable's IoU fell from 0.95 to 0.85.
    from dlo.perception.evaluate import matched_scores
    from dlo.sim.photos import PhotoConfig, render_photo

    rgb, truth, _ = render_photo(2029, PhotoConfig(length_px=(600.0, 1400.0), loops=(0, 1), ambient=(0.45, 0.65)))
    seg = segment(rgb, None, Intrinsics.centred(rgb.shape[1], rgb.shape[0]), SegmentConfig())
    assert len(seg.masks) == len(truth) == 2
    assert matched_scores(seg.masks, truth)["iou"].min() >= 0.9
