"""The handling robot in the simulated cell: joint trajectories, the gripper, the wrist F/T sensor.

* **Arm.** Joint-space trajectories (a smooth cosine profile between waypoints, the slowest
  joint at ``joint_speed``) tracked by pybullet's position motors, one target per physics step;
  Cartesian straight lines (descend, lift) are IK waypoints every few millimetres.
* **Gripper.** Two prismatic fingers driven closed with the gripper's force limit and speed;
  the jaw opening is read from the finger joints. Closing stops when the fingers stop moving
  (on the cable) or meet. Nothing glues the cable to the fingers: a grasp holds by friction
  (finger pads mu = 1.0, dlo/sim/cell.py), so a poor one slips and a cable can drop.
* **F/T sensor.** pybullet's joint reaction wrench across the sensor joint (between the flange
  and the sensor), in the sensor's frame, plus white noise of the Bota SensONE class
  (``FT_NOISE``: 0.05 N, 0.002 N m per sample); a measurement averages ``samples`` physics steps.
"""

from __future__ import annotations

import numpy as np

FT_NOISE = (0.05, 0.002)  # N, N m: one standard deviation per sample
class SimArm:
    def __init__(self, cell, robot: str, kinematics, rng: np.random.Generator,
                 joint_speed: float = 1.2, linear_speed: float = 0.25):
        self.cell, self.p, self.kw = cell, cell.p, cell._kw
        self.name = robot
        self.body = cell.robot_ids[robot]
        self.joints = cell.arm_joints(robot)
        self.spec = cell.world.robot(robot)
        self.fingers = [cell.joint_index(robot, "left_finger_joint"), cell.joint_index(robot, "right_finger_joint")]
        self.ft_joint = cell.joint_index(robot, "ft_sensor_joint") if self.spec.ft_sensor else None
        self.kin = kinematics
        self.rng = rng
        self.joint_speed, self.linear_speed = joint_speed, linear_speed
        self.steps = 0
        self.finger_target = cell.gripper_command.get(robot, self.opening()) / 2

    # -- reading --------------------------------------------------------------------------------

    def q(self) -> np.ndarray:
        return np.array([self.p.getJointState(self.body, j, **self.kw)[0] for j in self.joints])

    def opening(self) -> float:
        return float(sum(self.p.getJointState(self.body, j, **self.kw)[0] for j in self.fingers))

    def tcp(self) -> np.ndarray:
        return self.kin.fk(self.q())

    def elapsed(self) -> float:
        """Simulated seconds this arm has stepped the cell: the time stamp of a stage's log entries."""
        return self.steps * self.cell.world.sim.timestep

    def joint_torques(self) -> np.ndarray:
        """The torques the joint motors apply now, N m (a Panda's joint torque sensors)."""
        return np.array([self.p.getJointState(self.body, j, **self.kw)[3] for j in self.joints])

    def external_wrench(self, samples: int = 24) -> np.ndarray:
        """The wrench on the TCP from outside (world frame: N, then N m about the TCP), estimated as
        a Panda does without a wrist sensor: the joint torques beyond gravity mapped through the
        Jacobian, averaged over ``samples`` steps. It holds what the model does not: a held cable's
        weight and its moment, and the servos' offsets. Returns (6,)."""
        acc = np.zeros(6)
        for _ in range(samples):
            self._step()
            q = self.q()
            tau = self.joint_torques() - self.kin.gravity(q)
            acc += np.linalg.lstsq(self.kin.jacobian(q).T, -tau, rcond=None)[0]
        return acc / samples

    def external_force(self, tare: np.ndarray, samples: int = 24) -> np.ndarray:
        """``external_wrench``'s force less ``tare`` (the same estimate taken before contact). Returns F (3,)."""
        return self.external_wrench(samples)[:3] - np.asarray(tare, float)

    def wrench(self, samples: int = 60) -> np.ndarray:
        """Mean wrench over ``samples`` steps (the arm holding still), sensor frame, with noise."""
        if self.ft_joint is None:
            raise RuntimeError(f"{self.name} has no F/T sensor")
        acc = np.zeros(6)
        for _ in range(samples):
            self._step()
            acc += np.array(self.p.getJointState(self.body, self.ft_joint, **self.kw)[2])
        noise = np.concatenate([self.rng.normal(0, FT_NOISE[0], 3), self.rng.normal(0, FT_NOISE[1], 3)])
        return acc / samples + noise / np.sqrt(samples)

    # -- acting ---------------------------------------------------------------------------------

    def _step(self) -> None:
        self.cell.command_gripper(self.name, 2 * self.finger_target)
        self.cell.step()
        self.steps += 1

    def _command(self, q) -> None:
        self.q_cmd = np.asarray(q, float)
        self.p.setJointMotorControlArray(self.body, self.joints, self.p.POSITION_CONTROL, targetPositions=list(q),
                                         forces=[800.0] * len(self.joints), positionGains=[0.3] * len(self.joints),
                                         **self.kw)

    def follow(self, waypoints: list[np.ndarray], speed: float | None = None) -> None:
        """Track joint waypoints in turn, each leg with a cosine time profile: it starts and ends at
        rest, its fastest joint at ``speed`` on average and pi/2 of it at the leg's middle."""
        dt = self.cell.world.sim.timestep
        speed = speed or self.joint_speed
        q = self.q()
        for target in waypoints:
            target = np.asarray(target, float)
            span = float(np.max(np.abs(target - q)))
            n = max(2, int(np.ceil(span / speed / dt)))
            for k in range(1, n + 1):
                s = 0.5 - 0.5 * np.cos(np.pi * k / n)
                self._command(q + s * (target - q))
                self._step()
            q = target
        for _ in range(24):  # let the motors catch up with the last target
            self._step()

    def move_to(self, q) -> None:
        self.follow([np.asarray(q, float)])

    def line_to(self, T_target, q_solution: list[np.ndarray]) -> None:
        """Straight TCP line along precomputed IK waypoints (see ``line_waypoints``)."""
        dt = self.cell.world.sim.timestep
        start = self.tcp()[:3, 3]
        length = float(np.linalg.norm(np.asarray(T_target)[:3, 3] - start))
        steps = max(2, int(np.ceil(length / self.linear_speed / dt)))
        self.track(q_solution, max(1, steps // max(len(q_solution), 1)))
        for _ in range(24):
            self._step()

    def track(self, waypoints: list[np.ndarray], steps_per_leg: int) -> None:
        """Dense joint waypoints, linearly interpolated, a fixed number of physics steps each."""
        q = self.q()
        for target in waypoints:
            for k in range(1, steps_per_leg + 1):
                self._command(q + k / steps_per_leg * (target - q))
                self._step()
            q = target

    def line_waypoints(self, T_target, spacing: float = 0.005) -> list[np.ndarray] | None:
        """IK along the straight line from the present TCP to ``T_target`` (``Arm.line_waypoints``)."""
        return self.kin.line_waypoints(self.q(), T_target, spacing)

    def grip(self, opening: float, max_time: float = 1.5) -> float:
        """Drive the jaws towards ``opening`` (m) under the force limit; returns the opening
        reached: where the fingers stopped on something, or the target."""
        dt = self.cell.world.sim.timestep
        self.finger_target = max(0.0, min(opening, self.spec.gripper.stroke)) / 2
        self._command(getattr(self, "q_cmd", self.q()))
        last, still = self.opening(), 0
        for _ in range(int(max_time / dt)):
            self._step()
            now = self.opening()
            still = still + 1 if abs(now - last) < 2e-5 else 0
            last = now
            if still >= 12 or abs(now - 2 * self.finger_target) < 2e-4:
                break
        return self.opening()

    def wait_still(self, max_time: float, motion: float, window: float = 0.5,
                   damping: tuple[float, float] | None = None) -> float:
        """Hold until no cable node moves more than ``motion`` (m) in ``window`` s, at most
        ``max_time`` s; returns the time waited. ``damping`` (linear, angular) damps the cables
        harder meanwhile, then the world's values return: the same rest as waiting out the
        simulated cable's lightly damped swing, sooner — if not so hard that it creeps there
        (overdamped, a cable at angular damping 3 still crept 4 mm/s towards its rest)."""
        sim = self.cell.world.sim
        if damping is not None:
            self.cell.set_cable_damping(*damping)
        waited = 0.0
        try:
            before = self.cell.cable_nodes()
            while waited < max_time:
                self.hold(window)
                waited += window
                now = self.cell.cable_nodes()
                if max(float(np.linalg.norm(a - b, axis=1).max()) for a, b in zip(now, before)) < motion:
                    break
                before = now
        finally:
            if damping is not None:
                self.cell.set_cable_damping(sim.linear_damping, sim.angular_damping)
        return waited

    def sweep(self, waypoints: list[np.ndarray], leg_time: float) -> None:
        """Dense joint waypoints, ``leg_time`` s each (a swing that is no straight line)."""
        self.track(waypoints, max(1, int(round(leg_time / self.cell.world.sim.timestep))))

    def hold(self, seconds: float) -> None:
        self._command(getattr(self, "q_cmd", self.q()))
        for _ in range(int(seconds / self.cell.world.sim.timestep)):
            self._step()


def move_together(arms: list[SimArm], paths: list[list[np.ndarray]], steps_per_leg: int) -> None:
    """Several arms along joint paths of equal length at once (a dual-arm motion: both hold one
    cable), each leg linearly interpolated over ``steps_per_leg`` physics steps."""
    if len({len(p) for p in paths}) != 1:
        raise ValueError("the arms' paths differ in length")
    starts = [a.q() for a in arms]
    for leg in range(len(paths[0])):
        for k in range(1, steps_per_leg + 1):
            for arm, q0, path in zip(arms, starts, paths):
                arm._command(q0 + k / steps_per_leg * (np.asarray(path[leg]) - q0))
            for arm in arms[1:]:
                arm.cell.command_gripper(arm.name, 2 * arm.finger_target)
                arm.steps += 1
            arms[0]._step()
        starts = [np.asarray(path[leg], float) for path in paths]
