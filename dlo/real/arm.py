"""What the real arms share: the parts of ``SimArm``'s interface that are kinematics or gate
bookkeeping rather than a device's protocol. ``URArm`` and ``PandaArm`` derive from it.

In a dry run (no ``--execute``) the gate sends nothing; a stage still plans its next motion from
where the last one would have left the arm, so ``q()`` and ``opening()`` return what was last
commanded (the gate's record) instead of the device's reading, and every reading of the world
(force, torque, a ViTac or camera image, the jaws' opening after closing on what lies between
them) stops the stage there (``DryRun``, exit 3): what would follow depends on motions that did
not happen.
"""

from __future__ import annotations

import time

import numpy as np


class GatedArm:
    name: str
    kin: object
    gate: object
    linear_speed: float

    def __init__(self) -> None:
        self.jaw_command: float | None = None  # the opening last asked of the jaws, m (a world records it)
        self._t0 = time.monotonic()

    def elapsed(self) -> float:
        """Seconds since the driver was made: the time stamp of a stage's log entries."""
        return time.monotonic() - self._t0

    # the device's own readings: each driver implements these two
    def _read_q(self) -> np.ndarray:
        raise NotImplementedError

    def _read_opening(self) -> float:
        raise NotImplementedError

    def has_jaws(self) -> bool:
        """Whether the cell config gives this arm a gripper to drive and read."""
        raise NotImplementedError

    def q(self) -> np.ndarray:
        planned = self.gate.planned_q(self.name)
        return self._read_q() if planned is None else planned

    def opening(self) -> float:
        planned = self.gate.planned_opening(self.name)
        return self._read_opening() if planned is None else planned

    def tcp(self) -> np.ndarray:
        return self.kin.fk(self.q())

    def move_to(self, q) -> None:
        self.follow([np.asarray(q, float)])

    def line_waypoints(self, T_target, spacing: float = 0.005) -> list[np.ndarray] | None:
        return self.kin.line_waypoints(self.q(), T_target, spacing)

    def sweep(self, waypoints: list[np.ndarray], leg_time: float) -> None:
        """Dense joint waypoints, ``leg_time`` s each (a swing that is no straight line); the gate
        refuses a leg too fast rather than slowing it, so two arms swept together stay in step."""
        self.send_sweep(self.plan_sweep(waypoints, leg_time))

    def plan_sweep(self, waypoints: list[np.ndarray], leg_time: float):
        """The checked motion of ``sweep``, not sent: arms moving together are all checked first."""
        return self.gate.timed_path(self.name, self.kin, self.cfg.workspace, self.q(), waypoints, leg_time)

    def send_sweep(self, motion) -> None:
        self.gate.send(motion, self._send_stream)

    def hold(self, seconds: float) -> None:
        if self.gate.execute:
            time.sleep(seconds)  # the controller holds the arm where it stands
