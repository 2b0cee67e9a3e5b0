"""capture: one frame of a cell camera, and (in simulation) its ground truth."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from dlo.config import field
from dlo.errors import InputError
from dlo.geometry import Intrinsics, look_at
from dlo.schema import Frame, FrameTruth, World
from dlo.sim.camera import render, sensed_frame
from dlo.sim.cell import SimCell
from dlo.sim.truth import covered_by, sample_centrelines, visible_samples
from dlo.viz import put_label, save_png
from dlo.world import CameraSpec, SensorNoise


@dataclasses.dataclass
class CaptureConfig:
    seed: int = field(0, "seed of the sensor noise (combined with the world's seed)")
    noise: bool = field(True, "apply the camera's sensor model; false gives the noise-free render")
    noise_scale: float = field(1.0, "scales the camera's depth and RGB noise sigmas and dropout rates")
    extrinsic_trans_sigma: float = field(
        -1.0, "calibration error, translation sigma in m; negative keeps the camera's own value"
    )
    extrinsic_rot_sigma_deg: float = field(
        -1.0, "calibration error, rotation sigma per axis in deg; negative keeps the camera's own value"
    )

    def sensor_noise(self, base: SensorNoise) -> SensorNoise:
        s = self.noise_scale
        return dataclasses.replace(
            base,
            depth_sigma0=base.depth_sigma0 * s,
            depth_sigma_z2=base.depth_sigma_z2 * s,
            edge_dropout=min(1.0, base.edge_dropout * s),
            random_dropout=min(1.0, base.random_dropout * s),
            rgb_sigma=base.rgb_sigma * s,
            extrinsic_trans_sigma=(
                base.extrinsic_trans_sigma if self.extrinsic_trans_sigma < 0 else self.extrinsic_trans_sigma
            ),
            extrinsic_rot_sigma_deg=(
                base.extrinsic_rot_sigma_deg if self.extrinsic_rot_sigma_deg < 0 else self.extrinsic_rot_sigma_deg
            ),
        )


@dataclasses.dataclass
class Capture:
    frame: Frame
    truth: FrameTruth | None
    truth_pixels: dict[int, np.ndarray]  # visible centreline pixels per cable, for the overlay


def capture(world: World, camera: str, config: CaptureConfig, world_hash: str | None = None,
            cell=None) -> Capture:
    """Render the camera's frame in simulation (with its truth), or, given a real ``cell``, read
    the camera (no truth: ``Capture.truth`` None)."""

    cam = world.camera(camera)  # an unknown name is an InputError before anything is built
    if cell is not None:
        with cell:
            frame = cell.frame(camera)
        frame.world_hash = world_hash
        return Capture(frame, None, {})
    T_true = np.asarray(cam.T_world_camera, dtype=float)
    with SimCell(world, physics=False) as cell:
        rgb_clean, depth_clean, seg = render(cell.client, cam)
        body_to_cable = cell.body_to_cable()
        nodes = cell.cable_nodes()
    lut_keys = np.array(list(body_to_cable) or [0])
    cable_ids = np.full(seg.shape, -1, np.int16)
    if body_to_cable:
        hit = np.isin(seg, lut_keys)
        lut = np.full(int(max(lut_keys.max(), seg.max())) + 1, -1, np.int16)
        lut[lut_keys] = np.array(list(body_to_cable.values()), np.int16)
        cable_ids[hit] = lut[seg[hit]]
    frame = sensed_frame(world, cam, rgb_clean, depth_clean, config.sensor_noise(cam.noise) if config.noise else None,
                         config.seed, world_hash)
    intr = frame.intrinsics
    C = len(world.cables)
    points, owner = sample_centrelines(nodes)
    radius = np.array([c.radius for c in world.cables], float)
    cover = covered_by(world, points, owner)
    vis, uv = visible_samples(points, owner, radius, intr.matrix(), T_true, depth_clean)
    visible_fraction = np.array([vis[owner == i].mean() for i in range(C)])
    top = [i for i in range(C) if not cover[i].any()]
    truth = FrameTruth(
        frame_hash="",
        T_world_camera_true=T_true.round(12).tolist(),
        top_layer=top,
        cable_radius=radius.tolist(),
        cable_ids=cable_ids,
        depth_true=depth_clean,
        visible_fraction=visible_fraction,
        covered_by=cover,
        centreline=np.concatenate([np.zeros((0, 3))] + nodes),
        centreline_cable=np.concatenate([np.zeros(0, np.int32)]
                                        + [np.full(len(n), i, np.int32) for i, n in enumerate(nodes)]),
    )
    pixels = {i: uv[(owner == i) & vis] for i in range(C)}
    return Capture(frame, truth, pixels)


def clip_closeups(world, size: tuple[int, int] = (320, 240)) -> list[tuple[str, np.ndarray]]:
    """A noise-free close-up of each clip, seen along its slot from 12 cm away and above, so that a
    person can tell whether the cable sits in the pocket, on the lips or beside the clip."""
    W, H = size
    views = []
    with SimCell(world, physics=False) as cell:
        for clip in world.clips:
            T = np.asarray(clip.T_world_clip, float)
            slot = T[:3, 3] + T[:3, 2] * (clip.base_height + clip.slot_depth / 2)
            eye = slot - 0.10 * T[:3, 1] + 0.06 * T[:3, 2] + 0.02 * T[:3, 0]
            cam = CameraSpec(f"close-up {clip.name}", "virtual", Intrinsics(W, H, 0.9 * W, 0.9 * W, (W - 1) / 2,
                                                                          (H - 1) / 2),
                             look_at(eye, slot).tolist(), near=0.02, far=2.0)
            rgb, _, _ = render(cell.client, cam)
            put_label(rgb, clip.name, (6, 16))
            views.append((clip.name, rgb))
    return views


def save_overview(path, world) -> None:
    """The overview camera's noise-free image of the cell (for people, not perception), and below
    it a close-up of each clip."""

    try:
        frame = capture(world, "overview", CaptureConfig(noise=False)).frame
    except InputError:
        return  # a world without the overview camera
    image = frame.rgb
    views = [rgb for _, rgb in clip_closeups(world)]
    if views:
        W = image.shape[1]
        strip = np.concatenate(views, axis=1)
        scale = W / strip.shape[1]
        strip = cv2.resize(strip, (W, int(round(strip.shape[0] * scale))), interpolation=cv2.INTER_AREA) \
            if scale < 1 else np.pad(strip, ((0, 0), (0, W - strip.shape[1]), (0, 0)))
        image = np.concatenate([image, strip], axis=0)
    save_png(path, image)
