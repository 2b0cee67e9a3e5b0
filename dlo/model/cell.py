"""What a stage may ask of the cell's hardware, simulated or real: the methods that
``dlo.sim.robot.SimArm`` has and the real drivers implement the same way, and what
``dlo.sim.cell.SimCell`` and ``dlo.real.cell.RealCell`` both offer the stages that act (tested).

The protocols live in the cell's model, under both backends; ``dlo.backend.open_cell`` picks the
backend a stage acts on. Units as everywhere (docs/architecture.md): joint angles rad, openings m, wrenches N and N m in the
sensor's frame, poses 4 x 4 in the world frame.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from dlo.schema import Frame


@runtime_checkable
class Arm(Protocol):
    """A robot arm with its gripper and, where it has one, its wrist F/T sensor."""

    name: str

    def q(self) -> np.ndarray:
        """Joint angles now, rad."""

    def opening(self) -> float:
        """Jaw opening now, m."""

    def tcp(self) -> np.ndarray:
        """T_world_tcp from the joint angles through the kinematic model."""

    def wrench(self, samples: int = 60) -> np.ndarray:
        """Mean wrench over ``samples`` readings, sensor frame: fx fy fz tx ty tz."""

    def follow(self, waypoints: list[np.ndarray], speed: float | None = None) -> None:
        """Joint waypoints in turn, the leading joint at ``speed`` rad/s (the arm's default if None)."""

    def move_to(self, q) -> None:
        """One joint-space motion to ``q``."""

    def line_to(self, T_target, q_solution: list[np.ndarray]) -> None:
        """A straight TCP line along precomputed IK waypoints ending at ``T_target``."""

    def grip(self, opening: float, max_time: float = 1.5) -> float:
        """Drive the jaws towards ``opening`` under the force limit; the opening reached, m."""

    def hold(self, seconds: float) -> None:
        """Stay still for ``seconds``."""

    def line_waypoints(self, T_target, spacing: float = 0.005) -> list[np.ndarray] | None:
        """IK every ``spacing`` m along the straight line from the TCP to ``T_target`` (None: some point has none)."""

    def sweep(self, waypoints: list[np.ndarray], leg_time: float) -> None:
        """Dense joint waypoints, ``leg_time`` s each (a swing: the pick's pendular motion)."""

    def elapsed(self) -> float:
        """Seconds since the arm's driver was made (simulated seconds in simulation)."""


@runtime_checkable
class Cell(Protocol):
    """The cell as the acting stages see it."""

    simulated: bool  # False: no truth to read (cable nodes, contacts)

    def arm(self, robot: str, rng=None, joint_speed: float = ..., linear_speed: float = ..., kinematics=None):
        """The robot's ``Arm``."""

    def frame(self, camera: str, seed: int = 0):
        """The camera's RGB-D frame now (``dlo.schema.Frame``)."""

    def tactile_frame(self, robot: str, sensing):
        """The robot's ViTac frame now (``dlo.schema.TactileFrame``)."""

    def move_together(self, arms, paths, steps_per_leg: int) -> None:
        """Arms along joint paths of equal length at once, a leg per ``steps_per_leg`` world timesteps."""

    def contact_watch(self, robots: list[str]):
        """The record of contacts not part of the task (phase, grasping, letting_go; ``collisions()``)."""

    def to_world(self, removed: list[int] | None = None, **changes):
        """The world as the cell stands now."""


@runtime_checkable
class Camera(Protocol):
    """An RGB-D camera of the cell, placed by the world's calibration."""

    def capture(self) -> Frame:
        """One RGB-D frame (RGB uint8, depth float32 m with NaN for no data)."""


@runtime_checkable
class ForceTorque(Protocol):
    def wrench(self, samples: int = 60) -> np.ndarray:
        """Mean wrench over ``samples`` readings, sensor frame."""


@runtime_checkable
class TactileCamera(Protocol):
    """A ViTac finger: the image through its gel."""

    def image(self) -> np.ndarray:
        """RGB uint8, the sensor's resolution (world: ``gripper.vitac.resolution``)."""
