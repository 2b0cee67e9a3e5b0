"""The simulated ViTac sensor (GelSight Mini class) in a gripper's left finger (the UR10e's, the Pandas').

Geometry: the gel is the left finger's inner face. Its frame (``T_tcp_gel``): origin at the
centre of the sensing area on the pad, x along the image columns (the TCP's y: along the pad's
width, the grasped cable's direction), y along the rows (the TCP's z: down the finger, towards
its tip), z into the finger (the TCP's x). The pad lies at x = opening / 2 in the TCP frame.

Image formation, from the contact between cable and gel:
* **imprint height map** h(u, v): the cable's round cross-section pressed ``indentation`` deep
  into the gel where its true axis runs along the pad (``imprint``);
* **shading** (the photometric principle of GelSight): three coloured lights graze the gel from
  different sides; each channel changes by ``shading_gain * (n . l_c - n0 . l_c)`` with n the
  imprint's surface normal, so the flat gel reads as the reference and the imprint's slopes
  light up or darken;
* **reference**: the no-contact image, a smooth illumination falloff per channel with a grid of
  dark markers (the Mini's marker gel); the markers inside the contact shift by the imprint's
  slope (the gel stretches), as real markers do;
* **noise**: Gaussian, ``noise_sigma`` grey levels per pixel and channel, drawn independently for
  the reference and every contact image.
"""

from __future__ import annotations

import numpy as np

from dlo.errors import ActionError
from dlo.model.gel import TactileCaptureConfig, TactileNoise, gel_pose
from dlo.perception.tactile import gel_pitch, gel_xy
from dlo.schema import TactileFrame, TactileTruth, World
from dlo.world import TactileSpec

LIGHTS = np.array([  # unit directions towards the lights, gel frame (z into the finger: light comes from -z)
    [0.80, 0.00, -0.60],   # red: from +x (the image's right)
    [-0.40, 0.69, -0.60],  # green: from the lower left
    [-0.40, -0.69, -0.60],  # blue: from the upper left
])


def pixel_grid(spec: TactileSpec) -> tuple[np.ndarray, np.ndarray]:
    """Gel-frame x and y (m) of every pixel centre, H x W each."""
    W, H = spec.resolution
    x = gel_xy(np.column_stack([np.arange(W), np.zeros(W)]), spec.sensing_area, W, H)[:, 0]
    y = gel_xy(np.column_stack([np.zeros(H), np.arange(H)]), spec.sensing_area, W, H)[:, 1]
    return np.meshgrid(x, y)


def imprint(spec: TactileSpec, T_gel_world: np.ndarray, axis_world: np.ndarray, radius: float,
            noise: TactileNoise) -> np.ndarray:
    """Height map (m, H x W) of a cable (axis polyline, world) pressed into the gel.

    Where the axis runs within ``radius + contact_gap`` of the gel's plane the cable touches it,
    and its round cross-section, pressed ``indentation`` deep, leaves the imprint
    ``max(0, indentation - (r - sqrt(r^2 - a^2)))`` at in-plane distance a from the axis.
    (The simulation's rigid pad lets the cable sink in by millimetres under 60 N; a gel takes
    less than one, so the depth is the gel's, the place is the simulation's.)"""
    from dlo.geometry import apply, resample

    X, Y = pixel_grid(spec)
    h = np.zeros_like(X)
    axis = apply(T_gel_world, resample(axis_world, 0.0005))
    hx, hy = spec.sensing_area[0] / 2 + radius, spec.sensing_area[1] / 2 + radius
    near = (np.abs(axis[:, 2]) < radius + noise.contact_gap) & (np.abs(axis[:, 0]) < hx) & (np.abs(axis[:, 1]) < hy)
    if near.sum() < 2:
        return h
    idx = np.flatnonzero(near)
    g = np.stack([X.ravel(), Y.ravel()], -1)
    best = np.full(X.size, np.inf)
    for run in np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1):  # contiguous stretches of the axis
        if len(run) < 2:
            continue
        a, b = axis[run[:-1], :2], axis[run[1:], :2]
        ab = b - a
        t = np.clip(((g[:, None, :] - a[None]) * ab[None]).sum(-1) / np.maximum((ab * ab).sum(1), 1e-18), 0, 1)
        d = np.linalg.norm(g[:, None, :] - (a[None] + t[..., None] * ab[None]), axis=2)
        best = np.minimum(best, d.min(1))
    a = best.reshape(X.shape)
    sag = radius - np.sqrt(np.clip(radius * radius - a * a, 0.0, None))
    return np.where(a < radius, np.clip(noise.indentation - sag, 0.0, None), 0.0)


def reference_image(spec: TactileSpec, noise: TactileNoise) -> np.ndarray:
    """The noise-free no-contact image (float, H x W x 3)."""
    X, Y = pixel_grid(spec)
    sx, sy = spec.sensing_area
    u, v = X / (sx / 2), Y / (sy / 2)
    base = np.array([118.0, 132.0, 146.0])
    img = np.empty((*X.shape, 3))
    for c, l in enumerate(LIGHTS):
        # each light falls off away from its side of the gel
        toward = l[0] * u + l[1] * v
        img[..., c] = base[c] * (1.0 + 0.18 * toward - 0.10 * (u * u + v * v))
    return img


