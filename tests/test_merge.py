"""Algorithm 1 on hand-drawn masks: every branch of sort, merge and discard."""

import numpy as np

from dlo.perception.merge import iou, sort_merge_discard

H, W = 40, 60


def rect(x0, y0, x1, y1):
    m = np.zeros((H, W), bool)
    m[y0:y1, x0:x1] = True
    return m


def test_overlapping_masks_merge_into_the_best_scored():
    a, b = rect(0, 0, 20, 10), rect(5, 0, 25, 10)  # IoU 15/25 = 0.6 > 0.4
    r = sort_merge_discard(np.stack([a, b]), np.array([0.5, 0.9]), t_merge=0.4, t_discard=0.1)
    assert len(r.masks) == 1
    np.testing.assert_array_equal(r.masks[0], a | b)
    assert r.scores[0] == 0.9 and r.members[0] == [1, 0]


def test_disjoint_masks_are_all_kept_in_score_order():
    a, b, c = rect(0, 0, 10, 10), rect(20, 0, 30, 10), rect(40, 0, 50, 10)
    r = sort_merge_discard(np.stack([a, b, c]), np.array([0.2, 0.7, 0.5]), 0.4, 0.1)
    assert [m[0] for m in r.members] == [1, 2, 0]
    np.testing.assert_array_equal(r.scores, [0.7, 0.5, 0.2])


def test_partial_overlap_between_thresholds_is_discarded():
    a, b = rect(0, 0, 20, 10), rect(15, 0, 35, 10)  # IoU 5/35 = 0.14: not merged, not kept
    assert 0.1 < iou(a, b) <= 0.4
    r = sort_merge_discard(np.stack([a, b]), np.array([0.9, 0.8]), 0.4, 0.1)
    assert len(r.masks) == 1 and r.members == [[0]]
    np.testing.assert_array_equal(r.masks[0], a)


def test_small_overlap_at_most_t_discard_is_kept():
    a, b = rect(0, 0, 20, 10), rect(18, 0, 38, 10)  # IoU 2/38 = 0.053 <= 0.1
    r = sort_merge_discard(np.stack([a, b]), np.array([0.9, 0.8]), 0.4, 0.1)
    assert len(r.masks) == 2


def test_merging_grows_the_mask_and_chains():
    # b overlaps a enough; c overlaps only the merged a|b enough.
    a, b, c = rect(0, 0, 20, 10), rect(8, 0, 28, 10), rect(10, 0, 36, 10)
    assert iou(a, c) <= 0.4 < iou(a | b, c)
    r = sort_merge_discard(np.stack([a, b, c]), np.array([0.9, 0.8, 0.7]), 0.4, 0.1)
    assert len(r.masks) == 1 and sorted(r.members[0]) == [0, 1, 2]
    np.testing.assert_array_equal(r.masks[0], a | b | c)


def test_discard_uses_the_merged_masks_not_the_raw_ones():
    # Raw b is disjoint from raw a, but a merged with c overlaps b (IoU 0.25): b must go.
    # Iterating the raw masks instead would keep a and b.
    a, c = rect(0, 0, 20, 10), rect(2, 0, 40, 10)
    b = rect(30, 0, 40, 10)
    assert iou(a, b) == 0 and 0.1 < iou(a | c, b) <= 0.4
    r = sort_merge_discard(np.stack([a, b, c]), np.array([0.9, 0.5, 0.8]), 0.4, 0.1)
    assert len(r.masks) == 1
    np.testing.assert_array_equal(r.masks[0], a | c)


def test_no_masks():
    r = sort_merge_discard(np.zeros((0, H, W), bool), np.zeros(0), 0.4, 0.1)
    assert r.masks.shape == (0, H, W) and r.members == []
