"""capture-tactile: a ViTac frame of a gripper's finger and the TCP pose from proprioception.

The TCP pose comes from the joint angles through the kinematic model, as on the real robot, with
a configurable kinematic error (DESIGN.md: sensor noise is part of the model): each joint reads
with a calibration offset (drawn once per world: the same robot, the same offsets) plus reading
noise. The image is rendered from the true state (dlo/sim/tactile.py).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from dlo.config import field
from dlo.errors import ActionError
from dlo.schema import TactileFrame, TactileTruth, World
from dlo.sim.tactile import TactileNoise


@dataclasses.dataclass
class TactileCaptureConfig:
    seed: int = field(0, "seed of the image noise and the joint reading noise (combined with the world's)")
    noise: TactileNoise = field(TactileNoise(), "the ViTac image model")
    joint_offset_sigma: float = field(
        0.0002, "joint calibration offset, rad, one sigma per joint (0.2 mrad: ~0.3 mm at the UR10e's reach)")
    joint_noise_sigma: float = field(0.00002, "joint reading noise, rad, one sigma per joint and reading")


def joint_reading(world: World, robot: str, config: TactileCaptureConfig) -> np.ndarray:
    """The joint angles as the encoders report them."""
    q = np.asarray(world.robot_q.get(robot, world.robot(robot).home), float)
    calibration = np.random.default_rng([world.seed, sum(map(ord, robot)), 7])
    reading = np.random.default_rng([world.seed, config.seed, sum(map(ord, robot)), 8])
    return (q + calibration.normal(0, config.joint_offset_sigma, len(q))
            + reading.normal(0, config.joint_noise_sigma, len(q)))


def capture_tactile(world: World, robot: str, config: TactileCaptureConfig,
                    world_hash: str | None = None) -> tuple[TactileFrame, TactileTruth]:
    from dlo.planning.kinematics import Arm
    from dlo.sim import assets, tactile
    from dlo.sim.cable import world_centrelines

    spec = world.robot(robot)
    if spec.gripper is None or not spec.gripper.vitac_finger:
        raise ActionError(f"robot {robot!r} has no ViTac finger")
    sensor = spec.gripper.vitac
    kin = Arm(assets.ur10e_urdf(spec.gripper) if spec.model == "ur10e" else assets.panda_urdf(),
              spec.T_world_base, len(spec.home))
    q_true = np.asarray(world.robot_q.get(robot, spec.home), float)
    T_tcp_true = kin.fk(q_true)
    T_tcp_reported = kin.fk(joint_reading(world, robot, config))
    opening = float(world.gripper_opening.get(robot, spec.gripper.stroke))
    T_tcp_gel = tactile.gel_pose(sensor, opening)
    T_gel_world = np.linalg.inv(T_tcp_true @ T_tcp_gel)
    height = np.zeros(tuple(sensor.resolution[::-1]))
    axis_point = None
    for index, nodes in enumerate(world_centrelines(world)):
        if index in world.removed:
            continue
        h = tactile.imprint(sensor, T_gel_world, nodes, world.cables[index].radius, config.noise)
        if h.any():
            height = np.maximum(height, h)
    rng = np.random.default_rng([world.seed, config.seed, sum(map(ord, robot)), 9])
    centre = tactile.contact_centre(sensor, height)
    if centre is not None:
        # the held cable's axis point nearest the grasp centre (the contact centre moved midway
        # between the jaws, x = 0 in the TCP frame)
        mid = T_tcp_gel @ np.r_[centre, 0.0, 1.0]
        mid[0] = 0.0
        p = (T_tcp_true @ mid)[:3]
        nearest = [_nearest_on(n, p) for i, n in enumerate(world_centrelines(world)) if i not in world.removed]
        axis_point = min(nearest, key=lambda x: float(np.linalg.norm(x - p))).round(6).tolist()
    reference = tactile.render(sensor, config.noise, None, rng)
    image = tactile.render(sensor, config.noise, height, rng)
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
