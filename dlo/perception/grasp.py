"""Top-down grasps on a cable's shape, and whether a two-finger gripper's open fingers fit there.

The paper grasps at fraction R of the longest visible skeleton with the jaw rotated to the
tangent (Sec. III-A). A grasp there can still be impossible: another cable lying higher inside
the footprint of an open finger, or a finger that would hit the bin's wall. The check here is
the gripper-aware step beyond the paper: the two finger footprints (finger width along the cable,
finger thickness across it, one on each side at half the jaw opening) must be free of anything
higher than the target cable's top, and lie inside the bin's walls with a clearance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dlo.geometry import Intrinsics, arc_length, project, tangents


@dataclass
class Candidate:
    mask: int
    r: float
    position: np.ndarray  # 3, world
    yaw: float
    ok: bool = False
    reason: str = ""


def yaw_of(tangent: np.ndarray) -> float:
    """o_gz from a 3D tangent: its direction in the XY plane, folded into (-pi/2, pi/2] (a
    two-finger grasp is the same turned by half a turn)."""
    a = float(np.arctan2(tangent[1], tangent[0]))
    if a <= -np.pi / 2:
        a += np.pi
    elif a > np.pi / 2:
        a -= np.pi
    return a


def from_lower_end(S: np.ndarray) -> np.ndarray:
    """S ordered from its lower end (R is measured from there; see SelectGraspConfig.r)."""
    return S if S[0, 2] <= S[-1, 2] else S[::-1]


def positions(R: float, step: float, lo: float, hi: float) -> list[float]:
    """R, then R -+ step, R -+ 2 step ... within [lo, hi], nearest first."""
    out = [min(max(R, lo), hi)]
    k = 1
    while R - k * step >= lo - 1e-9 or R + k * step <= hi + 1e-9:
        out += [round(r, 6) for r in (R - k * step, R + k * step) if lo - 1e-9 <= r <= hi + 1e-9]
        k += 1
    return out


def pose_on(S: np.ndarray, r: float) -> tuple[np.ndarray, float]:
    """The point at fraction r of S's length and o_gz there."""
    s = arc_length(S)
    target = r * s[-1]
    i = int(np.clip(np.searchsorted(s, target), 1, len(S) - 1))
    w = (target - s[i - 1]) / max(s[i] - s[i - 1], 1e-12)
    p = (1 - w) * S[i - 1] + w * S[i]
    t = tangents(S)[i - 1 if w < 0.5 else i]
    return p, yaw_of(t)


def finger_rectangles(position: np.ndarray, yaw: float, opening: float, finger_width: float,
                      finger_thickness: float) -> list[np.ndarray]:
    """The two open fingers' footprints in the XY plane (2 x (4 x 2) corners)."""
    t = np.array([np.cos(yaw), np.sin(yaw)])
    n = np.array([-t[1], t[0]])
    out = []
    for side in (-1.0, 1.0):
        c = position[:2] + side * (opening / 2 + finger_thickness / 2) * n
        out.append(np.array([c + a * finger_width / 2 * t + b * finger_thickness / 2 * n
                             for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))]))
    return out


def _inside_convex(points: np.ndarray, polygon: np.ndarray, margin: float) -> bool:
    """All points at least ``margin`` inside a convex polygon (XY, either winding)."""
    P = np.asarray(polygon, float)[:, :2]
    area = 0.5 * np.sum(P[:, 0] * np.roll(P[:, 1], -1) - np.roll(P[:, 0], -1) * P[:, 1])
    sign = 1.0 if area > 0 else -1.0
    for a, b in zip(P, np.roll(P, -1, axis=0)):
        edge = b - a
        normal = sign * np.array([-edge[1], edge[0]]) / np.linalg.norm(edge)  # points inwards
        if np.any((points - a) @ normal < margin):
            return False
    return True


class FingerCheck:
    """Whether the open fingers fit at a grasp, from one depth frame (see the module docstring)."""

    def __init__(self, depth: np.ndarray, intrinsics: Intrinsics, T_world_camera, floor: list[list[float]],
                 *, opening: float, finger_width: float, finger_thickness: float, height_clearance: float,
                 blocked_fraction: float, wall_clearance: float, body_size=(0.085, 0.065), wrist_margin: float = 0.02):
        self.depth = depth
        self.K = intrinsics
        self.T = np.asarray(T_world_camera, float)
        self.floor = np.asarray(floor, float) if floor else None
        self.opening, self.width, self.thickness = opening, finger_width, finger_thickness
        self.height_clearance, self.blocked_fraction = height_clearance, blocked_fraction
        self.wall_clearance = wall_clearance
        self.body_size, self.wrist_margin = body_size, wrist_margin

    def rectangles(self, position: np.ndarray, yaw: float) -> list[np.ndarray]:
        return finger_rectangles(position, yaw, self.opening, self.width, self.thickness)

    def check(self, position: np.ndarray, yaw: float, top_z: float) -> str:
        """'' when the fingers fit, else why not."""
        import cv2

        rects = self.rectangles(position, yaw)
        if self.floor is not None:
            if not all(_inside_convex(r, self.floor, self.wall_clearance) for r in rects):
                return "bin wall"
            # the gripper's body and the wrist above it come down into the bin too
            # (two half-bodies side by side: across the jaws body_size[0], along them body_size[1])
            hull = np.vstack(finger_rectangles(position, yaw, 0.0, self.body_size[1], self.body_size[0] / 2))
            if not _inside_convex(hull, self.floor, self.wall_clearance + self.wrist_margin):
                return "bin wall (gripper body)"
        H, W = self.depth.shape
        for rect in rects:
            corners = np.column_stack([rect, np.full(4, top_z)])
            uv, z = project(self.K.matrix(), self.T, corners)
            if np.any(z <= 0):
                return "finger outside the image"
            x0, y0 = np.floor(uv.min(0)).astype(int)
            x1, y1 = np.ceil(uv.max(0)).astype(int) + 1
            if x0 < 0 or y0 < 0 or x1 > W or y1 > H:
                return "finger outside the image"
            box = np.zeros((y1 - y0, x1 - x0), np.uint8)
            cv2.fillConvexPoly(box, np.round(uv - (x0, y0)).astype(np.int32), 1)
            ys, xs = np.nonzero(box)
            d = self.depth[ys + y0, xs + x0].astype(float)
            ok = np.isfinite(d)
            if not ok.any():
                continue  # no depth, no evidence against the finger
            xs, ys, d = xs[ok] + x0, ys[ok] + y0, d[ok]
            rays = np.column_stack([(xs - self.K.cx) / self.K.fx, (ys - self.K.cy) / self.K.fy, np.ones(len(xs))])
            heights = (rays * d[:, None]) @ self.T[2, :3] + self.T[2, 3]
            if np.mean(heights > top_z + self.height_clearance) >= self.blocked_fraction:
                return "higher object under a finger"
        return ""
