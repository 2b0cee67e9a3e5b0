"""Rendering a camera of the simulated cell, and its sensor model.

Rendering: pybullet's CPU renderer (ER_TINY_RENDERER) with an OpenGL projection built from the
pinhole intrinsics (pixel centres at integer coordinates), giving RGB, the z-buffer (converted to
depth along the optical axis) and the segmentation buffer (body ids, mapped to cable ids).

Sensor model (``SensorNoise``, all drawn from the capture's seed):
* depth noise: zero-mean Gaussian with sigma(z) = depth_sigma0 + depth_sigma_z2 * z^2 — the z^2
  growth of stereo / structured-light error (rc_visard 65c: ~1.3 mm at 0.8 m with the defaults;
  D435 defaults: ~3 mm at 0.8 m);
* missing pixels at depth edges: where the depth within a 3 x 3 neighbourhood jumps more than
  ``edge_jump``, a pixel is dropped (NaN) with probability ``edge_dropout`` (stereo occlusion
  and mixed pixels);
* random missing pixels with probability ``random_dropout``; nothing beyond the far plane;
* RGB: Gaussian noise of ``rgb_sigma`` grey levels;
* extrinsic calibration error: the frame reports T_world_camera perturbed by a random rotation
  (sigma ``extrinsic_rot_sigma_deg`` per axis) and translation (sigma ``extrinsic_trans_sigma``),
  while the image is rendered from the true pose — as a miscalibrated real camera would. The
  error is drawn once per world and camera (``capture`` seeds it with both): one calibration,
  the same drift in every frame of that cell.
"""

from __future__ import annotations

import numpy as np

from dlo.geometry import invert, transform
from dlo.world import CameraSpec, SensorNoise

GL_FROM_OPTICAL = np.diag([1.0, -1.0, -1.0, 1.0])


def projection_matrix(cam: CameraSpec) -> np.ndarray:
    k = cam.intrinsics
    W, H, n, f = k.width, k.height, cam.near, cam.far
    return np.array(
        [
            [2 * k.fx / W, 0, 1 - 2 * (k.cx + 0.5) / W, 0],
            [0, 2 * k.fy / H, 2 * (k.cy + 0.5) / H - 1, 0],
            [0, 0, -(f + n) / (f - n), -2 * f * n / (f - n)],
            [0, 0, -1, 0],
        ]
    )


def render(client: int, cam: CameraSpec, T_world_camera: np.ndarray | None = None):
    """-> (rgb uint8 HxWx3, depth float32 HxW with NaN beyond far, body-id buffer int32 HxW)."""
    import pybullet as p

    T = np.asarray(cam.T_world_camera if T_world_camera is None else T_world_camera, dtype=float)
    view = invert(T @ GL_FROM_OPTICAL)
    proj = projection_matrix(cam)
    _, _, rgba, zbuf, seg = p.getCameraImage(
        cam.intrinsics.width, cam.intrinsics.height,
        viewMatrix=view.T.flatten().tolist(),
        projectionMatrix=proj.T.flatten().tolist(),
        renderer=p.ER_TINY_RENDERER,
        shadow=0,
        lightDirection=[0.3, -0.4, 1.0],
        lightAmbientCoeff=0.6, lightDiffuseCoeff=0.45, lightSpecularCoeff=0.05,
        physicsClientId=client,
    )
    shape = (cam.intrinsics.height, cam.intrinsics.width)
    rgba = np.asarray(rgba, dtype=np.uint8).reshape(*shape, 4)
    zbuf = np.asarray(zbuf, dtype=np.float64).reshape(shape)
    seg = np.asarray(seg, dtype=np.int32).reshape(shape)
    n, f = cam.near, cam.far
    depth = (f * n / (f - (f - n) * zbuf)).astype(np.float32)
    depth[zbuf >= 1.0 - 1e-7] = np.nan
    return np.ascontiguousarray(rgba[..., :3]), depth, seg


