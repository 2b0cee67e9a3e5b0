"""frame import: a frame artifact from plain images (a photo, a recorded depth image), so that
every stage runs on recorded data as on the simulated cell."""

from __future__ import annotations

import dataclasses

import numpy as np

from dlo.calibration import bin_floor, bin_floor_polygon
from dlo.errors import InputError
from dlo.geometry import Intrinsics
from dlo.schema import Frame, World

# what segment and select-grasp say about a frame that does not know where the bin is
NO_WORKSPACE = ("has no workspace (the bin's floor in the image): give it on import (--workspace 'x,y x,y x,y "
                "...' in pixels, or --world WORLD to project that world's bin through the frame's pose), or "
                "--no-workspace to use the whole image")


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


def parse_polygon(text: str) -> list[list[float]]:
    """A pixel polygon from the command line: "x,y x,y x,y ..." (at least 3 vertices)."""
    try:
        points = [[float(c) for c in v.split(",")] for v in text.split()]
    except ValueError:
        points = []
    if len(points) < 3 or any(len(p) != 2 or not all(np.isfinite(p)) for p in points):
        raise InputError(f"--workspace {text!r}: expected at least three vertices 'x,y x,y x,y' in pixels")
    return points


def with_workspace(frame: Frame, polygon: list[list[float]] | None = None, world: World | None = None,
                   world_path=None) -> Frame:
    """The frame with its workspace: a pixel ``polygon`` (the floor's height then unknown), or the
    bin of ``world`` projected through the frame's intrinsics and pose, with its floor."""
    if polygon is not None and world is not None:
        raise InputError("give --workspace or --world, not both")
    W, H = frame.intrinsics.width, frame.intrinsics.height
    if world is not None:
        polygon = bin_floor_polygon(world, frame.intrinsics, np.asarray(frame.T_world_camera, float))
        if not polygon:
            raise InputError(f"the bin of {world_path or 'the world'} lies behind the camera at the frame's pose "
                             "(T_world_camera): the frame's pose and the world disagree")
        floor = bin_floor(world).round(6).tolist()
    elif polygon is not None:
        floor = []
    else:
        return frame
    pts = np.asarray(polygon, float)
    if pts[:, 0].max() < 0 or pts[:, 1].max() < 0 or pts[:, 0].min() > W or pts[:, 1].min() > H:
        raise InputError(f"the workspace {np.round(pts, 1).tolist()} lies outside the {W}x{H} image")
    return dataclasses.replace(frame, workspace=[list(map(float, p)) for p in polygon], workspace_floor=floor)
