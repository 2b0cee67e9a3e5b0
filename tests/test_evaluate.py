"""The dataset metrics of `dlo eval segment --dataset` on tiny synthetic masks."""

import numpy as np
import pytest

from dlo.perception.evaluate import (boundary, boundary_f, foreground_iou, hungarian_iou, iou_matrix, match_cables,
                                     matched_scores)


def _band(H=12, W=16, rows=(4, 8), cols=(2, 14)):
    m = np.zeros((H, W), bool)
    m[rows[0]:rows[1], cols[0]:cols[1]] = True
    return m


def test_boundary_is_the_ring_inside_the_mask_and_the_image_edge_is_none():
    m = _band()
    b = boundary(m)
    assert b.shape == m.shape and b.dtype == bool
    inner = np.zeros_like(m)
    inner[5:7, 3:13] = True
    assert np.array_equal(b, m & ~inner)
    full = np.ones((5, 6), bool)
    assert not boundary(full).any()  # a mask over the whole image has nothing to find
    left = np.zeros((5, 6), bool)
    left[:, :2] = True
    assert np.array_equal(np.nonzero(boundary(left))[1], np.full(5, 1))  # only its right side


def test_a_perfect_mask_scores_one_everywhere():
    t = np.stack([_band(), _band(rows=(9, 11), cols=(0, 16))])
    s = matched_scores(t.copy(), t)
    assert s["iou"].shape == s["dice"].shape == s["boundary_f"].shape == s["mask"].shape == (2,)
    assert np.array_equal(s["mask"], [0, 1])
    assert np.allclose(s["iou"], 1) and np.allclose(s["dice"], 1) and np.allclose(s["boundary_f"], 1)
    assert s["foreground_iou"] == 1.0


def test_a_mask_one_pixel_off_has_a_full_boundary_score_and_less_iou():
    t = _band()
    m = np.roll(t, 1, axis=1)  # one px to the right
    s = matched_scores(m[None], t[None])
    assert s["iou"][0] == pytest.approx(44 / 52)  # 11 of 12 columns of 4 rows shared, 13 in the union
    assert s["dice"][0] == pytest.approx(2 * 44 / 96)
    assert s["boundary_f"][0] == 1.0 and boundary_f(m, t, tolerance=2) == 1.0
    assert s["foreground_iou"] == pytest.approx(44 / 52)
    # three px off: the ends and the long sides' last pixels are out of a 2 px tolerance, not of 3
    wide, far = _band(W=20), _band(W=20, cols=(5, 17))
    assert 0 < boundary_f(far, wide) < 1
    assert boundary_f(far, wide, tolerance=3) == 1.0


def test_boundary_f_follows_its_definition_on_a_shrunk_mask():
    t = _band(rows=(2, 10), cols=(2, 14))  # 8 x 12
    m = np.zeros_like(t)
    m[5:7, 5:11] = True  # 3 px inside on every side
    # every boundary pixel of m lies 3 px from t's ring: precision 0; t's ring is 3 px away: recall 0
    assert boundary_f(m, t) == 0.0
    m[4:8, 4:12] = True  # now 2 px inside: each of its boundary pixels 2 px from t's ring
    bm, bt = boundary(m), boundary(t)
    assert bm.sum() == 20 and bt.sum() == 36
    p = 1.0
    r = 24 / 36  # t's 4 corners and the 2 pixels beside each lie sqrt 5 or sqrt 8 px from m's ring
    assert boundary_f(m, t) == pytest.approx(2 * p * r / (p + r))