def markers(spec: TactileSpec, noise: TactileNoise, shift_x: np.ndarray, shift_y: np.ndarray) -> np.ndarray:
    """Darkening (0..1, H x W) of the marker dots, each displaced by the given per-pixel shift (m)."""
    if noise.marker_pitch <= 0:
        return np.zeros(shift_x.shape)
    X, Y = pixel_grid(spec)
    p = noise.marker_pitch
    gx = X - shift_x
    gy = Y - shift_y
    dx = gx - p * np.round(gx / p)
    dy = gy - p * np.round(gy / p)
    d = np.hypot(dx, dy)
    pitch = gel_pitch(spec.sensing_area, *spec.resolution)[0]
    return np.clip((noise.marker_radius - d) / pitch + 0.5, 0.0, 1.0)


def render(spec: TactileSpec, noise: TactileNoise, height: np.ndarray | None,
           rng: np.random.Generator) -> np.ndarray:
    """A tactile image (uint8 H x W x 3) of an imprint height map (None: no contact)."""
    img = reference_image(spec, noise)
    pitch_x, pitch_y = gel_pitch(spec.sensing_area, *spec.resolution)
    shift_x = shift_y = np.zeros(img.shape[:2])
    if height is not None and height.any():
        gy, gx = np.gradient(height, pitch_y, pitch_x)
        # the imprint pushes into the gel (+z): the surface normal facing the camera tilts
        n = np.stack([gx, gy, -np.ones_like(gx)], -1)
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        n0 = np.array([0.0, 0.0, -1.0])
        for c, l in enumerate(LIGHTS):
            img[..., c] += noise.shading_gain * (n @ l - n0 @ l)
        shift_x, shift_y = 0.5 * height * gx, 0.5 * height * gy
    img *= 1.0 - 0.75 * markers(spec, noise, shift_x, shift_y)[..., None]
    img += rng.standard_normal(img.shape) * noise.noise_sigma
    return np.clip(img, 0, 255).round().astype(np.uint8)


def contact_centre(spec: TactileSpec, height: np.ndarray) -> np.ndarray | None:
    """The true contact centre: the centroid of the imprint (h > 0) in the gel frame (x, y, m)."""
    if not height.any():
        return None
    X, Y = pixel_grid(spec)
    inside = height > 0
    return np.array([X[inside].mean(), Y[inside].mean()])


# -- a reading of a robot's ViTac finger in a world ------------------------------------------------
def joint_reading(world: World, robot: str, config: TactileCaptureConfig) -> np.ndarray:
    """The joint angles as the encoders report them."""
    q = np.asarray(world.robot_q.get(robot, world.robot(robot).home), float)
    calibration = np.random.default_rng([world.seed, sum(map(ord, robot)), 7])
    reading = np.random.default_rng([world.seed, config.seed, sum(map(ord, robot)), 8])
    return (q + calibration.normal(0, config.joint_offset_sigma, len(q))
            + reading.normal(0, config.joint_noise_sigma, len(q)))


def sense(world: World, robot: str, config: TactileCaptureConfig,
          world_hash: str | None = None) -> tuple[TactileFrame, TactileTruth]:
    from dlo.model.kinematics import Arm
    from dlo.model.cable import world_centrelines

    spec = world.robot(robot)
    if spec.gripper is None or not spec.gripper.vitac_finger:
        raise ActionError(f"robot {robot!r} has no ViTac finger")
    sensor = spec.gripper.vitac
    kin = Arm.for_robot(spec)
    q_true = np.asarray(world.robot_q.get(robot, spec.home), float)
    T_tcp_true = kin.fk(q_true)
    T_tcp_reported = kin.fk(joint_reading(world, robot, config))
    opening = float(world.gripper_opening.get(robot, spec.gripper.stroke))
    T_tcp_gel = gel_pose(sensor, opening)
    T_gel_world = np.linalg.inv(T_tcp_true @ T_tcp_gel)
    height = np.zeros(tuple(sensor.resolution[::-1]))
    axis_point = None
    for index, nodes in enumerate(world_centrelines(world)):
        if index in world.removed:
            continue
        h = imprint(sensor, T_gel_world, nodes, world.cables[index].radius, config.noise)
        if h.any():
            height = np.maximum(height, h)
    rng = np.random.default_rng([world.seed, config.seed, sum(map(ord, robot)), 9])
    centre = contact_centre(sensor, height)
    if centre is not None:
        # the held cable's axis point nearest the grasp centre (the contact centre moved midway
        # between the jaws, x = 0 in the TCP frame)
        mid = T_tcp_gel @ np.r_[centre, 0.0, 1.0]
        mid[0] = 0.0
        p = (T_tcp_true @ mid)[:3]
        nearest = [_nearest_on(n, p) for i, n in enumerate(world_centrelines(world)) if i not in world.removed]
        axis_point = min(nearest, key=lambda x: float(np.linalg.norm(x - p))).round(6).tolist()
    reference = render(sensor, config.noise, None, rng)
    image = render(sensor, config.noise, height, rng)
    frame = TactileFrame(
        robot=robot, gripper=spec.gripper, opening=round(opening, 6), T_world_tcp=T_tcp_reported.round(12).tolist(),
        T_tcp_gel=T_tcp_gel.round(12).tolist(), source="sim", world_hash=world_hash,
        stamp=float(world.settle.get("sim_time", 0.0)), image=image, reference=reference,
    )
    truth = TactileTruth(frame_hash="", T_world_tcp_true=T_tcp_true.round(12).tolist(),
                         contact_centre=None if centre is None else centre.round(8).tolist(),
                         axis_point=axis_point, height=height.astype(np.float32))
    return frame, truth


def _nearest_on(polyline: np.ndarray, p: np.ndarray) -> np.ndarray:
    from dlo.geometry import resample

    dense = resample(polyline, 0.0005) if len(polyline) > 1 else polyline
    return dense[np.argmin(np.linalg.norm(dense - p, axis=1))]
