"""The Franka Panda mounting robots and their Franka Hands with ``panda-python`` (panda_py).

Why panda-python and not franky-control: both wrap libfranka, and libfranka must match the
robot's system version. The Panda (FER, robot system 4.x) speaks libfranka 0.9.x only; 0.10 and
later are for the Franka Research 3. The PyPI wheel of franky-control 2.0.0 bundles libfranka
0.21.2 (an FR3-only build: a Panda refuses it with a version mismatch, and franky's matching
wheels are on GitHub, not PyPI), while panda-python 1.1.1's PyPI wheel bundles libfranka 0.9.2
(both checked Dec 2026, cp311 manylinux). So `pip install '.[real]'` gives a driver that talks
to the paper's Pandas.

Speed: panda-py's ``speed_factor`` scales the robot's joint velocity and acceleration limits; the
gate's leading-joint speed becomes the factor ``speed / rated``, ``rated`` the slowest joint's
rated speed in the model (2.175 rad/s). ``move_to_joint_position`` follows a time-optimal
trajectory along the joint path through the waypoints; its ``JointTrajectory`` blends nothing
(``max_deviation`` defaults to 0), so the path is the straight joint segments that the gate checked.

API used (panda-py 1.1, https://jeanelsner.github.io/panda-py/): ``Panda(hostname)``, ``Panda.q``,
``Panda.move_to_joint_position(waypoints, speed_factor)`` -> bool, ``libfranka.Gripper(hostname)``
with ``read_once().width``, ``move(width, speed)``, ``grasp(width, speed, force, epsilon_inner,
epsilon_outer)``.
"""

from __future__ import annotations


import numpy as np

from dlo.errors import ActionError
from dlo.real import vendor
from dlo.real.arm import GatedArm
from dlo.real.config import PandaConfig
from dlo.real.safety import Gate, PlannedMotion

STROKE_HAND = 0.08  # m
SPEED_HAND = (0.001, 0.1)  # m/s, both jaws together
FORCE_HAND = (1.0, 70.0)  # N continuous


class PandaPy:
    """The panda-python objects this driver uses, in one place (the tests pass a fake)."""

    def robot(self, host: str):
        return vendor("panda_py", "panda-python").Panda(host)

    def gripper(self, host: str):
        return vendor("panda_py.libfranka", "panda-python").Gripper(host)