def test_a_missed_cable_counts_zero_and_an_extra_mask_nothing():
    t = np.stack([_band(), _band(rows=(9, 11), cols=(0, 16))])
    extra = _band(rows=(0, 2), cols=(0, 4))
    s = matched_scores(np.stack([t[0], extra]), t)
    assert np.array_equal(s["mask"], [0, -1])  # the extra mask does not overlap cable 1: no match
    assert list(s["iou"]) == [1.0, 0.0] and list(s["dice"]) == [1.0, 0.0] and list(s["boundary_f"]) == [1.0, 0.0]
    assert s["foreground_iou"] == pytest.approx(t[0].sum() / (t.any(0).sum() + extra.sum()))
    none = matched_scores(np.zeros((0, 12, 16), bool), t)
    assert np.array_equal(none["mask"], [-1, -1]) and not none["iou"].any() and not none["boundary_f"].any()
    assert none["foreground_iou"] == 0.0
    per_cable, mean = hungarian_iou(np.zeros((0, 12, 16), bool), t)
    assert per_cable.shape == (2,) and mean == 0.0


def test_the_matching_maximises_the_iou_sum_not_each_cable_greedily():
    t = np.zeros((2, 4, 10), bool)
    t[0, :, 0:6] = True
    t[1, :, 5:10] = True
    m = np.zeros((2, 4, 10), bool)
    m[0, :, 1:7] = True  # overlaps cable 0 best (5/7), and cable 1 a little
    m[1, :, 0:4] = True  # only cable 0 (4/6): greedy would leave cable 1 without a mask
    iou = iou_matrix(t, m)
    assert iou.shape == (2, 2) and iou[0, 0] == pytest.approx(5 / 7) and iou[1, 0] == pytest.approx(2 / 9)
    match, _ = match_cables(m, t)
    assert np.array_equal(match, [1, 0])
    assert foreground_iou(m, t, (4, 10)) == pytest.approx(7 / 10)


def test_eval_segment_dataset_reports_each_set_and_writes_its_json(tmp_path):
    import json

    import cv2

    from tests.conftest import run_dlo

    for name, value in (("a", 230), ("b", 200)):
        d = tmp_path / name
        d.mkdir()
        img = np.full((200, 260, 3), 30, np.uint8)
        x = np.linspace(20, 240, 50)
        cv2.polylines(img, [np.column_stack([x, 100 + 40 * np.sin(x / 45)]).astype(np.int32)], False, (value,) * 3, 9)
        cv2.imwrite(str(d / "00000.png"), img)
        (d / "00000.png").rename(d / "00000.jpg")  # lossless, named as the dataset names its photos
        cv2.imwrite(str(d / "00000_mask_0.png"), np.where(img[..., 0] == value, 255, 0).astype(np.uint8))
    r = run_dlo("eval", "segment", "--dataset", tmp_path / "a", "--dataset", tmp_path / "b", "--out", tmp_path / "e.json")
    assert r.returncode == 0, r.stderr
    alls = [line for line in r.stdout.splitlines() if line.startswith("all ")]
    assert len(alls) == 2 and "a: 1 scenes, 1 cables" in alls[0] and "boundary F (2 px)" in alls[1], r.stdout
    e = json.loads((tmp_path / "e.json").read_text())
    assert [s["summary"]["set"] for s in e["sets"]] == ["a", "b"]
    for s in e["sets"]:
        sm, [scene] = s["summary"], s["scenes"]
        assert sm["scenes"] == 1 and sm["cables"] == 1 and sm["boundary_tolerance_px"] == 2.0
        assert sm["mean_iou"] > 0.6 and sm["mean_dice"] > sm["mean_iou"] and sm["mean_boundary_f"] > 0.8
        assert scene["scene"] == "00000.jpg" and len(scene["per_cable"]["boundary_f"]) == 1
        assert scene["foreground_iou"] == sm["mean_foreground_iou"]
    cv2.imwrite(str(tmp_path / "b" / "00000_mask_1.png"), np.zeros((10, 10), np.uint8))
    r = run_dlo("eval", "segment", "--dataset", tmp_path / "a", "--dataset", tmp_path / "b", "--out", tmp_path / "f.json")
    assert r.returncode == 2 and "not a mask of 00000.jpg's size" in r.stderr and not (tmp_path / "f.json").exists()
