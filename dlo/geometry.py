"""Poses, rotations and polylines (DESIGN.md, Conventions: SI units, z up, T_<target>_<source>)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np


@dataclass
class Intrinsics:
    """Pinhole intrinsics in pixels (pixel centres at integer coordinates) and distortion (k1 k2 p1 p2 k3)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: list[float] = dataclasses.field(default_factory=lambda: [0.0] * 5)

    @classmethod
    def centred(cls, width: int, height: int, fx: float | None = None) -> "Intrinsics":
        """Square pixels, principal point at the image centre; without ``fx``, a 60 deg
        horizontal field of view (a photo or a dataset that comes without calibration)."""
        f = fx or width / (2 * np.tan(np.radians(30)))
        return cls(width, height, f, f, (width - 1) / 2, (height - 1) / 2)

    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])


def transform(R: np.ndarray | None = None, p: np.ndarray | None = None) -> np.ndarray:
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if p is not None:
        T[:3, 3] = p
    return T


def backed_off(T: np.ndarray, distance: float) -> np.ndarray:
    """The pose ``T`` moved ``distance`` back along its own z axis: for a TCP, back out along its
    approach (a pre-grasp, a retreat)."""
    out = np.array(T, dtype=float)
    out[:3, 3] -= distance * out[:3, 2]
    return out


def apply(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4x4 transform to N x 3 points."""
    points = np.asarray(points, dtype=float)
    return points @ T[:3, :3].T + T[:3, 3]


def project(K: np.ndarray, T_world_camera: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World points (N x 3) -> pixel coordinates (N x 2, x then y, unrounded) and depth along the
    optical axis (N); points behind the camera get z <= 0 (their pixels mean nothing)."""
    pc = apply(invert(T_world_camera), points)
    z = pc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = (pc @ K.T)[:, :2] / z[:, None]
    return uv, z


def invert(T: np.ndarray) -> np.ndarray:
    R, p = T[:3, :3], T[:3, 3]
    return transform(R.T, -R.T @ p)


def rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """T_world_camera for an optical frame (x right, y down, z forward) at ``eye`` facing ``target``."""
    eye, target, up = (np.asarray(v, dtype=float) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:  # looking along `up`: pick world x as the image's right
        x = np.array([1.0, 0.0, 0.0]) - z * z[0]
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return transform(np.column_stack([x, y, z]), eye)


def is_rigid(T: np.ndarray, tol: float = 1e-6) -> bool:
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        return False
    R = T[:3, :3]
    return (
        np.allclose(R.T @ R, np.eye(3), atol=tol)
        and abs(np.linalg.det(R) - 1.0) < tol
        and np.allclose(T[3], [0, 0, 0, 1], atol=tol)
    )


def tangents(S: np.ndarray) -> np.ndarray:
    """Unit tangents of an ordered N x 3 polyline: central differences, one-sided at the ends (paper, Sec. III)."""
    S = np.asarray(S, dtype=float)
    d = np.empty_like(S)
    d[1:-1] = S[2:] - S[:-2]
    d[0] = S[1] - S[0]
    d[-1] = S[-1] - S[-2]
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def arc_length(S: np.ndarray) -> np.ndarray:
    """Cumulative arc length at each vertex, starting at 0."""
    seg = np.linalg.norm(np.diff(S, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


def smooth(S: np.ndarray, half_window: int) -> np.ndarray:
    """Moving average of an ordered polyline over +-half_window vertices. Beyond the ends the
    polyline is continued by point reflection through them, so the ends stay where they are
    and their neighbours are smoothed like the rest (a straight line is left unchanged)."""
    S = np.asarray(S, dtype=float)
    n = len(S)
    h = min(half_window, n - 1)
    if h <= 0 or n < 3:
        return S.copy()
    padded = np.vstack([2 * S[0] - S[h:0:-1], S, 2 * S[-1] - S[-2:-h - 2:-1]])
    c = np.vstack([np.zeros((1, S.shape[1])), np.cumsum(padded, 0)])
    w = 2 * h + 1
    return (c[w:] - c[:-w]) / w


def resample(S: np.ndarray, spacing: float) -> np.ndarray:
    """The polyline resampled at uniform arc-length spacing (both ends kept)."""
    s = arc_length(S)
    n = max(2, int(round(s[-1] / spacing)) + 1)
    t = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(t, s, S[:, k]) for k in range(S.shape[1])])


# Quaternions are (x, y, z, w), as pybullet and scipy use them.


def distance_to_polyline(points: np.ndarray, line: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance from each point (N x 3) to a polyline, and the index of its nearest segment."""
    a, b = line[:-1], line[1:]
    ab = b - a
    q = points[:, None, :] - a[None]
    t = np.clip(np.sum(q * ab[None], 2) / np.maximum(np.sum(ab * ab, 1), 1e-12)[None], 0, 1)
    d = np.linalg.norm(q - t[..., None] * ab[None], axis=2)
    k = d.argmin(1)
    return d[np.arange(len(points)), k], k


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions -> (..., 3, 3) rotation matrices."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_quat()


def pixel_points(depth: np.ndarray, intrinsics: Intrinsics, T_world_camera: np.ndarray) -> np.ndarray:
    """World point of every pixel (H x W x 3; NaN without depth)."""
    H, W = depth.shape
    K = intrinsics
    xs, ys = np.meshgrid(np.arange(W), np.arange(H))
    rays = np.stack([(xs - K.cx) / K.fx, (ys - K.cy) / K.fy, np.ones((H, W))], -1)
    return apply(np.asarray(T_world_camera, float), (rays * depth[..., None]).reshape(-1, 3)).reshape(H, W, 3)


class ConvexPolygon:
    """A convex polygon in the plane (either winding), its inward edge normals computed once."""

    def __init__(self, corners):
        P = np.asarray(corners, float)[:, :2]
        area = 0.5 * np.sum(P[:, 0] * np.roll(P[:, 1], -1) - np.roll(P[:, 0], -1) * P[:, 1])
        edges = np.roll(P, -1, axis=0) - P
        inward = np.sign(area or 1.0) * np.column_stack([-edges[:, 1], edges[:, 0]])
        self.starts = P
        self.normals = inward / np.linalg.norm(inward, axis=1, keepdims=True)

    def inside_each(self, points: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Per point: at least ``margin`` inside."""
        offsets = np.einsum("pk,ek->pe", np.asarray(points, float)[:, :2], self.normals) \
            - np.sum(self.starts * self.normals, axis=1)
        return np.all(offsets >= margin, axis=1)

    def inside(self, points: np.ndarray, margin: float = 0.0) -> bool:
        return bool(self.inside_each(points, margin).all())
