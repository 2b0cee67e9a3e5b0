"""frame import: a frame artifact from plain images (a photo, a recorded depth image), so that
every stage runs on recorded data as on the simulated cell."""

from __future__ import annotations

import numpy as np

from dlo.errors import InputError
from dlo.geometry import Intrinsics
from dlo.schema import Frame


def looking_down(height: float) -> np.ndarray:
    """T_world_camera of a camera ``height`` above the world's origin looking straight down
    (image x along world x, image y along world -y)."""
    return np.array([[1.0, 0, 0, 0], [0, -1.0, 0, 0], [0, 0, -1.0, height], [0, 0, 0, 1.0]])


def check_depth(depth: np.ndarray) -> np.ndarray:
    """A depth image from a file as a frame holds it: H x W metres, NaN where there is no data (0
    included, as a camera writes it); infinite or negative distances are refused, not used."""
    depth = np.asarray(depth)
    if depth.ndim != 2 or depth.dtype.kind not in "fiu":
        shape = "x".join(map(str, depth.shape))
        raise InputError(f"depth must be one number per pixel (H x W), got {depth.dtype} {shape}")
    depth = depth.astype(np.float32)
    if np.isinf(depth).any():
        raise InputError(f"depth holds {int(np.isinf(depth).sum())} infinite values (use NaN for no data)")
    if (depth < 0).any():
        raise InputError(f"depth holds {int((depth < 0).sum())} negative distances (a wrong --depth-scale or "
                         "--camera-height?)")
    depth[depth == 0] = np.nan
    return depth


def frame_from_images(rgb: np.ndarray | None, depth: np.ndarray | None, fx: float | None,
                      camera_height: float | None, camera: str = "imported") -> Frame:
    """Without calibration: principal point at the image centre, square pixels, the camera
    looking down from ``camera_height`` (1 m when unknown). Without RGB, a uniform grey image:
    the segmenter's colour tests then pass everywhere and the geometry decides alone."""
    if depth is None and rgb is None:
        raise InputError("give a depth image, an RGB image or both")
    if depth is not None:
        depth = check_depth(depth)
    if depth is not None and rgb is not None and depth.shape != rgb.shape[:2]:
        raise InputError(f"depth is {depth.shape[1]}x{depth.shape[0]} but the RGB image is "
                         f"{rgb.shape[1]}x{rgb.shape[0]}")
    if depth is not None and not np.isfinite(depth).any():
        raise InputError("the depth image has no valid pixel")
    H, W = (depth if depth is not None else rgb).shape[:2]
    return Frame(camera=camera, model="unknown", intrinsics=Intrinsics.centred(W, H, fx),
                 T_world_camera=looking_down(camera_height or 1.0).tolist(), source="real",
                 rgb=rgb if rgb is not None else np.full((H, W, 3), 128, np.uint8),
                 depth=depth.astype(np.float32) if depth is not None else np.full((H, W), np.nan, np.float32))
