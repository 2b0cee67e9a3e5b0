"""Scoring segmentations against ground truth (simulator truth or per-cable dataset masks)."""

from __future__ import annotations

import numpy as np

from dlo.errors import InputError
from dlo.geometry import distance_to_polyline


def score_against_labels(masks: np.ndarray, cable_ids: np.ndarray, top_layer: list[int]) -> list[dict]:
    """Per mask: its dominant cable, purity (share of its pixels on that cable) and IoU with that
    cable's visible region (``cable_ids``: H x W, -1 where no cable)."""
    rows = []
    for k, m in enumerate(masks):
        ids = cable_ids[m]
        on = ids[ids >= 0]
        if m.sum() == 0 or len(on) == 0:
            rows.append({"mask": k, "cable": -1, "purity": 0.0, "iou": 0.0, "top_layer": False, "area": int(m.sum())})
            continue
        dom = int(np.bincount(on).argmax())
        visible = cable_ids == dom
        rows.append({
            "mask": k, "cable": dom, "purity": float((ids == dom).mean()),
            "iou": float((m & visible).sum() / (m | visible).sum()), "top_layer": dom in top_layer,
            "area": int(m.sum()),
        })
    return rows


def summary(rows: list[dict], purity_min: float = 0.9) -> dict:
    if not rows:
        return {"masks": 0, "pure_fraction": 0.0, "mean_iou": 0.0, "top_layer_hit": False}
    return {
        "masks": len(rows),
        "pure_fraction": float(np.mean([r["purity"] >= purity_min for r in rows])),
        "mean_iou": float(np.mean([r["iou"] for r in rows])),
        "top_layer_hit": any(r["top_layer"] for r in rows),
        "top_layer_best_iou": max([r["iou"] for r in rows if r["top_layer"]], default=0.0),
    }


def hungarian_iou(masks: np.ndarray, truth_masks: np.ndarray) -> tuple[np.ndarray, float]:
    """Matched IoU per true cable (0 where unmatched) and their mean, by the Hungarian method."""
    if len(truth_masks) == 0:
        return np.zeros(0), 0.0
    match, iou = match_cables(masks, truth_masks)
    per_cable = np.zeros(len(match))
    hit = match >= 0
    per_cable[hit] = iou[hit, match[hit]]
    return per_cable, float(per_cable.mean())


def iou_matrix(truth_masks: np.ndarray, masks: np.ndarray) -> np.ndarray:
    """IoU of every true cable (rows) with every mask (columns); 0 where both are empty."""
    t = np.asarray(truth_masks, bool).reshape(len(truth_masks), -1)
    m = np.asarray(masks, bool).reshape(len(masks), t.shape[1])
    # pixel counts as float32 products are exact (below 2**24 px), and one product is every pair
    inter = t.astype(np.float32) @ m.T.astype(np.float32)
    union = t.sum(1)[:, None] + m.sum(1)[None, :] - inter.astype(np.int64)
    return np.divide(inter, union, out=np.zeros(inter.shape), where=union > 0)


