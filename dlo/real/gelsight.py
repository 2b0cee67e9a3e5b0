"""A GelSight Mini ViTac finger as the UVC camera it is, through OpenCV (a core dependency).

The Mini enumerates as a USB video device named "GelSight Mini ..."; its frame shows the gel with
a dark margin outside the pad. As GelSight's own SDK (gsrobotics ``gsdevice``) does, each side is
cropped by ``border`` (1/7) and the rest resized to the sensor's resolution; the rotation maps the
sensor's image onto the finger's frame (the world's ``vitac.sensing_area``: long side along the
finger), which depends on how the sensor is mounted. Images are returned RGB like every image here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dlo.errors import ActionError
from dlo.real.config import GelSightConfig

ROTATIONS = {0: None, 90: "ROTATE_90_CLOCKWISE", 180: "ROTATE_180", 270: "ROTATE_90_COUNTERCLOCKWISE"}


def device_name(index: int, sysfs: Path = Path("/sys/class/video4linux")) -> str | None:
    """The V4L2 device's name as the kernel reports it (None: no such device)."""
    try:
        return (sysfs / f"video{index}" / "name").read_text().strip()
    except OSError:
        return None


def open_capture(cv2, index: int):
    """``cv2.VideoCapture(index, cv2.CAP_V4L2)``: V4L2 directly, so a missing device fails at once
    instead of OpenCV trying every backend (https://docs.opencv.org/4.x/d8/dfe/classcv_1_1VideoCapture.html)."""
    return cv2.VideoCapture(index, cv2.CAP_V4L2)


class GelSightMini:
    def __init__(self, cfg: GelSightConfig, resolution: tuple[int, int], cv2=None):
        if cfg.device < 0:
            raise ActionError(f"{cfg.robot}: no GelSight device in the cell config")
        if cfg.rotate not in ROTATIONS:
            raise ActionError(f"GelSight rotate {cfg.rotate}: expected one of {sorted(ROTATIONS)}")
        self.cfg = cfg
        self.resolution = tuple(resolution)  # width, height of the finger's image
        if cv2 is None:
            import cv2
        self.cv2 = cv2
        self._cap = None

    def _capture(self):
        if self._cap is None:
            cap = open_capture(self.cv2, self.cfg.device)
            if not cap.isOpened():
                raise ActionError(f"GelSight of {self.cfg.robot}: /dev/video{self.cfg.device} does not open")
            self._cap = cap
            for _ in range(self.cfg.warmup_frames):
                cap.read()
        return self._cap

    def raw(self) -> np.ndarray:
        """One frame as the camera sends it (BGR)."""
        ok, frame = self._capture().read()
        if not ok or frame is None:
            raise ActionError(f"GelSight of {self.cfg.robot}: /dev/video{self.cfg.device} returned no frame")
        return frame

    def to_finger(self, bgr: np.ndarray) -> np.ndarray:
        """Crop the margin, rotate into the finger's frame, resize, BGR -> RGB."""
        cv2 = self.cv2
        h, w = bgr.shape[:2]
        bx, by = int(round(w * self.cfg.border)), int(round(h * self.cfg.border))
        img = bgr[by:h - by, bx:w - bx]
        code = ROTATIONS[self.cfg.rotate]
        if code is not None:
            img = cv2.rotate(img, getattr(cv2, code))
        img = cv2.resize(img, self.resolution, interpolation=cv2.INTER_AREA)
        return np.ascontiguousarray(img[:, :, ::-1])

    def image(self) -> np.ndarray:
        return self.to_finger(self.raw())

    def reference(self, frames: int = 10) -> np.ndarray:
        """The no-contact reference: the mean of a few frames (taken with the jaws open)."""
        stack = np.stack([self.image().astype(np.float32) for _ in range(frames)])
        return np.clip(stack.mean(axis=0).round(), 0, 255).astype(np.uint8)

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None
