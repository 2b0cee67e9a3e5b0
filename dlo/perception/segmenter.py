"""One point prompt -> one mask and its score, with the configured backend (embedded or SAM2):
what the top-view segmentation (stages/segment.py) and the handover-area reconstruction
(stages/reconstruct.py) share."""

from __future__ import annotations

import numpy as np

from dlo.errors import InputError
from dlo.geometry import Intrinsics
from dlo.params import SegmentConfig


def check_image(rgb: np.ndarray, depth: np.ndarray | None) -> None:
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise InputError(f"RGB image must be H x W x 3 uint8, got {rgb.shape} {rgb.dtype}")
    if depth is not None:
        if depth.shape != rgb.shape[:2]:
            raise InputError(f"depth is {depth.shape[1]}x{depth.shape[0]} but the RGB image is "
                             f"{rgb.shape[1]}x{rgb.shape[0]}")
        if not np.isfinite(depth).any():
            raise InputError("depth has no valid pixel (all NaN)")


def load_sam2(config: SegmentConfig):
    """The SAM2 model when the config asks for it (None for the embedded backend)."""
    if config.backend not in ("embedded", "sam2"):
        raise InputError(f"unknown segmenter backend {config.backend!r} (embedded or sam2)")
    if config.backend != "sam2":
        return None
    from dlo.perception.sam2_backend import Sam2Segmenter

    return Sam2Segmenter(config.sam2)


def masks_for_prompts(rgb: np.ndarray, depth: np.ndarray | None, intrinsics: Intrinsics, foreground: np.ndarray,
                      prompt_xy: np.ndarray, config: SegmentConfig, sam=None) -> tuple[list[np.ndarray], list[float]]:
    if sam is not None:
        # SAM2 segments the RGB image; depth serves the prompts only (paper, Sec. III-A)
        sam.set_image(rgb)
        raw, raw_sc = sam.predict(prompt_xy)
        return list(raw), [float(x) for x in raw_sc]
    return _embedded_masks(rgb, depth, intrinsics, foreground, prompt_xy, config)


def _embedded_masks(rgb, depth, intrinsics, fg, prompt_xy, config: SegmentConfig):
    from dlo.perception import embedded

    img = embedded.prepare(rgb, depth, intrinsics, fg, config.embedded)
    masks, scores, walked = [], [], []
    for x, y in prompt_xy:
        # A prompt on the centre line of a cable already walked gets that walk's result: the walk
        # from there retraces the same cable, and each walk costs ~5-10 ms.
        same = next((k for k, path in walked if path is not None
                     and np.min(np.hypot(path[:, 0] - x, path[:, 1] - y)) <= config.reuse_radius), None)
        if same is not None:
            masks.append(masks[same])
            scores.append(scores[same])
            walked.append((len(masks) - 1, None))
            continue
        mask, score, wk = embedded.segment_prompt(img, (x, y), config.embedded)
        masks.append(mask)
        scores.append(score)
        walked.append((len(masks) - 1, None if wk is None else wk.points[wk.visible]))
    return masks, scores