def match_cables(masks: np.ndarray, truth_masks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each true cable's mask by the Hungarian method on IoU (the pairing with the largest IoU
    sum): per true cable the mask's index, -1 where it has none (fewer masks than cables, or a
    mask it does not overlap); and the IoU matrix (``iou_matrix``)."""
    from scipy.optimize import linear_sum_assignment

    iou = iou_matrix(truth_masks, masks)
    match = np.full(len(truth_masks), -1)
    if iou.size:
        rows, cols = linear_sum_assignment(-iou)
        keep = iou[rows, cols] > 0
        match[rows[keep]] = cols[keep]
    return match, iou


def boundary(mask: np.ndarray) -> np.ndarray:
    """The mask's pixels with a 4-neighbour outside it. Beyond the image counts as inside: an
    image edge cuts a cable and its label alike, and neither has a boundary to find there."""
    import cv2

    m = np.asarray(mask, np.uint8)
    cross = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
    inner = cv2.erode(m, cross, borderType=cv2.BORDER_CONSTANT, borderValue=1)
    return (m > 0) & (inner == 0)


def boundary_f(mask: np.ndarray, truth: np.ndarray, tolerance: float = 2.0) -> float:
    """Boundary F-score of a mask against its true cable, ``tolerance`` px.

    With B_m and B_t the ``boundary`` pixels of mask and truth and d(p, B) the Euclidean distance
    from pixel p to the nearest pixel of B (pixel centres): precision P = share of B_m with
    d(p, B_t) <= tolerance, recall R = share of B_t with d(p, B_m) <= tolerance, F = 2PR / (P + R)
    (0 where P + R = 0; 1 where both boundaries are empty, 0 where one of them is). A boundary
    within the tolerance of the truth's scores 1 however the mask's area differs: it forgives
    labels drawn a pixel or two off their cables, which IoU does not."""
    import cv2

    mask, truth = np.asarray(mask, bool), np.asarray(truth, bool)
    ys, xs = np.nonzero(mask | truth)
    if len(ys):  # every boundary pixel lies in the pair's box: the same score on a crop of it
        H, W = mask.shape
        box = np.s_[max(ys.min() - 1, 0):min(ys.max() + 2, H), max(xs.min() - 1, 0):min(xs.max() + 2, W)]
        mask, truth = mask[box], truth[box]
    bm, bt = boundary(mask), boundary(truth)
    if not bm.any() or not bt.any():
        return float(not bm.any() and not bt.any())

    def near(b, other):  # share of b within the tolerance of other
        d = cv2.distanceTransform((~other).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        return float((d[b] <= tolerance + 1e-4).mean())

    p, r = near(bm, bt), near(bt, bm)
    return 2 * p * r / (p + r) if p + r > 0 else 0.0


def foreground_iou(masks: np.ndarray, truth_masks: np.ndarray, shape: tuple[int, int]) -> float:
    """IoU of the union of the masks with the union of the true cables (``shape``: H x W, for
    when either is empty); 1 where both are empty."""
    m = np.asarray(masks, bool).reshape(-1, *shape).any(0)
    t = np.asarray(truth_masks, bool).reshape(-1, *shape).any(0)
    union = (m | t).sum()
    return float((m & t).sum() / union) if union else 1.0


def matched_scores(masks: np.ndarray, truth_masks: np.ndarray, tolerance: float = 2.0) -> dict:
    """A segmentation against per-cable truth (K x H x W): per true cable, with its mask matched
    by ``match_cables``, the IoU, the DICE (2 |M n T| / (|M| + |T|)) and the ``boundary_f`` at
    ``tolerance`` px, each 0 for a cable without a mask; and the scene's ``foreground_iou``.
    Arrays of length K under ``iou``, ``dice``, ``boundary_f``, ``mask`` (the matched mask's
    index, -1: none); floats under ``foreground_iou``."""
    truth_masks = np.asarray(truth_masks, bool)
    shape = truth_masks.shape[1:]
    masks = np.asarray(masks, bool).reshape(-1, *shape)
    match, iou = match_cables(masks, truth_masks)
    K = len(truth_masks)
    out = {"mask": match, "iou": np.zeros(K), "dice": np.zeros(K), "boundary_f": np.zeros(K),
           "foreground_iou": foreground_iou(masks, truth_masks, shape)}
    for i, j in enumerate(match):
        if j < 0:
            continue
        m, t = masks[j], truth_masks[i]
        out["iou"][i] = iou[i, j]
        out["dice"][i] = 2 * (m & t).sum() / (m.sum() + t.sum())
        out["boundary_f"][i] = boundary_f(m, t, tolerance)
    return out


def label_offset(rgb: np.ndarray, label: np.ndarray, min_contrast: float = 50.0, search: float = 3.0,
                 step: float = 0.25) -> tuple[float, float] | None:
    """How far a cable's label lies from the cable in the image: the shift (dx, dy), px, that
    moves the label onto it; None for a cable too little brighter than its surroundings.

    Only a bright cable can be measured without a segmenter's bias: its pixels are those brighter
    than half its contrast (CIELAB L, median inside the label against a ring around it, at least
    ``min_contrast``) near the label, and its shadow, being darker, never counts. The shift is the
    one on a ``step`` grid within +-``search`` whose (bilinearly) shifted label overlaps those
    pixels best."""
    import cv2

    label = np.asarray(label, bool)
    pad = int(np.ceil(search)) + 14
    ys, xs = np.nonzero(label)
    if len(xs) == 0:
        return None
    y0, y1 = max(ys.min() - pad, 0), min(ys.max() + pad + 1, label.shape[0])
    x0, x1 = max(xs.min() - pad, 0), min(xs.max() + pad + 1, label.shape[1])
    L = cv2.cvtColor(np.ascontiguousarray(rgb[y0:y1, x0:x1]), cv2.COLOR_RGB2LAB)[..., 0].astype(np.float32)
    t = label[y0:y1, x0:x1].astype(np.uint8)
    inner = cv2.erode(t, np.ones((3, 3), np.uint8)) > 0
    ring = (cv2.dilate(t, np.ones((25, 25), np.uint8)) > 0) & ~(cv2.dilate(t, np.ones((11, 11), np.uint8)) > 0)
    if inner.sum() < 50 or ring.sum() < 50:
        return None
    background = float(np.median(L[ring]))
    contrast = float(np.median(L[inner])) - background
    if contrast < min_contrast:
        return None
    near = cv2.dilate(t, np.ones((9, 9), np.uint8)) > 0
    bright = (near & (L > background + 0.5 * contrast)).astype(np.float32)
    tf = t.astype(np.float32)
    best, best_iou = None, -1.0
    for dx in np.arange(-search, search + 1e-9, step):
        for dy in np.arange(-search, search + 1e-9, step):
            moved = cv2.warpAffine(tf, np.float32([[1, 0, dx], [0, 1, dy]]), (x1 - x0, y1 - y0))
            iou = np.minimum(moved, bright).sum() / max(np.maximum(moved, bright).sum(), 1e-9)
            if iou > best_iou:
                best, best_iou = (float(dx), float(dy)), iou
    return best


def moved_label_iou(label: np.ndarray, offset: tuple[float, float]) -> float:
    """IoU of a label with itself moved by ``offset``: what a mask exact to the image scores
    against a label that far off."""
    import cv2

    t = np.asarray(label, np.float32)
    moved = cv2.warpAffine(t, np.float32([[1, 0, offset[0]], [0, 1, offset[1]]]), (t.shape[1], t.shape[0])) > 0.5
    lab = t > 0.5
    return float((moved & lab).sum() / max((moved | lab).sum(), 1))


def score_grasp(grasp, truth, pixels_cable: np.ndarray | None = None) -> dict:
    """A grasp against the simulator's truth: the intended cable (the one under most of the
    chosen skeleton's pixels), p_g's distance to its true axis, whether it is a top-layer cable,
    the shape error of S (distance of each point to the true axis, mean and max) and the o_gz
    error against the true tangent at the nearest axis point (degrees, modulo half a turn)."""
    px = np.round(grasp.skeleton).astype(int)
    H, W = truth.cable_ids.shape
    px = px[(px[:, 0] >= 0) & (px[:, 0] < W) & (px[:, 1] >= 0) & (px[:, 1] < H)]
    ids = truth.cable_ids[px[:, 1], px[:, 0]]
    ids = ids[ids >= 0]
    if len(ids) == 0:
        return {"cable": -1, "on_cable": False, "top_layer": False}
    cable = int(np.bincount(ids).argmax())
    axis = truth.centreline_of(cable)
    radius = truth.cable_radius[cable]
    p = np.asarray(grasp.chosen.position, float)[None]
    d_grasp, k = distance_to_polyline(p, axis)
    d_shape, _ = distance_to_polyline(np.asarray(grasp.shape, float), axis)
    t = axis[min(k[0] + 1, len(axis) - 1)] - axis[k[0]]
    true_yaw = np.arctan2(t[1], t[0])
    err = abs((grasp.chosen.yaw - true_yaw + np.pi / 2) % np.pi - np.pi / 2)
    return {
        "cable": cable, "grasp_distance_mm": float(d_grasp[0] * 1000),
        "on_cable": bool(d_grasp[0] <= radius + 0.003), "top_layer": cable in truth.top_layer,
        "shape_error_mean_mm": float(d_shape.mean() * 1000), "shape_error_max_mm": float(d_shape.max() * 1000),
        "yaw_error_deg": float(np.degrees(err)), "length_m": float(grasp.length),
    }


def centreline_error(points: np.ndarray, truth: np.ndarray, covered_within: float = 0.01) -> dict:
    """A shape's distance to the true centreline: per estimated point, the distance to the true
    polyline (densely sampled); mean, max and 95th percentile in m, and the share of the true
    cable that has an estimated point within ``covered_within`` (what the estimate leaves out)."""
    from scipy.spatial import cKDTree

    from dlo.geometry import resample

    dense = resample(np.asarray(truth, float), 0.0005)
    d, _ = cKDTree(dense).query(np.asarray(points, float))
    back, _ = cKDTree(np.asarray(points, float)).query(dense)
    return {"mean": float(d.mean()), "max": float(d.max()), "p95": float(np.percentile(d, 95)),
            "coverage": float((back <= covered_within).mean())}


def held_cable(truth, points) -> int:
    """The cable a shape lies on: the one whose true centreline is nearest its points on average."""
    cables = sorted(set(int(c) for c in np.unique(truth.centreline_cable)))
    if not cables:
        raise InputError("the truth has no cable")
    return min(cables, key=lambda c: centreline_error(points, truth.centreline_of(c))["mean"])


def score_held_shape(shape, truth) -> dict:
    """A held shape against its frame's truth: the cable it lies on, and the distance of its points
    to that cable's true centreline (mean, p95, max, mm) and the share of the centreline they cover."""
    cable = held_cable(truth, shape.points)
    r = {k: round(v * (1000 if k != "coverage" else 1), 3) for k, v in
         centreline_error(shape.points, truth.centreline_of(cable)).items()}
    return {"cable": cable, "corrected": shape.corrected, "error_mean_mm": r["mean"], "error_p95_mm": r["p95"],
            "error_max_mm": r["max"], "coverage": r["coverage"]}
