"""Algorithm 1 of the paper: sort, merge and discard raw segmentation masks (Sec. III-A).

1. Sort the raw masks by confidence score, highest first.
2. For each mask i in that order, merge into it every later mask j whose IoU with (the growing)
   mask i exceeds ``t_merge``.
3. Walk the masks in the same order and keep a mask only if its IoU with every kept mask is at
   most ``t_discard``.

Reading of the printed pseudo-code: its discard loop iterates ``M_raw``, the raw masks, which
would throw the merging away. The text says "each refined mask is evaluated against the
processed set", so the discard loop here iterates the *merged* masks — the evident intent. A
merged mask keeps the score of its highest-scoring member.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class MergeResult:
    masks: np.ndarray  # K x H x W bool, kept masks, highest score first
    scores: np.ndarray  # K
    members: list[list[int]]  # for each kept mask, the indices of the raw masks merged into it
    order: np.ndarray  # the raw masks' indices sorted by score


class _Packed:
    """Masks as packed bits: IoU of two 640 x 480 masks in ~10 us instead of ~300 us."""

    def __init__(self, masks: np.ndarray):
        flat = masks.reshape(len(masks), -1)
        pad = (-flat.shape[1]) % 64
        if pad:
            flat = np.pad(flat, ((0, 0), (0, pad)))
        self.bits = np.packbits(flat, axis=1).view(np.uint64)
        self.area = np.bitwise_count(self.bits).sum(1).astype(np.int64)

    def iou(self, a: np.ndarray, area_a: int, b: int) -> float:
        inter = int(np.bitwise_count(a & self.bits[b]).sum())
        union = area_a + int(self.area[b]) - inter
        return inter / union if union else 0.0


def iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 0.0


def sort_merge_discard(masks: np.ndarray, scores: np.ndarray, t_merge: float, t_discard: float) -> MergeResult:
    masks = np.asarray(masks, dtype=bool)
    scores = np.asarray(scores, dtype=float)
    if len(masks) == 0:
        return MergeResult(np.zeros((0, *masks.shape[1:]), bool), np.zeros(0), [], np.zeros(0, int))
    order = np.argsort(-scores, kind="stable")
    packed = _Packed(masks[order])
    n = len(order)
    merged_bits = packed.bits.copy()
    merged_area = packed.area.copy()
    members = [[int(order[i])] for i in range(n)]
    for i in range(n):
        for j in range(i + 1, n):
            if packed.iou(merged_bits[i], int(merged_area[i]), j) > t_merge:
                merged_bits[i] |= packed.bits[j]
                merged_area[i] = int(np.bitwise_count(merged_bits[i]).sum())
                members[i].append(int(order[j]))
    final = _Packed.__new__(_Packed)
    final.bits, final.area = merged_bits, merged_area
    kept: list[int] = []
    for i in range(n):
        if all(final.iou(merged_bits[i], int(merged_area[i]), k) <= t_discard for k in kept):
            kept.append(i)
    H, W = masks.shape[1:]
    out = np.unpackbits(merged_bits[kept].view(np.uint8), axis=1, count=H * W).astype(bool).reshape(-1, H, W)
    return MergeResult(out, scores[order][kept], [members[i] for i in kept], order)
