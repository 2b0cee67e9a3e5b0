"""Camera frames and their ground truth, as artifacts (DESIGN.md, Conventions and Artifacts)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from dlo.artifacts import Artifact
from dlo.geometry import Intrinsics


@dataclass
class Frame(Artifact):
    """One RGB-D image: RGB uint8 H x W x 3, depth float32 metres along the optical axis, NaN = no data."""

    KIND = "frame"
    VERSION = (1, 0)

    camera: str
    model: str
    intrinsics: Intrinsics
    T_world_camera: list[list[float]]
    source: str  # "sim", "real" or "bag"
    world_hash: str | None = None
    stamp: float = 0.0
    rgb: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 0, 3), np.uint8))
    depth: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 0), np.float32))


@dataclass
class FrameTruth(Artifact):
    """What only the simulator knows about a frame. Never an input of a perception stage."""

    KIND = "frame_truth"
    VERSION = (1, 0)

    frame_hash: str
    T_world_camera_true: list[list[float]]
    top_layer: list[int]
    cable_radius: list[float]
    cable_ids: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 0), np.int16))
    depth_true: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 0), np.float32))
    visible_fraction: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    covered_by: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 0), bool))
    centreline: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 3)))
    centreline_cable: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, np.int32))

    def centreline_of(self, cable: int) -> np.ndarray:
        return self.centreline[self.centreline_cable == cable]
