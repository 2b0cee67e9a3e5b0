"""segment: the top layer's point prompts -> one mask per prompt -> Algorithm 1 (Sec. III-A)."""

from __future__ import annotations

import numpy as np

from dlo.errors import InputError
from dlo.params import SegmentConfig
from dlo.schema import Segmentation


def workspace_mask(polygon: list[list[float]], height: int, width: int) -> np.ndarray | None:
    import cv2

    if not polygon:
        return None
    roi = np.zeros((height, width), np.uint8)
    cv2.fillPoly(roi, [np.round(np.asarray(polygon)).astype(np.int32)], 1)
    return roi.astype(bool)


def check_image(rgb: np.ndarray, depth: np.ndarray | None) -> None:
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise InputError(f"RGB image must be H x W x 3 uint8, got {rgb.shape} {rgb.dtype}")
    if depth is not None:
        if depth.shape != rgb.shape[:2]:
            raise InputError(f"depth is {depth.shape[1]}x{depth.shape[0]} but the RGB image is "
                             f"{rgb.shape[1]}x{rgb.shape[0]}")
        if not np.isfinite(depth).any():
            raise InputError("depth has no valid pixel (all NaN)")


def segment(rgb: np.ndarray, depth: np.ndarray | None, fx: float, config: SegmentConfig,
            workspace: list[list[float]] | None = None, foreground: np.ndarray | None = None) -> Segmentation:
    """Masks of the cables of one image. ``foreground`` (RGB-only) replaces the automatic one."""
    from dlo.perception import embedded, prompts
    from dlo.perception.merge import sort_merge_discard

    check_image(rgb, depth)
    H, W = rgb.shape[:2]
    if config.backend != "embedded":
        raise InputError(f"unknown segmenter backend {config.backend!r} (this build has: embedded)")
    roi = workspace_mask(workspace or [], H, W)
    a_px = config.a_threshold_px(W, H)
    if depth is not None:
        top, threshold = prompts.top_layer_from_depth(depth, a_px, roi)
        fg = np.isfinite(depth)
    else:
        fg = prompts.foreground_auto(rgb) if foreground is None else np.asarray(foreground, bool)
        if fg.shape != (H, W):
            raise InputError(f"foreground mask is {fg.shape[1]}x{fg.shape[0]}, the image {W}x{H}")
        if not fg.any():
            raise InputError("the foreground mask is empty")
        top, threshold = (fg & roi if roi is not None else fg), None
    layer = prompts.prompts_from_mask(top, config.n_prompts, threshold)
    img = embedded.prepare(rgb, depth, fx, fg, config.embedded)
    masks, scores = [], []
    for x, y in layer.prompts:
        mask, score = embedded.segment_prompt(img, (x, y), config.embedded)
        masks.append(mask)
        scores.append(score)
    # Fragments (a walk that could not get going) carry no instance: drop them, keep the index
    # of every prompt so that merged_from still names prompts.
    small = config.scaled_px(config.min_mask_area, W, H)
    raw_scores = np.array(scores)
    scores = [s if m.sum() >= small else -1.0 for m, s in zip(masks, scores)]
    merged = sort_merge_discard(np.array(masks), np.array(scores), config.t_merge, config.t_discard)
    keep = [k for k, (m, sc) in enumerate(zip(merged.masks, merged.scores)) if m.any() and sc >= 0]
    return Segmentation(
        backend=config.backend, width=W, height=H, top_threshold=threshold, a_threshold_px=a_px,
        merged_from=[merged.members[k] for k in keep], masks=merged.masks[keep], scores=merged.scores[keep],
        prompts=layer.prompts, raw_scores=raw_scores, top_layer=layer.mask,
    )
