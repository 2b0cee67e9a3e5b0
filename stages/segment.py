"""segment: the top layer's point prompts -> one mask per prompt -> Algorithm 1 (Sec. III-A)."""

from __future__ import annotations

import dataclasses

import numpy as np

from dlo.errors import InputError
from dlo.geometry import Intrinsics
from dlo.perception import prompts, segmenter
from dlo.perception.merge import sort_merge_discard
from dlo.perception.segmenter import SegmentConfig
from dlo.schema import Frame, Segmentation


def workspace_mask(polygon: list[list[float]], height: int, width: int) -> np.ndarray | None:
    import cv2

    if not polygon:
        return None
    roi = np.zeros((height, width), np.uint8)
    cv2.fillPoly(roi, [np.round(np.asarray(polygon)).astype(np.int32)], 1)
    return roi.astype(bool)


def floor_cutoff(frame: Frame, band: float) -> np.ndarray | None:
    """Per pixel, the depth (m) from which on a surface lies less than ``band`` above the bin's
    floor, where the frame knows the floor (a frame from the cell); None where it does not.
    The floor is the plane of ``workspace_floor``: on a pixel's ray (x, y, 1) a point at depth d
    has the height z0 + d s above the floor, s the ray's world-z slope."""
    floor_z = frame.floor_z()
    if floor_z is None or frame.depth.size == 0:
        return None
    K = frame.intrinsics
    H, W = frame.depth.shape
    T = np.asarray(frame.T_world_camera, float)
    # the slope is a row term plus a column term: broadcast, not an image-sized grid per term
    across = (T[2, 0] * (np.arange(W) - K.cx) / K.fx).astype(np.float32)
    down = (T[2, 1] * (np.arange(H) - K.cy) / K.fy + T[2, 2]).astype(np.float32)
    slope = down[:, None] + across[None, :]
    with np.errstate(divide="ignore"):
        # a ray that does not descend never meets the floor: no cut-off on it
        cutoff = np.float32(floor_z + band - T[2, 3]) / slope
    cutoff[slope >= 0] = np.inf
    return cutoff


def segment_frame(frame: Frame, config: SegmentConfig) -> Segmentation:
    """``segment`` on a frame artifact: its workspace and, where it knows it, its floor."""
    return segment(frame.rgb, frame.depth, frame.intrinsics, config, frame.workspace,
                   floor=floor_cutoff(frame, config.floor_band))


