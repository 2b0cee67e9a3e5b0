"""The ViTac gel as a model: its pose in the TCP frame for a jaw opening, and the parameters of the
simulated sensor's image and joint-encoder model (dlo/sim/tactile.py renders with them)."""

from __future__ import annotations

import dataclasses

import numpy as np

from dlo.config import field
from dlo.world import TactileSpec


@dataclasses.dataclass
class TactileNoise:
    noise_sigma: float = field(2.0, "image noise, grey levels (one sigma per pixel and channel)")
    shading_gain: float = field(220.0, "grey levels per unit change of n . l (the lights' strength)")
    indentation: float = field(0.0006, "how deep a grasped cable presses into the gel, m")
    contact_gap: float = field(0.001, "the cable touches the gel where its surface is this close to the pad, m")
    marker_pitch: float = field(0.0020, "marker grid pitch on the gel, m (0: a gel without markers)")
    marker_radius: float = field(0.00018, "marker radius, m")


def gel_pose(spec: TactileSpec, opening: float) -> np.ndarray:
    """T_tcp_gel for a jaw opening (m)."""
    T = np.eye(4)
    T[:3, 0] = [0.0, 1.0, 0.0]
    T[:3, 1] = [0.0, 0.0, 1.0]
    T[:3, 2] = [1.0, 0.0, 0.0]
    T[:3, 3] = [opening / 2, 0.0, spec.centre_below_tcp]
    return T


@dataclasses.dataclass
class TactileCaptureConfig:
    seed: int = field(0, "seed of the image noise and the joint reading noise (combined with the world's)")
    noise: TactileNoise = field(TactileNoise(), "the ViTac image model")
    joint_offset_sigma: float = field(
        0.0002, "joint calibration offset, rad, one sigma per joint (0.2 mrad: ~0.3 mm at the UR10e's reach)")
    joint_noise_sigma: float = field(0.00002, "joint reading noise, rad, one sigma per joint and reading")
