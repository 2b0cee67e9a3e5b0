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


def frame_from_images(rgb: np.ndarray | None, depth: np.ndarray | None, fx: float | None,
                      camera_height: float | None, camera: str = "imported") -> Frame:
    """Without calibration: principal point at the image centre, square pixels, the camera
    looking down from ``camera_height`` (1 m when unknown). Without RGB, a uniform grey image:
    the segmenter's colour tests then pass everywhere and the geometry decides alone."""
    if depth is None and rgb is None:
        raise InputError("give a depth image, an RGB image or both")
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
