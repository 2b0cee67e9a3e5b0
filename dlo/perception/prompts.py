"""Point prompts from the top layer of a bin (paper, Sec. III-A and Fig. 3).

With depth: a threshold search from the nearest surface down — the threshold grows until a
contiguous region of pixels nearer than it reaches ``A_threshold`` pixels — gives the binary top
layer, whose skeleton paths carry N equidistant prompts. The largest contiguous area only grows
as the threshold grows, so the search is a bisection (about 14 connected-component passes).
Beyond the paper, a path at least ``min_prompt_path`` long that none of the N fell on gets one
more at its middle: spread over a photo of nine cables, twenty prompts can miss a short one.

Without depth (a photo, a dataset): the top layer is a foreground mask, given (``mask:PATH``) or
found automatically (``auto``): on a plain (possibly shaded) background, the colour distance
(CIELAB) of every pixel to its local background colour, darkening discounted (shadows), thresholded
by Otsu's method, without the blobs too thick to be cables (``foreground_auto``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dlo.errors import InputError
from dlo.perception.skeleton import ridge_width, sample_equidistant, skeleton_paths, skeletonize

FAR = 1e3  # stands in for missing depth: never part of a top layer


@dataclass
class TopLayer:
    mask: np.ndarray  # H x W bool
    threshold: float | None  # depth threshold, m (None without depth)
    paths: list[np.ndarray]  # skeleton paths, x y pixels
    prompts: np.ndarray  # N x 2, x y pixels


def clean_depth(depth: np.ndarray, ksize: int = 5) -> np.ndarray:
    """NaN -> FAR, then a ksize x ksize median against speckle (float32 in, float32 out)."""
    import cv2

    d = np.where(np.isfinite(depth), depth, FAR).astype(np.float32)
    return cv2.medianBlur(d, ksize)


def _largest_area(binary: np.ndarray) -> int:
    import cv2

    n, _, stats, _ = cv2.connectedComponentsWithStats(binary.view(np.uint8), connectivity=8)
    return int(stats[1:, cv2.CC_STAT_AREA].max()) if n > 1 else 0


def top_layer_from_depth(depth: np.ndarray, a_threshold: int, roi: np.ndarray | None = None,
                         floor: np.ndarray | None = None, tolerance: float = 0.0005) -> tuple[np.ndarray, float]:
    """The top layer and its depth threshold. ``floor`` (per pixel, the depth from which on a
    surface is the bin's floor) stops the search at the floor: in a nearly empty bin the last
    cables cover less than ``A_threshold`` and, without it, the top layer took the floor around
    them, its skeleton and prompts mostly on the floor. There the top layer is all that stands
    above the floor."""
    d = clean_depth(depth)
    valid = d < FAR / 2
    if roi is not None:
        valid &= roi
    if not valid.any():
        raise InputError("depth has no valid pixel inside the region of interest")
    if floor is not None:
        valid &= d < floor
        if not valid.any():
            raise InputError("nothing stands above the bin's floor: the bin is empty")
    values = d[valid]
    lo, hi = float(np.percentile(values, 0.05)), float(values.max())
    # invalid pixels at +inf: each pass of the search is one comparison
    d = np.where(valid, d, np.inf).astype(np.float32)
    if _largest_area(d <= hi) < a_threshold:
        if floor is not None:
            return valid, hi
        raise InputError(f"no contiguous region of {a_threshold} px in the depth image (A_threshold too large?)")
    while hi - lo > tolerance:
        mid = (lo + hi) / 2
        if _largest_area(d <= mid) >= a_threshold:
            hi = mid
        else:
            lo = mid
    return d <= hi, hi


def foreground_auto(rgb: np.ndarray, max_width: int = 21, min_contrast: float = 12.0,
                    darker_weight: float = 0.3, edge_window: int = 7, thick_widths: float = 2.5,
                    rim_fraction: float = 0.35, edge_reach: int = 3, noise_percentile: float = 99.7) -> np.ndarray:
    """Cable pixels of an RGB image on a plain background (see the module docstring).

    The background is plain but may be shaded or made of a few panels, so its colour is taken
    locally. A first estimate is a median over a window much wider than a cable; where cables
    cross or lie close, they fill most of such a window and the median takes their colour, which
    left holes in the foreground at crossings. So the pixels found on that first estimate are
    left out and the background is estimated again from the rest alone (a normalised
    convolution: the mean of the background pixels around each pixel). Pixels far from their
    local background (CIELAB distance above Otsu's threshold, and at least ``min_contrast``) are
    cable; a shadow darkens the background without changing its hue, so lightness below the
    background's counts ``darker_weight`` of itself. A cable's edge is where its contrast falls to
    half of the contrast just inside it (the maximum within ``edge_window`` pixels): the middle of
    the blurred step from cable to background, wherever its height. Measured against the cable's
    brightest part instead (its highlight, across the whole cable), the edge left out the shaded
    flank of a cable lit from one side. A round cable is darkest at its rim (the surface turns
    away from the light), so on a background darker than the cable its outermost pixel ring, partly
    cable, falls below half: pixels *lighter* than their background, up to ``edge_reach`` px out,
    count from ``rim_fraction`` of the contrast inside, where a shadow (darker, same hue) cannot be
    one of them. At half, the foreground of rendered photos of cables on dark cloth missed 13 % of the
    cables' pixels, 60 % of them on that ring; issue 32 measured the same ring on real photos.
    Nothing out there counts unless it stands out of the background's own texture: the
    ``noise_percentile`` of the contrast of pixels far from any cable (wood grain, cloth weave).
    Anything that survives a morphological opening
    with a disk of ``max_width`` pixels (a table edge, a wooden border, a box) is no cable.
    """
    import cv2

    H, W = rgb.shape[:2]
    lab8 = cv2.cvtColor(rgb, cv2.COLOR_RGB2LAB)
    sw, sh = max(1, W // 4), max(1, H // 4)
    small = cv2.resize(lab8, (sw, sh), interpolation=cv2.INTER_AREA)
    first = cv2.medianBlur(small, 11)
    dist_small = _colour_distance(small, first, darker_weight)
    level_small = max(_otsu_level(dist_small), min_contrast)
    # the background alone: pixels near the first foreground left out, the gaps filled from around
    keep = (cv2.dilate((dist_small > 0.5 * level_small).astype(np.uint8), np.ones((3, 3), np.uint8)) == 0)
    keep = keep.astype(np.float32)
    sigma = 4.0
    weight = cv2.GaussianBlur(keep, (0, 0), sigma)
    summed = cv2.GaussianBlur(small.astype(np.float32) * keep[..., None], (0, 0), sigma)
    with np.errstate(invalid="ignore", divide="ignore"):
        again = summed / weight[..., None]
    sparse = weight < 0.05
    again[sparse] = first[sparse]
    background = cv2.resize(again, (W, H), interpolation=cv2.INTER_LINEAR)
    dist = cv2.GaussianBlur(_colour_distance(lab8, background, darker_weight), (3, 3), 0)
    peak = float(dist.max())
    if peak < min_contrast:
        raise InputError("no foreground found in the image (is the background plain?)")
    level = max(_otsu_level(dist), min_contrast)
    core = dist > level
    # the edge at half the step it ends: the contrast just inside it is the local maximum
    inside = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (edge_window, edge_window))
    local = cv2.dilate(dist, inside)
    far = cv2.dilate(core.astype(np.uint8), np.ones((15, 15), np.uint8)) == 0
    texture = float(np.percentile(dist[far], noise_percentile)) if far.any() else 0.0
    lighter = lab8[..., 0] > background[..., 0]
    fraction = np.where(lighter, np.float32(rim_fraction), np.float32(0.5))
    near = cv2.dilate(core.astype(np.uint8), np.ones((2 * edge_reach + 1,) * 2, np.uint8)) > 0
    fg = core | ((dist > fraction * local) & (dist > max(min_contrast, texture)) & near)
    fg = cv2.morphologyEx(fg.astype(np.uint8) * 255, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    # Thick blobs, at half resolution (an opening costs a quarter there). Thick is relative to the
    # cables seen: where two cables cross, the foreground is wider than either, so the disk is
    # ``max_width`` or, for wider cables, ``thick_widths`` cable widths across.
    half = (cv2.resize(fg, (max(1, W // 2), max(1, H // 2)), interpolation=cv2.INTER_AREA) > 127).astype(np.uint8)
    cable = ridge_width(cv2.distanceTransform(half, cv2.DIST_L2, 3))  # px at half resolution
    side = int(max(max_width / 2, thick_widths * cable)) | 1
    disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (side, side))
    thick = cv2.morphologyEx(half, cv2.MORPH_OPEN, disk)
    thick = cv2.resize(cv2.dilate(thick, np.ones((3, 3), np.uint8)), (W, H), interpolation=cv2.INTER_NEAREST)
    mask = (fg > 0) & (thick == 0)
    mask = remove_small(mask, 40)
    if mask.mean() < 0.002:
        raise InputError("no foreground found in the image (is the background plain?)")
    return mask


def _colour_distance(lab8: np.ndarray, background: np.ndarray, darker_weight: float) -> np.ndarray:
    """CIELAB distance of each pixel to its background, darkening counted ``darker_weight``."""
    import cv2

    diff = cv2.subtract(lab8.astype(np.float32), background.astype(np.float32))
    L, A, B = cv2.split(diff)
    L = np.maximum(L, darker_weight * L)
    return cv2.sqrt(L * L + A * A + B * B)


def _otsu_level(dist: np.ndarray) -> float:
    import cv2

    top = max(float(dist.max()), 1e-6)
    scaled = np.clip(dist * (255.0 / top), 0, 255).astype(np.uint8)
    thr, _ = cv2.threshold(scaled, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    return thr * top / 255.0


def remove_small(mask: np.ndarray, min_area: int) -> np.ndarray:
    import cv2

    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    keep = np.zeros(n, bool)
    keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= min_area
    return keep[labels]


def prompts_on_paths(mask: np.ndarray, paths: list[np.ndarray], n: int, min_path: float = np.inf) -> TopLayer:
    """The top layer ``mask`` with N equidistant prompts on ``paths`` (its skeleton's, or the
    cable graph's centre lines), and one on each path at least ``min_path`` px long that none of
    them fell on."""
    prompts = sample_equidistant(paths, n, min_path)
    if len(prompts) == 0:
        raise InputError("the top layer has no skeleton to place prompts on")
    return TopLayer(mask, None, paths, prompts)


def prompts_from_mask(mask: np.ndarray, n: int, threshold: float | None = None,
                      min_path: float = np.inf) -> TopLayer:
    """N equidistant prompts on the skeleton paths of ``mask``, and one on each path at least
    ``min_path`` px long that none of them fell on."""
    mask = remove_small(mask, 30)
    layer = prompts_on_paths(mask, skeleton_paths(skeletonize(mask)), n, min_path)
    layer.threshold = threshold
    return layer
