"""One point prompt -> one mask and its score, with the configured backend (embedded or SAM2):
what the top-view segmentation (stages/segment.py) and the handover-area reconstruction
(stages/reconstruct.py) share."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dlo.config import field
from dlo.errors import InputError
from dlo.geometry import Intrinsics
from dlo.perception.embedded import EmbeddedConfig
from dlo.perception.sam2_backend import Sam2Config


@dataclass
class SegmentConfig:
    n_prompts: int = field(20, "point prompts N sampled along the top-layer skeleton", "Fig. 3", ge=1)
    t_merge: float = field(0.40, "merge two masks whose IoU exceeds this", "Alg. 1, Fig. 3 (full run 0.30)", le=1)
    t_discard: float = field(0.10, "keep a mask only if its IoU with every kept mask is at most this", "Alg. 1, Fig. 3")
    a_threshold: int = field(
        15000, "top layer: contiguous area (px) that stops the depth threshold search", "Fig. 3 (full run 4000)"
    )
    a_threshold_resolution: tuple[int, int] = field(
        (1280, 960),
        "image size A_threshold is counted in (the rc_visard 65c's); other sizes scale it by their pixel count",
        gt=0)
    min_mask_area: int = field(
        800, "raw masks smaller than this (px, counted like A_threshold) are dropped before Algorithm 1: "
        "fragments of a walk that could not get going (200 px at 640x480 ~ 6 cm of an 11 mm cable; 2000 "
        "dropped the short cables at the edges of Ariadne's photos and kept the same masks in the bins)"
    )
    min_prompt_path: int = field(
        120, "a skeleton path (a cable between junctions or ends) at least this long (px, counted at "
        "a_threshold_resolution) that none of the N prompts fell on gets one at its middle: spaced over "
        "a photo of 9 cables, N = 20 left 20 of 396 cables of Ariadne's simple set without a prompt")
    min_score: float = field(
        0.5, "raw masks scored below this are dropped before Algorithm 1 (embedded with depth: whether each end of "
        "the walk is where the cable ends, times the height agreement, dlo/perception/embedded.py: a walk "
        "open at one end scores under 0.3; sam2: its predicted IoU)", le=1)
    crop_margin: int = field(40, "px around the workspace polygon that segmentation still looks at")
    max_pixels: int = field(40_000_000, "images with more pixels are refused (memory grows with them: 10000 x "
                            "10000 took 6 GB)", ge=1, limit=True)
    max_prompts: int = field(2000, "n_prompts above this is refused (each prompt's mask is an image)", ge=1,
                             limit=True)
    floor_band: float = field(
        0.004, "where the frame knows the bin's floor: a surface less than this above it is floor, never top "
        "layer, m (a cable lying on the floor rises a diameter above it; depth noise about 1 mm)")
    reuse_radius: float = field(
        1.0, "embedded: a prompt within this many px of an earlier walk's centre line reuses that walk (0: never)"
    )
    backend: str = field("embedded", "segmenter: embedded (no weights, CPU) or sam2", choices=("embedded", "sam2"))
    embedded: EmbeddedConfig = field(EmbeddedConfig(), "the embedded segmenter (dlo/perception/embedded.py)")
    sam2: Sam2Config = field(Sam2Config(), "the SAM2 segmenter (dlo/perception/sam2_backend.py)")

    def scaled_px(self, area: int, width: int, height: int) -> int:
        """An area given at ``a_threshold_resolution``, in pixels of a width x height image."""
        ref_w, ref_h = self.a_threshold_resolution
        return max(1, int(round(area * width * height / (ref_w * ref_h))))

    def scaled_length(self, length: float, width: int, height: int) -> float:
        """A length given at ``a_threshold_resolution``, in pixels of a width x height image."""
        ref_w, ref_h = self.a_threshold_resolution
        return length * math.sqrt(width * height / (ref_w * ref_h))

    def a_threshold_px(self, width: int, height: int) -> int:
        return self.scaled_px(self.a_threshold, width, height)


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
