"""Collisions of executed motions, from the simulator's own contacts (not the planner's model).

A planner checks its collision model (dlo/planning/scene.py: convex hulls, the cable as capsules
along an estimated shape); what the arm really touches on the way is another matter: the cable
where it truly lies, the meshes themselves. ``ContactWatch`` looks at pybullet's contact points of
the watched robots after every physics step and keeps those that are not part of the task: a
robot's base resting on the bench, and a gripper's fingers on the cable while that gripper is
grasping or holding it (the ``grasping`` set, changed by the stage as its phases go). Anything else
a link touches — another robot, the bench, the board, a clip, the bin, the cable with any other
link, or with the fingers while they are only passing by — is a collision.

Contact points within pybullet's breaking threshold but still apart (distance > 0) are not
contacts; a point counts once the surfaces touch or overlap.
"""

from __future__ import annotations

import dataclasses

FINGER_LINKS = ("left_finger", "right_finger")


@dataclasses.dataclass
class Collision:
    phase: str
    robot: str
    link: str
    other: str
    first_t: float  # s since the watch began
    steps: int  # physics steps in contact
    depth: float  # deepest overlap, m
    force: float  # largest normal force, N

    def describe(self) -> str:
        return (f"{self.robot}/{self.link} touched {self.other} during {self.phase} at t = {self.first_t:.2f} s "
                f"({1000 * self.depth:.1f} mm deep, {self.force:.1f} N)")


class ContactWatch:
    def __init__(self, cell, robots: list[str]):
        self.cell, self.p, self.kw = cell, cell.p, cell._kw
        self.robots = {cell.robot_ids[r]: r for r in robots}
        self.links = {body: self._link_names(body) for body in self.robots}
        self.fixed = {body: self._fixed_links(body) for body in self.robots}
        self.names: dict[int, str] = {b: f"cable {c}" for b, c in cell.body_to_cable().items()}
        self.names.update({b: name for name, b in cell.static_ids.items()})
        self.names.update({b: name for name, b in cell.robot_ids.items()})
        self.cable_bodies = set(cell.body_to_cable())
        self.bench = cell.static_ids.get("bench")
        self.phase = "idle"
        self.grasping: set[str] = set()
        self.letting_go: set[str] = set()
        self.steps = 0
        self.found: dict[tuple, Collision] = {}
        cell.after_step.append(self.check)

    def _link_names(self, body: int) -> dict[int, str]:
        names = {-1: self.p.getBodyInfo(body, **self.kw)[0].decode()}
        for j in range(self.p.getNumJoints(body, **self.kw)):
            names[j] = self.p.getJointInfo(body, j, **self.kw)[12].decode()
        return names

    def _fixed_links(self, body: int) -> set[int]:
        """Links rigidly attached to the base (the base and what is welded to it)."""
        fixed = {-1}
        for j in range(self.p.getNumJoints(body, **self.kw)):
            info = self.p.getJointInfo(body, j, **self.kw)
            if info[2] == self.p.JOINT_FIXED and info[16] in fixed:
                fixed.add(j)
        return fixed

    def _allowed(self, robot: str, body: int, link: int, link_name: str, other: int) -> bool:
        if link in self.fixed[body] and other == self.bench:
            return True  # the base stands on the bench
        if other not in self.cable_bodies:
            return False
        if robot in self.letting_go:
            return link_name in FINGER_LINKS or link_name == "gripper_body"
        return link_name in FINGER_LINKS and robot in self.grasping

    def check(self) -> None:
        dt = self.cell.world.sim.timestep
        for body, robot in self.robots.items():
            for c in self.p.getContactPoints(bodyA=body, **self.kw):
                other, link, distance, force = c[2], c[3], c[8], c[9]
                if distance > 0 or other == body:
                    continue
                name = self.links[body].get(link, str(link))
                if self._allowed(robot, body, link, name, other):
                    continue
                key = (self.phase, robot, name, self.names.get(other, f"body {other}"))
                hit = self.found.get(key)
                if hit is None:
                    hit = self.found[key] = Collision(*key, first_t=round(self.steps * dt, 4), steps=0, depth=0.0,
                                                      force=0.0)
                hit.steps += 1
                hit.depth = max(hit.depth, -distance)
                hit.force = max(hit.force, force)
        self.steps += 1

    def collisions(self) -> list[Collision]:
        return sorted(self.found.values(), key=lambda c: c.first_t)
