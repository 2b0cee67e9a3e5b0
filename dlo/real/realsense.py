"""The inclined RealSense D435 over the handover area with ``pyrealsense2``.

Colour and depth streams at the configured size, depth aligned to the colour image (the frame's
intrinsics are the colour camera's, from the device's own calibration), depth units converted
with the device's depth scale, zeros (no data) -> NaN. The extrinsics come from the world's
hand-eye calibration of this camera, not from the device.

API (librealsense Python wrapper, https://dev.intelrealsense.com/docs/python2): ``context().query_devices()``,
``pipeline``, ``config.enable_device / enable_stream``, ``pipeline.start`` -> profile,
``first_depth_sensor().get_depth_scale()``, ``align(stream.color)``, ``wait_for_frames(timeout_ms)``,
``video_stream_profile.get_intrinsics()`` (fx fy ppx ppy coeffs).
"""

from __future__ import annotations

import numpy as np

from dlo.errors import ActionError
from dlo.geometry import Intrinsics
from dlo.real import vendor
from dlo.real.config import RealSenseConfig
from dlo.schema import Frame


def devices(rs) -> list[dict[str, str]]:
    """Every RealSense on USB: serial, name, firmware."""
    out = []
    for dev in rs.context().query_devices():
        info = rs.camera_info
        out.append({"serial": dev.get_info(info.serial_number), "name": dev.get_info(info.name),
                    "firmware": dev.get_info(info.firmware_version)})
    return out


class RealSense:
    def __init__(self, spec, cfg: RealSenseConfig, rs=None, timeout: float = 2.0):
        """``spec``: the world's CameraSpec of this camera; ``rs``: the pyrealsense2 module."""
        if not cfg.serial:
            raise ActionError(f"camera {spec.name!r}: no RealSense serial in the cell config")
        self.spec, self.cfg, self.timeout = spec, cfg, timeout
        self.rs = rs or vendor("pyrealsense2", "pyrealsense2")

    def capture(self) -> Frame:
        rs, cfg = self.rs, self.cfg
        pipe = rs.pipeline()
        conf = rs.config()
        conf.enable_device(cfg.serial)
        conf.enable_stream(rs.stream.depth, cfg.width, cfg.height, rs.format.z16, cfg.fps)
        conf.enable_stream(rs.stream.color, cfg.width, cfg.height, rs.format.rgb8, cfg.fps)
        try:
            profile = pipe.start(conf)
        except RuntimeError as e:
            raise ActionError(f"RealSense {cfg.serial}: {e}") from None
        try:
            scale = profile.get_device().first_depth_sensor().get_depth_scale()
            align = rs.align(rs.stream.color)
            ms = int(1000 * self.timeout)
            for _ in range(cfg.warmup_frames):
                pipe.wait_for_frames(ms)
            frames = align.process(pipe.wait_for_frames(ms))
            depth_frame, colour_frame = frames.get_depth_frame(), frames.get_color_frame()
            if not depth_frame or not colour_frame:
                raise ActionError(f"RealSense {cfg.serial}: a frameset without depth or colour")
            raw = np.asanyarray(depth_frame.get_data())
            rgb = np.array(np.asanyarray(colour_frame.get_data()), np.uint8)
            i = colour_frame.profile.as_video_stream_profile().get_intrinsics()
            stamp = colour_frame.get_timestamp() / 1000.0
        except RuntimeError as e:  # wait_for_frames: "Frame didn't arrive within ..."
            raise ActionError(f"RealSense {cfg.serial}: {e}") from None
        finally:
            pipe.stop()
        return frame_from(self.spec, raw, scale, rgb, i, stamp)


def frame_from(spec, raw_depth: np.ndarray, depth_scale: float, rgb: np.ndarray, intr, stamp: float) -> Frame:
    """A Frame from the device's arrays and colour intrinsics (``rs.intrinsics``-like)."""
    depth = raw_depth.astype(np.float32) * np.float32(depth_scale)
    depth[raw_depth == 0] = np.nan
    intrinsics = Intrinsics(int(intr.width), int(intr.height), float(intr.fx), float(intr.fy), float(intr.ppx),
                            float(intr.ppy), [float(c) for c in intr.coeffs][:5])
    if rgb.shape[:2] != depth.shape or depth.shape != (intrinsics.height, intrinsics.width):
        raise ActionError(f"camera {spec.name!r}: colour {rgb.shape[:2]}, depth {depth.shape} and intrinsics "
                          f"{intrinsics.width} x {intrinsics.height} disagree")
    return Frame(camera=spec.name, model=spec.model, intrinsics=intrinsics,
                 T_world_camera=[list(map(float, r)) for r in spec.T_world_camera], source="real", stamp=stamp,
                 rgb=rgb, depth=depth)
