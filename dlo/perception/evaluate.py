"""Scoring segmentations against ground truth (simulator truth or per-cable dataset masks)."""

from __future__ import annotations

import numpy as np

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
    from scipy.optimize import linear_sum_assignment

    if len(truth_masks) == 0:
        return np.zeros(0), 0.0
    iou = np.zeros((len(truth_masks), max(len(masks), 1)))
    for i, t in enumerate(truth_masks):
        for j, m in enumerate(masks):
            union = (t | m).sum()
            iou[i, j] = (t & m).sum() / union if union else 0.0
    rows, cols = linear_sum_assignment(-iou)
    per_cable = np.zeros(len(truth_masks))
    per_cable[rows] = iou[rows, cols]
    return per_cable, float(per_cable.mean())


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
