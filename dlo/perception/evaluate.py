"""Scoring segmentations against ground truth (simulator truth or per-cable dataset masks)."""

from __future__ import annotations

import numpy as np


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