def segment(rgb: np.ndarray, depth: np.ndarray | None, intrinsics: Intrinsics, config: SegmentConfig,
            workspace: list[list[float]] | None = None, foreground: np.ndarray | None = None,
            floor: np.ndarray | None = None) -> Segmentation:
    """Masks of the cables of one image. ``foreground`` (RGB-only) replaces the automatic one;
    ``floor`` (``floor_cutoff``) keeps the top layer off the bin's floor."""

    segmenter.check_image(rgb, depth)
    H, W = rgb.shape[:2]
    if H * W > config.max_pixels:
        raise InputError(f"the image is {W}x{H}, more than max_pixels {config.max_pixels} (raise it with "
                         "--set max_pixels=N)")
    if config.n_prompts > config.max_prompts:
        raise InputError(f"n_prompts {config.n_prompts} is more than max_prompts {config.max_prompts} (raise it "
                         "with --set max_prompts=N)")
    sam = segmenter.load_sam2(config)  # first: a missing checkpoint fails before any work
    a_px = config.a_threshold_px(W, H)
    # Work on the workspace's bounding box (plus a margin for cables that rise out of it): the
    # bin is a third of the top camera's image, so everything image-sized costs a third.
    (x0, y0, x1, y1) = _crop_box(workspace, W, H, config.crop_margin)
    full_hw = (H, W)
    rgb = rgb[y0:y1, x0:x1]
    intrinsics = dataclasses.replace(intrinsics, width=x1 - x0, height=y1 - y0,
                                     cx=intrinsics.cx - x0, cy=intrinsics.cy - y0)
    depth = depth[y0:y1, x0:x1] if depth is not None else None
    floor = floor[y0:y1, x0:x1] if floor is not None else None
    if foreground is not None:
        foreground = np.asarray(foreground)[y0:y1, x0:x1]
    H, W = rgb.shape[:2]
    roi = workspace_mask([[x - x0, y - y0] for x, y in workspace or []], H, W)
    if depth is not None:
        top, threshold = prompts.top_layer_from_depth(depth, a_px, roi, floor)
        fg = np.isfinite(depth)
    else:
        fg = prompts.foreground_auto(rgb) if foreground is None else np.asarray(foreground, bool)
        if fg.shape != (H, W):
            raise InputError(f"foreground mask is {fg.shape[1]}x{fg.shape[0]}, the image {W}x{H}")
        if not fg.any():
            raise InputError("the foreground mask is empty")
        top, threshold = (fg & roi if roi is not None else fg), None
    min_path = config.scaled_length(config.min_prompt_path, full_hw[1], full_hw[0])
    if depth is None and sam is None and config.embedded.graph:
        from dlo.perception import cablegraph

        graph = cablegraph.trace(rgb, top, config.embedded.cable_graph)
        paths = [c.points for c in graph.cables]
        layer = prompts.prompts_on_paths(graph.foreground, paths, config.n_prompts, min_path)
        masks, scores = cablegraph.masks_for_prompts(graph, layer.prompts)
    else:
        layer = prompts.prompts_from_mask(top, config.n_prompts, threshold, min_path)
        masks, scores = segmenter.masks_for_prompts(rgb, depth, intrinsics, fg, layer.prompts, config, sam)
    small = config.scaled_px(config.min_mask_area, full_hw[1], full_hw[0])
    result = _merge(masks, scores, layer, threshold, a_px, small, config, W, H)
    return _uncrop(result, (x0, y0), full_hw)


def _crop_box(workspace, W: int, H: int, margin: int) -> tuple[int, int, int, int]:
    if not workspace:
        return 0, 0, W, H
    pts = np.asarray(workspace, dtype=float)
    x0, y0 = np.floor(pts.min(0)).astype(int) - margin
    x1, y1 = np.ceil(pts.max(0)).astype(int) + margin + 1
    return max(0, x0), max(0, y0), min(W, x1), min(H, y1)


def _uncrop(seg: Segmentation, offset: tuple[int, int], full_hw: tuple[int, int]) -> Segmentation:
    x0, y0 = offset
    H, W = full_hw
    h, w = seg.top_layer.shape

    def pad(a):
        out = np.zeros((*a.shape[:-2], H, W), bool)
        out[..., y0:y0 + h, x0:x0 + w] = a
        return out

    return dataclasses.replace(seg, width=W, height=H, masks=pad(seg.masks), top_layer=pad(seg.top_layer),
                               prompts=seg.prompts + [x0, y0])


def _merge(masks, scores, layer, threshold, a_px, small: int, config: SegmentConfig, W: int, H: int) -> Segmentation:

    # Fragments (a walk that could not get going) and masks scored below min_score carry no
    # instance and do not enter Algorithm 1; merged_from still names the prompts.
    big = [k for k, m in enumerate(masks) if m.sum() >= small and scores[k] >= config.min_score]
    merged = sort_merge_discard(
        np.array([masks[k] for k in big]).reshape(len(big), H, W), np.array([scores[k] for k in big]),
        config.t_merge, config.t_discard,
    )
    return Segmentation(
        backend=config.backend, width=W, height=H, top_threshold=threshold, a_threshold_px=a_px,
        merged_from=[[big[i] for i in members] for members in merged.members], masks=merged.masks,
        scores=merged.scores, prompts=layer.prompts, raw_scores=np.array(scores), top_layer=layer.mask,
    )
