"""A cable's 3D shape S from its mask and the depth image (paper, Sec. III-A, end).

mask -> skeleton -> its longest continuous path (``skeleton.longest_path``) -> ragged ends
pruned by min(prune, n/4) pixels (the authors' rule) -> each pixel lifted to 3D with its depth
and the camera model -> points whose depth disagrees with their neighbours rejected -> the
cable's axis (the measured surface is the cable's top: the axis lies one radius further along
the viewing ray) -> resampled at uniform arc length.

Depth holes under the skeleton (dropouts at edges, specular spots) are filled with the median of
the valid depths of the *mask's own* pixels in a ``median`` x ``median`` window (the authors
used a size-15 median filter; restricting it to the mask keeps the floor and the neighbours,
which fill most of such a window around a 7 px wide cable, out of the cable's height).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from dlo.geometry import Intrinsics, apply, arc_length, resample, smooth


@dataclass
class Shape:
    points: np.ndarray  # N x 3, world frame, uniform spacing, ordered like ``pixels``
    pixels: np.ndarray  # M x 2 (x y): the pruned skeleton path the shape was lifted from
    length: float  # m, arc length of ``points``
    rejected: int  # skeleton pixels dropped for missing or inconsistent depth


def skeleton_pixels(mask: np.ndarray, prune: int, spur: float) -> np.ndarray:
    """The pruned longest skeleton path of a mask in image pixels (M x 2, x y); the skeleton is
    computed on the mask's bounding box only."""
    from dlo.perception.skeleton import longest_path

    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return np.zeros((0, 2))
    x0, y0 = max(xs.min() - 2, 0), max(ys.min() - 2, 0)
    crop = mask[y0:ys.max() + 3, x0:xs.max() + 3]
    path = longest_path(crop, spur=spur)
    if len(path) == 0:
        return path
    cut = min(prune, len(path) // 4)
    path = path[cut:len(path) - cut] if cut else path
    return path + (x0, y0)


def mask_depth_at(depth: np.ndarray, mask: np.ndarray, pixels: np.ndarray, size: int) -> np.ndarray:
    """Depth at each pixel: measured where valid, else the median of the mask's valid depths in
    a size x size window (NaN where there are none)."""
    xs, ys = pixels[:, 0].astype(int), pixels[:, 1].astype(int)
    z = depth[ys, xs].astype(float)
    holes = np.flatnonzero(~np.isfinite(z))
    if len(holes):
        h = size // 2
        valid = np.where(mask & np.isfinite(depth), depth, np.nan)
        padded = np.pad(valid, h, constant_values=np.nan)
        windows = np.lib.stride_tricks.sliding_window_view(padded, (size, size))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN windows stay NaN
            z[holes] = np.nanmedian(windows[ys[holes], xs[holes]].reshape(len(holes), -1), axis=1)
    return z


def consistent(z: np.ndarray, tolerance: float, half_window: int = 7) -> np.ndarray:
    """True where a depth agrees with the median of its neighbours along the path: a cable's
    top does not jump by ``tolerance`` between neighbouring skeleton pixels, a stray pixel of the
    floor or of a cable on top does."""
    n = len(z)
    ok = np.isfinite(z)
    if n == 0:
        return ok
    padded = np.pad(np.where(ok, z, np.nan), half_window, constant_values=np.nan)
    windows = np.lib.stride_tricks.sliding_window_view(padded, 2 * half_window + 1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        med = np.nanmedian(windows, axis=1)
    return ok & (np.abs(z - med) <= tolerance)


def lift(pixels: np.ndarray, z: np.ndarray, intrinsics: Intrinsics, T_world_camera: np.ndarray,
         radius: float) -> np.ndarray:
    """Pixels with depth along the optical axis -> the cable's axis in the world (one radius
    beyond the seen surface along each viewing ray)."""
    K = intrinsics
    xn = (pixels[:, 0] - K.cx) / K.fx
    yn = (pixels[:, 1] - K.cy) / K.fy
    rays = np.column_stack([xn, yn, np.ones_like(xn)])
    surface = rays * z[:, None]
    axis = surface + radius * rays / np.linalg.norm(rays, axis=1, keepdims=True)
    return apply(np.asarray(T_world_camera, float), axis)


def _pixel_pitch(points: np.ndarray) -> float:
    """Median distance between consecutive lifted skeleton pixels, m."""
    return float(np.median(np.linalg.norm(np.diff(points, axis=0), axis=1))) if len(points) > 1 else 0.0


def shape_from_mask(mask: np.ndarray, depth: np.ndarray, intrinsics: Intrinsics, T_world_camera,
                    *, diameter: float, prune: int, median: int, spacing: float,
                    spur: float = 10.0) -> Shape | None:
    """The cable's shape S, or None where the mask has no skeleton or no depth under it."""
    pixels = skeleton_pixels(mask, prune, spur)
    if len(pixels) < 2:
        return None
    z = mask_depth_at(depth, mask, pixels, median)
    keep = consistent(z, 0.5 * diameter)
    if keep.sum() < 2:
        return None
    world = lift(pixels[keep], z[keep], intrinsics, T_world_camera, diameter / 2)
    # Pixel by pixel the lifted path zigzags (whole-pixel steps, depth noise): averaged over a
    # cable's width it is the smooth axis, and a uniform resampling of it has uniform chords.
    # Across a rejected stretch the resampling interpolates straight, as the cable most likely runs.
    world = smooth(world, max(1, int(round(diameter / max(_pixel_pitch(world), 1e-6)))))
    if arc_length(world)[-1] <= spacing:
        return None
    points = resample(world, spacing)
    return Shape(points, pixels, float(arc_length(points)[-1]), int((~keep).sum()))