class PandaArm(GatedArm):
    def __init__(self, spec, cfg: PandaConfig, gate: Gate, panda_py=None, kinematics=None,
                 joint_speed: float = 1.2, linear_speed: float = 0.25):
        if not cfg.host:
            raise ActionError(f"{spec.name}: no FCI address in the cell config")
        super().__init__()
        self.name, self.spec, self.cfg, self.gate = spec.name, spec, cfg, gate
        if kinematics is None:
            from dlo.model.kinematics import Arm

            kinematics = Arm.for_robot(spec)
        self.kin = kinematics
        self.panda_py = panda_py or PandaPy()
        self.rated = float(np.min(self.kin.model.velocityLimit))
        self.joint_speed, self.linear_speed = joint_speed, linear_speed
        self._robot = None
        self._gripper = None

    def _vendor_error(self, what: str, e: Exception) -> ActionError:
        return ActionError(f"{self.name}: {what} at {self.cfg.host}: {type(e).__name__}: {e}")

    @property
    def robot(self):
        if self._robot is None:
            try:
                self._robot = self.panda_py.robot(self.cfg.host)
            except ActionError:
                raise
            except Exception as e:  # libfranka's NetworkException, IncompatibleVersionException ...
                raise self._vendor_error("connecting to the robot", e) from None
        return self._robot

    @property
    def hand(self):
        if not self.cfg.gripper:
            raise ActionError(f"{self.name}: no Franka Hand in the cell config")
        if self._gripper is None:
            try:
                self._gripper = self.panda_py.gripper(self.cfg.host)
            except ActionError:
                raise
            except Exception as e:
                raise self._vendor_error("connecting to the gripper", e) from None
        return self._gripper

    # -- reading -------------------------------------------------------------------------------

    def _read_q(self) -> np.ndarray:
        q = np.asarray(self.robot.q, float).reshape(-1)
        if q.shape != (self.kin.n,):
            raise ActionError(f"{self.name}: panda-py returned {q.size} joint angles, expected {self.kin.n}")
        return q

    def has_jaws(self) -> bool:
        return bool(self.cfg.gripper)

    def _read_opening(self) -> float:
        return float(self.hand.read_once().width)

    def wrench(self, samples: int = 60) -> np.ndarray:
        raise ActionError(f"{self.name}: the cell has no F/T sensor on this Panda")

    def external_wrench(self, samples: int = 24) -> np.ndarray:
        """The wrench on the TCP from outside, world frame (N, then N m): libfranka's estimate from
        the joint torque sensors (``O_F_ext_hat_K``, base frame) averaged over ``samples`` states,
        like ``SimArm.external_wrench``."""
        self.gate.reading(f"the {self.name}'s external force")
        R = np.asarray(self.spec.T_world_base, float)[:3, :3]
        acc = np.zeros(6)
        for _ in range(samples):
            try:
                acc += np.asarray(self.robot.get_state().O_F_ext_hat_K, float)[:6]
            except Exception as e:
                raise self._vendor_error("reading the robot state", e) from None
        acc /= samples
        return np.concatenate([R @ acc[:3], R @ acc[3:]])

    def external_force(self, tare, samples: int = 24) -> np.ndarray:
        """``external_wrench``'s force less ``tare``, N."""
        return self.external_wrench(samples)[:3] - np.asarray(tare, float)

    # -- acting --------------------------------------------------------------------------------

    def follow(self, waypoints: list[np.ndarray], speed: float | None = None) -> None:
        motion = self.gate.joint_path(self.name, self.kin, self.cfg.workspace, self.q(), waypoints,
                                      speed or self.joint_speed)
        self.gate.send(motion, self._send)

    def line_to(self, T_target, q_solution: list[np.ndarray]) -> None:
        motion = self.gate.line_path(self.name, self.kin, self.cfg.workspace, self.q(), q_solution, T_target,
                                     self.linear_speed)
        self.gate.send(motion, self._send)

    def grip(self, opening: float, max_time: float = 1.5) -> float:
        g = self.spec.gripper  # the world's jaws on the hand (ViTac pads) may allow less than the hand
        stroke = min(g.stroke, STROKE_HAND) if g else STROKE_HAND
        limit = min(g.force_limit, FORCE_HAND[1]) if g else FORCE_HAND[1]
        motion = self.gate.gripper(self.name, opening, stroke, self.cfg.gripper_speed, SPEED_HAND,
                                   self.cfg.gripper_force, limit, FORCE_HAND)
        self.jaw_command = float(opening)
        reached = self.gate.send(motion, self._send_hand)
        return self.opening() if reached is None else reached

    def close(self) -> None:
        self._robot = self._gripper = None  # libfranka disconnects when its objects go

    # -- senders -------------------------------------------------------------------------------

    def factor(self, m: PlannedMotion) -> float:
        """panda-py's speed factor for a checked motion: the leading joint's speed over
        the rated one (for a line, the fastest leg's)."""
        if m.kind in ("line", "timed"):
            steps = np.max(np.abs(np.diff(np.vstack([m.start, m.waypoints]), axis=0)), axis=1)
            speed = float(np.max(steps / m.leg_times))
        else:
            speed = m.joint_speed
        return float(min(1.0, max(0.01, speed / self.rated)))

    def _send_stream(self, m: PlannedMotion) -> None:
        self._send(m)

    def _send(self, m: PlannedMotion) -> None:
        robot = self.robot
        try:
            done = robot.move_to_joint_position([np.asarray(q, float) for q in m.waypoints], self.factor(m))
        except Exception as e:  # libfranka's ControlException / CommandException: a reflex stopped it
            raise self._vendor_error("the motion", e) from None
        if not done:
            raise ActionError(f"{self.name}: the motion ended short of its target")

    def _send_hand(self, m: PlannedMotion) -> float:
        hand = self.hand
        try:
            if m.opening < float(hand.read_once().width):
                # closing onto a cable: a grasp that succeeds wherever the jaws stop on it
                hand.grasp(m.opening, m.gripper_speed, m.force, epsilon_inner=m.opening, epsilon_outer=STROKE_HAND)
            else:
                hand.move(m.opening, m.gripper_speed)
        except Exception as e:
            raise self._vendor_error("the gripper", e) from None
        return float(hand.read_once().width)
