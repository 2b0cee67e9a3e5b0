"""The one gate every outgoing motion of the real cell passes through.

A driver turns a request (joint waypoints, a straight line, a jaw opening) into a
``PlannedMotion`` with one of the ``Gate`` checks, then hands it to ``Gate.send`` together with
the function that talks to the robot. The checks run first and refuse (``Refused``, exit 2)
before anything reaches a vendor API:

* every waypoint inside the robot model's joint limits, less ``joint_margin``;
* the TCP inside the workspace box all along each joint-space leg, sampled every
  ``check_step`` rad of joint distance (the robots interpolate linearly in joint space between
  waypoints: UR moveJ with zero blend; servoJ between the dense IK points of a line);
* the joints of a straight line moving at most ``max_line_step`` between its IK points;
* the speed that would be sent (asked x ``speed_scale``) within the configured maximum, and
  that maximum within the model's rated joint speed;
* a jaw opening within the stroke, force and speed within the gripper's range.

``send`` calls the driver's function with the checked motion (the values it sends are the ones
checked, never the raw request) only when the gate was made with ``execute=True``; otherwise it
prints the motion and returns None. A driver creates its vendor control handle inside that
function, so without ``--execute`` no command channel is even opened.

In a dry run the gate keeps what each robot was last commanded (joint angles, jaw opening): the
arms plan their next motion from there (dlo/real/arm.py), and ``reading`` stops the stage
(``DryRun``, exit 3) before any reading of the world that would depend on a motion not sent.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable, TypeVar

import numpy as np

from dlo.errors import DryRun, InputError
from dlo.real.config import Box, SafetyConfig

R = TypeVar("R")

LINE_END_TOLERANCE = (0.001, 0.01)  # m, rad: the IK waypoints of a line must end at its target
CLOSING = 0.001  # m: a jaw command to this opening or less closes on whatever is there (a grasp)


class Refused(InputError):
    """A motion the safety checks refuse: nothing was sent."""


@dataclasses.dataclass
class PlannedMotion:
    robot: str
    kind: str  # "joints", "line", "timed", "gripper", "gripper-activation"
    start: np.ndarray | None = None  # joint angles the motion starts from, rad
    waypoints: np.ndarray | None = None  # K x n joint angles, rad (the start not included)
    tcp: np.ndarray | None = None  # K x 3 TCP positions at the waypoints, world, m
    joint_speed: float = 0.0  # leading joint, rad/s, as sent
    acceleration: float = 0.0  # rad/s^2
    tcp_speed: float = 0.0  # m/s, as sent (lines)
    leg_times: np.ndarray | None = None  # s per leg (lines: the time each servo leg takes)
    opening: float | None = None  # m (gripper)
    gripper_speed: float | None = None  # m/s
    force: float | None = None  # N
    duration: float = 0.0  # estimate, s

    def describe(self) -> list[str]:
        if self.kind == "gripper-activation":
            return [f"{self.robot}: activate the gripper (the jaws open and close once)"]
        if self.kind == "gripper":
            return [f"{self.robot}: jaws to {1000 * self.opening:.1f} mm at {1000 * self.gripper_speed:.0f} mm/s, "
                    f"force limit {self.force:.0f} N"]
        head = (f"{self.robot}: {'joint' if self.kind == 'joints' else self.kind} motion, "
                f"{len(self.waypoints)} waypoint(s), "
                + (f"leading joint {self.joint_speed:.3f} rad/s, {self.acceleration:.2f} rad/s^2"
                   if self.kind == "joints" else f"TCP {1000 * self.tcp_speed:.0f} mm/s")
                + f", about {self.duration:.1f} s")
        lines = [head, "  start q [" + " ".join(f"{v:+.4f}" for v in self.start) + "]"]
        shown = range(len(self.waypoints)) if len(self.waypoints) <= 12 else [0, 1, len(self.waypoints) - 1]
        for i in shown:
            p = self.tcp[i]
            lines.append(f"  {i + 1:3d} q [" + " ".join(f"{v:+.4f}" for v in self.waypoints[i]) + "]"
                         f"  TCP ({p[0]:+.3f}, {p[1]:+.3f}, {p[2]:+.3f}) m")
        if len(self.waypoints) > 12:
            lines.insert(4, f"  ... {len(self.waypoints) - 3} more")
        return lines


class Gate:
    def __init__(self, execute: bool, safety: SafetyConfig, report: Callable[[str], None] = print):
        self.execute = execute
        self.safety = safety
        self.report = report
        self.planned: list[PlannedMotion] = []
        self.sent: list[PlannedMotion] = []
        self._commanded_q: dict[str, np.ndarray] = {}
        self._commanded_opening: dict[str, float] = {}

    # -- dry-run bookkeeping ---------------------------------------------------------------------

    def planned_q(self, robot: str) -> np.ndarray | None:
        """Dry run: the joint angles the robot was last commanded to (None: none yet, or executing)."""
        q = self._commanded_q.get(robot)
        return None if q is None else q.copy()

    def planned_opening(self, robot: str) -> float | None:
        """Dry run: the jaw opening last commanded (None: none yet, or executing). A command to
        close fully is a grasp: where the jaws stop depends on what lies between them, so reading
        the opening after one stops the dry run."""
        opening = self._commanded_opening.get(robot)
        if opening is not None and opening <= CLOSING:
            self.reading(f"the {robot}'s jaw opening after closing on what lies between them")
        return opening

    def reading(self, what: str) -> None:
        """Before a reading of the world: in a dry run that has printed motions, stop here."""
        if not self.execute and self.planned:
            raise DryRun(f"dry run: stopped before {what}, which depends on the {len(self.planned)} motion(s) "
                         "printed above; nothing was sent and nothing is written (add --execute to run it)")

    # -- checks --------------------------------------------------------------------------------

    def _joints(self, robot: str, kin, q_now, waypoints) -> tuple[np.ndarray, np.ndarray]:
        start = np.asarray(q_now, float)
        try:
            W = np.atleast_2d(np.asarray(waypoints, float))
        except (TypeError, ValueError):
            raise Refused(f"{robot}: waypoints are not numbers") from None
        if W.size == 0:
            raise Refused(f"{robot}: no waypoints")
        if start.shape != (kin.n,) or W.shape[1] != kin.n:
            raise Refused(f"{robot}: expected {kin.n} joint values per configuration, got "
                          f"{start.shape[-1] if start.ndim else 1} (start) and {W.shape[1]} (waypoints)")
        if not (np.all(np.isfinite(W)) and np.all(np.isfinite(start))):
            raise Refused(f"{robot}: a joint value is not finite")
        m = self.safety.joint_margin
        lo, hi = kin.lower + m, kin.upper - m
        for i, q in enumerate(W):
            bad = np.flatnonzero((q < lo) | (q > hi))
            if len(bad):
                j = int(bad[0])
                raise Refused(f"{robot}: waypoint {i + 1}: joint {j + 1} at {q[j]:+.4f} rad lies outside its "
                              f"limits [{lo[j]:+.4f}, {hi[j]:+.4f}] (model limits less {m} rad)")
        return start, W

    def _workspace(self, robot: str, kin, box: Box, start: np.ndarray, W: np.ndarray) -> np.ndarray:
        step = self.safety.check_step
        q = start
        for i, target in enumerate(W):
            n = max(1, int(math.ceil(float(np.max(np.abs(target - q))) / step)))
            for s in np.linspace(0.0, 1.0, n + 1)[1:]:
                p = kin.fk(q + s * (target - q))[:3, 3]
                if not box.contains(p):
                    where = "at" if s == 1.0 else f"{100 * s:.0f} % of the way to"
                    raise Refused(f"{robot}: TCP ({p[0]:+.3f}, {p[1]:+.3f}, {p[2]:+.3f}) m {where} waypoint {i + 1} "
                                  f"leaves the workspace box {tuple(box.lower)} - {tuple(box.upper)}")
            q = target
        return np.array([kin.fk(w)[:3, 3] for w in W])

    def _rated(self, robot: str, kin) -> float:
        rated = float(np.min(kin.model.velocityLimit))
        if self.safety.max_joint_speed > rated:
            raise Refused(f"{robot}: safety.max_joint_speed {self.safety.max_joint_speed} rad/s exceeds the "
                          f"slowest joint's rated {rated:.3f} rad/s")
        return rated

    def _scaled(self, robot: str, what: str, asked: float, unit: str, limit_name: str, limit: float) -> float:
        """The speed that would be sent (asked x speed_scale), refused unless positive and within its limit."""
        if not (asked > 0 and math.isfinite(asked)):
            raise Refused(f"{robot}: {what} must be positive, got {asked}")
        sent = asked * self.safety.speed_scale
        if sent > limit:
            raise Refused(f"{robot}: {what} {asked:.3f} {unit} x speed_scale {self.safety.speed_scale} = "
                          f"{sent:.3f} {unit} exceeds safety.{limit_name} {limit}")
        return sent

    def _dense(self, robot: str, start: np.ndarray, W: np.ndarray, label: str, why: str = "") -> np.ndarray:
        """Each joint's change per leg (K x n), refused where one exceeds ``max_line_step``: dense
        waypoints are streamed leg by leg, and a big leg would leave the checked path."""
        steps = np.abs(np.diff(np.vstack([start, W]), axis=0))
        max_step = self.safety.max_line_step
        if np.max(steps) > max_step:
            i = int(np.argmax(np.max(steps, axis=1)))
            raise Refused(f"{robot}: {label} {i + 1} is {np.max(steps[i]):.3f} rad from the one before "
                          f"(at most {max_step}){why}")
        return steps

    def joint_path(self, robot: str, kin, box: Box, q_now, waypoints, speed: float) -> PlannedMotion:
        """Joint waypoints from ``q_now``, straight in joint space, the leading joint at ``speed`` x scale."""
        self._rated(robot, kin)
        start, W = self._joints(robot, kin, q_now, waypoints)
        sent = self._scaled(robot, "joint speed", speed, "rad/s", "max_joint_speed", self.safety.max_joint_speed)
        tcp = self._workspace(robot, kin, box, start, W)
        acc = self.safety.joint_acceleration
        legs = np.max(np.abs(np.diff(np.vstack([start, W]), axis=0)), axis=1)
        duration = float(np.sum(legs / sent) + len(W) * sent / acc)  # cruise + one ramp up and down per leg
        return PlannedMotion(robot, "joints", start, W, tcp, joint_speed=sent, acceleration=acc, duration=duration)

    def line_path(self, robot: str, kin, box: Box, q_now, waypoints, T_target, tcp_speed: float) -> PlannedMotion:
        """Dense IK waypoints of a straight TCP line, timed so that neither the TCP speed nor any
        joint speed exceeds its limit."""
        self._rated(robot, kin)
        start, W = self._joints(robot, kin, q_now, waypoints)
        sent = self._scaled(robot, "TCP speed", tcp_speed, "m/s", "max_tcp_speed", self.safety.max_tcp_speed)
        steps = self._dense(robot, start, W, "line waypoint", ": not a straight line")
        T_end = kin.fk(W[-1])
        T_target = np.asarray(T_target, float)
        dp = float(np.linalg.norm(T_end[:3, 3] - T_target[:3, 3]))
        dr = float(np.arccos(np.clip((np.trace(T_end[:3, :3].T @ T_target[:3, :3]) - 1) / 2, -1, 1)))
        if dp > LINE_END_TOLERANCE[0] or dr > LINE_END_TOLERANCE[1]:
            raise Refused(f"{robot}: the line's IK waypoints end {1000 * dp:.1f} mm / {dr:.3f} rad from its target")
        tcp = self._workspace(robot, kin, box, start, W)
        path = np.vstack([kin.fk(start)[:3, 3], tcp])
        lengths = np.linalg.norm(np.diff(path, axis=0), axis=1)
        leg_times = np.maximum(lengths / sent, np.max(steps, axis=1) / self.safety.max_joint_speed)
        return PlannedMotion(robot, "line", start, W, tcp, tcp_speed=sent, leg_times=leg_times,
                             duration=float(np.sum(leg_times)))

    def timed_path(self, robot: str, kin, box: Box, q_now, waypoints, leg_time: float) -> PlannedMotion:
        """Dense joint waypoints, each leg ``leg_time`` s asked (/ speed_scale sent): a swing, or one
        of two arms moving together along one cable. A leg that would exceed a joint or TCP speed
        limit is refused, never slowed alone: slowed, one arm would fall out of step with the other."""
        self._rated(robot, kin)
        start, W = self._joints(robot, kin, q_now, waypoints)
        if not (leg_time > 0 and math.isfinite(leg_time)):
            raise Refused(f"{robot}: time per leg must be positive, got {leg_time}")
        steps = self._dense(robot, start, W, "waypoint")
        tcp = self._workspace(robot, kin, box, start, W)
        sent = leg_time / self.safety.speed_scale
        lengths = np.linalg.norm(np.diff(np.vstack([kin.fk(start)[:3, 3], tcp]), axis=0), axis=1)
        joint_speed, tcp_speed = float(np.max(steps) / sent), float(np.max(lengths) / sent)
        if joint_speed > self.safety.max_joint_speed:
            raise Refused(f"{robot}: a leg of {np.max(steps):.3f} rad in {sent:.3f} s is {joint_speed:.3f} rad/s, "
                          f"above safety.max_joint_speed {self.safety.max_joint_speed}")
        if tcp_speed > self.safety.max_tcp_speed:
            raise Refused(f"{robot}: a leg of {1000 * np.max(lengths):.1f} mm in {sent:.3f} s is {tcp_speed:.3f} m/s, "
                          f"above safety.max_tcp_speed {self.safety.max_tcp_speed}")
        leg_times = np.full(len(W), sent)
        return PlannedMotion(robot, "timed", start, W, tcp, joint_speed=joint_speed, tcp_speed=tcp_speed,
                             leg_times=leg_times, duration=float(np.sum(leg_times)))

    def gripper(self, robot: str, opening: float, stroke: float, speed: float, speed_range: tuple[float, float],
                force: float, force_limit: float, force_range: tuple[float, float]) -> PlannedMotion:
        if not (math.isfinite(opening) and 0.0 <= opening <= stroke):
            raise Refused(f"{robot}: jaw opening {opening} m outside the stroke [0, {stroke}]")
        if not speed_range[0] <= speed <= speed_range[1]:
            raise Refused(f"{robot}: jaw speed {speed} m/s outside the gripper's {speed_range[0]}-{speed_range[1]}")
        if force > force_limit:
            raise Refused(f"{robot}: grip force {force} N exceeds the world's force limit {force_limit} N")
        if not force_range[0] <= force <= force_range[1]:
            raise Refused(f"{robot}: grip force {force} N outside the gripper's {force_range[0]}-{force_range[1]} N")
        return PlannedMotion(robot, "gripper", opening=float(opening), gripper_speed=float(speed), force=float(force))

    def gripper_activation(self, robot: str) -> PlannedMotion:
        return PlannedMotion(robot, "gripper-activation")

    # -- sending -------------------------------------------------------------------------------

    def send(self, motion: PlannedMotion, sender: Callable[[PlannedMotion], R]) -> R | None:
        """Send a checked motion with ``sender`` (execute), or print it (dry run)."""
        self.planned.append(motion)
        lines = motion.describe()
        if not self.execute:
            for line in lines:
                self.report(line)
            self.report("  not sent: dry run (add --execute to move the robot)")
            if motion.waypoints is not None:
                self._commanded_q[motion.robot] = np.array(motion.waypoints[-1], float)
            if motion.kind == "gripper":
                self._commanded_opening[motion.robot] = float(motion.opening)
            return None
        for line in lines:
            self.report(line)
        self.report("  sending")
        self.sent.append(motion)
        return sender(motion)