def small_rotation(rotvec: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(rotvec).as_matrix()


def apply_sensor_model(
    rgb: np.ndarray, depth: np.ndarray, T_true: np.ndarray, noise: SensorNoise, rng: np.random.Generator,
    calibration: np.random.Generator | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """-> (noisy rgb, noisy depth, T_world_camera as the (mis)calibration reports it). The
    calibration error is drawn from ``calibration`` (default: ``rng``)."""
    from scipy.ndimage import maximum_filter, minimum_filter

    d = depth.astype(np.float64)
    valid = np.isfinite(d)
    sigma = noise.depth_sigma0 + noise.depth_sigma_z2 * np.where(valid, d, 0.0) ** 2
    noisy = d + rng.standard_normal(d.shape) * sigma
    filled = np.where(valid, d, np.nanmax(d) if valid.any() else 0.0)
    jump = maximum_filter(filled, size=3) - minimum_filter(filled, size=3)
    edge = jump > noise.edge_jump
    drop = (edge & (rng.random(d.shape) < noise.edge_dropout)) | (rng.random(d.shape) < noise.random_dropout)
    noisy[drop | ~valid] = np.nan

    out_rgb = np.clip(rgb.astype(np.float64) + rng.standard_normal(rgb.shape) * noise.rgb_sigma, 0, 255)
    T_reported = T_true.copy()
    if noise.extrinsic_rot_sigma_deg > 0 or noise.extrinsic_trans_sigma > 0:
        cal = rng if calibration is None else calibration
        dR = small_rotation(cal.standard_normal(3) * np.radians(noise.extrinsic_rot_sigma_deg))
        dt = cal.standard_normal(3) * noise.extrinsic_trans_sigma
        T_reported = T_true @ transform(dR, dt)
    return out_rgb.round().astype(np.uint8), noisy.astype(np.float32), T_reported


def live_frame(cell, camera: str, seed: int):
    """A frame of one of the cell's cameras from a running simulation (a stage that watches its own
    work, as the mounting robots do), with the camera's sensor model and the same calibration
    error as the capture stage gives it."""
    from dlo.schema import Frame

    world = cell.world
    cam = world.camera(camera)
    rgb, depth, _ = render(cell.client, cam)
    T_true = np.asarray(cam.T_world_camera, float)
    rng = np.random.default_rng([world.seed, seed, sum(map(ord, camera))])
    calibration = np.random.default_rng([world.seed, sum(map(ord, camera)), 11])
    rgb, depth, T_reported = apply_sensor_model(rgb, depth, T_true, cam.noise, rng, calibration)
    return Frame(camera=cam.name, model=cam.model, intrinsics=cam.intrinsics,
                 T_world_camera=T_reported.round(12).tolist(), source="sim", rgb=rgb, depth=depth)


def sensed_frame(world, cam: CameraSpec, rgb_clean: np.ndarray, depth_clean: np.ndarray, noise: SensorNoise | None,
                 seed: int, world_hash: str | None = None):
    """The frame the camera delivers from a noise-free render of ``world``: the sensor model
    (``noise``; None: the render itself) drawn from ``seed``, the pose as the calibration reports
    it (its error drawn from the world and the camera alone, see the module docstring) and the
    bin floor's outline from the calibration."""
    import dataclasses

    from dlo.calibration import bin_floor, bin_floor_polygon
    from dlo.schema import Frame

    T_true = np.asarray(cam.T_world_camera, dtype=float)
    if noise is not None:
        rng = np.random.default_rng([world.seed, seed, sum(map(ord, cam.name))])
        calibration = np.random.default_rng([world.seed, sum(map(ord, cam.name)), 11])
        rgb, depth, T_reported = apply_sensor_model(rgb_clean, depth_clean, T_true, noise, rng, calibration)
    else:
        rgb, depth, T_reported = rgb_clean, depth_clean, T_true
    intr = dataclasses.replace(cam.intrinsics)
    return Frame(
        camera=cam.name, model=cam.model, intrinsics=intr, T_world_camera=T_reported.round(12).tolist(),
        source="sim", world_hash=world_hash, stamp=float(world.settle.get("sim_time", 0.0)),
        workspace=bin_floor_polygon(world, intr, T_reported), workspace_floor=bin_floor(world).round(6).tolist(),
        rgb=rgb, depth=depth,
    )
