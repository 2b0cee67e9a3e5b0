"""Arm kinematics on the simulation's own robot descriptions (pinocchio).

The model is built from the very URDF text the simulated cell loads (dlo/model/robots.py), placed
at the robot's base pose from the world, with the gripper's finger joints locked: the forward
kinematics of the planner and of the simulation agree to numerical precision (tested).

Inverse kinematics: damped least squares on the TCP's 6D error (SE(3) log in the TCP frame),
joint limits clamped every iteration, started from the current configuration (so the solution
stays on the arm's present branch: elbow up, wrist as it is) and, if that fails, from seeded
random restarts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dlo.world import GRAVITY


@dataclass
class IkResult:
    q: np.ndarray | None
    iterations: int
    restarts: int
    position_error: float  # m
    rotation_error: float  # rad


class Arm:
    def __init__(self, urdf: str, T_world_base, n_arm: int, tcp_frame: str = "tcp"):
        import pinocchio as pin

        full = pin.buildModelFromXML(urdf)
        lock = [j for j in range(n_arm + 1, full.njoints)]  # everything after the arm: the fingers
        self.model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full
        self.data = self.model.createData()
        self.frame = self.model.getFrameId(tcp_frame)
        self.T_world_base = np.asarray(T_world_base, float)
        self.lower = np.maximum(self.model.lowerPositionLimit, -2 * np.pi)
        self.upper = np.minimum(self.model.upperPositionLimit, 2 * np.pi)
        self.n = self.model.nq

    @classmethod
    def for_robot(cls, spec) -> "Arm":
        """The arm of a robot of the world, on the URDF the simulated cell loads, placed at its base."""
        from dlo.model import robots

        return cls(robots.robot_urdf(spec), spec.T_world_base, len(spec.home), tcp_frame=robots.tcp_frame(spec))

    def fk(self, q) -> np.ndarray:
        """T_world_tcp."""
        import pinocchio as pin

        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, float))
        return self.T_world_base @ self.data.oMf[self.frame].homogeneous

    def link_poses(self, q) -> dict[str, np.ndarray]:
        """T_world_link of every link of the model at ``q`` (the fingers where the model holds them)."""
        import pinocchio as pin

        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, float))
        return {f.name: self.T_world_base @ self.data.oMf[i].homogeneous
                for i, f in enumerate(self.model.frames) if f.type == pin.FrameType.BODY}

    def jacobian(self, q) -> np.ndarray:
        """6 x n Jacobian of the TCP (linear rows first), world-aligned axes at the TCP."""
        import pinocchio as pin

        q = np.asarray(q, float)
        J = pin.computeFrameJacobian(self.model, self.data, q, self.frame, pin.LOCAL_WORLD_ALIGNED)
        R = self.T_world_base[:3, :3]
        return np.vstack([R @ J[:3], R @ J[3:]])

    def gravity(self, q) -> np.ndarray:
        """Joint torques that hold the arm (and its locked hand) against gravity, N m."""
        import pinocchio as pin

        self.model.gravity.linear = self.T_world_base[:3, :3].T @ np.array([0.0, 0.0, -GRAVITY])
        return np.array(pin.computeGeneralizedGravity(self.model, self.data, np.asarray(q, float)))

    def ik(self, T_world_target, q0, *, tol_position: float = 1e-4, tol_rotation: float = 1e-3,
           iterations: int = 300, restarts: int = 8, seed: int = 0, damping: float = 1e-3,
           max_step: float = 0.2) -> IkResult:
        import pinocchio as pin

        target = pin.SE3(np.linalg.inv(self.T_world_base) @ np.asarray(T_world_target, float))
        rng = np.random.default_rng(seed)
        starts = [np.clip(np.asarray(q0, float), self.lower, self.upper)]
        total = 0
        best = (np.inf, None, np.inf, np.inf)
        for attempt in range(restarts + 1):
            q = starts[0] if attempt == 0 else rng.uniform(self.lower, self.upper)
            for it in range(iterations):
                total += 1
                pin.framesForwardKinematics(self.model, self.data, q)
                current = self.data.oMf[self.frame]
                err = pin.log6(current.actInv(target)).vector  # in the TCP frame
                ep, er = np.linalg.norm(err[:3]), np.linalg.norm(err[3:])
                if ep < tol_position and er < tol_rotation:
                    return IkResult(self._nearest_turn(q, starts[0]), total, attempt, float(ep), float(er))
                J = pin.computeFrameJacobian(self.model, self.data, q, self.frame, pin.LOCAL)
                J = pin.Jlog6(current.actInv(target)) @ J
                dq = J.T @ np.linalg.solve(J @ J.T + damping * np.eye(6), err)
                big = np.max(np.abs(dq))
                if big > max_step:  # small steps keep the solution on the start's branch
                    dq *= max_step / big
                q = np.clip(q + dq, self.lower, self.upper)
            if ep + er < best[0]:
                best = (ep + er, q, ep, er)
        return IkResult(None, total, restarts, float(best[2]), float(best[3]))

    def line_waypoints(self, q, T_target, spacing: float = 0.005) -> list[np.ndarray] | None:
        """IK along the straight line from the TCP at ``q`` to ``T_target`` (the target's
        orientation all along), a point every ``spacing`` m, each solved from the one before (so
        the arm stays on its branch); None when some point has no solution. Simulated and real
        arms move along these."""
        q = np.asarray(q, float)
        p0, p1 = self.fk(q)[:3, 3], np.asarray(T_target)[:3, 3]
        n = max(1, int(np.ceil(np.linalg.norm(p1 - p0) / spacing)))
        out = []
        for k in range(1, n + 1):
            T = np.array(T_target, float)
            T[:3, 3] = p0 + k / n * (p1 - p0)
            r = self.ik(T, q, restarts=0)
            if r.q is None:
                return None
            q = r.q
            out.append(q)
        return out

    def _nearest_turn(self, q: np.ndarray, reference: np.ndarray) -> np.ndarray:
        """Each joint moved by whole turns to the value nearest the reference, within limits: the
        same pose, reached without a needless full turn of a wrist."""
        q = q.copy()
        for i in range(self.n):
            for turn in (-2 * np.pi, 2 * np.pi):
                alt = q[i] + turn
                if self.lower[i] <= alt <= self.upper[i] and abs(alt - reference[i]) < abs(q[i] - reference[i]):
                    q[i] = alt
        return q


def top_down_tcp(position, yaw: float) -> np.ndarray:
    """T_world_tcp for a top-down grasp: the TCP's z (the approach) pointing down, its x (the
    direction the fingers close along) across the cable, whose direction in XY is ``yaw``."""
    c, s = np.cos(yaw), np.sin(yaw)
    along = np.array([c, s, 0.0])
    z = np.array([0.0, 0.0, -1.0])
    x = np.cross(z, along)  # across the cable, horizontal
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, position
    return T
