"""Ground truth of a simulated frame: per-pixel cable ids, visibility, centrelines, the top layer."""

from __future__ import annotations

import numpy as np

from dlo.geometry import project, resample
from dlo.schema import World

SAMPLE_SPACING = 0.005


def out_of_bin(bin_spec, centrelines: list[np.ndarray]) -> list[int]:
    """Which of the centrelines (indices) have less than half their length inside the bin (below
    its rim, within its walls): on the table, on the bench beside it, or hanging from a gripper."""
    return [i for i, nodes in enumerate(centrelines) if bin_spec.inside(nodes).mean() < 0.5]


def sample_centrelines(nodes: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    pts, owner = [np.zeros((0, 3))], [np.zeros(0, np.int32)]
    for index, n in enumerate(nodes):
        s = resample(n, SAMPLE_SPACING)
        pts.append(s)
        owner.append(np.full(len(s), index, np.int32))
    return np.concatenate(pts), np.concatenate(owner)


def covered_by(world: World, points: np.ndarray, owner: np.ndarray) -> np.ndarray:
    """C x C: [i, j] when some part of cable j lies on cable i: higher, with their footprints
    seen from above overlapping by a fifth of their width or more (axes closer than
    0.8 (r_i + r_j) in XY). Two cables touching side by side (axes r_i + r_j apart) do not cover
    each other whatever their heights; one resting in the groove between two others covers both."""
    from scipy.spatial import cKDTree

    C = len(world.cables)
    radius = np.array([c.radius for c in world.cables])
    out = np.zeros((C, C), bool)
    if len(points) == 0:
        return out
    tree = cKDTree(points[:, :2])
    pairs = tree.query_pairs(2 * radius.max(), output_type="ndarray")
    if len(pairs) == 0:
        return out
    a, b = pairs[:, 0], pairs[:, 1]
    i, j = owner[a], owner[b]
    close = np.linalg.norm(points[a, :2] - points[b, :2], axis=1) < 0.8 * (radius[i] + radius[j])
    keep = (i != j) & close
    a, b, i, j = a[keep], b[keep], i[keep], j[keep]
    b_above = points[b, 2] > points[a, 2]
    out[i[b_above], j[b_above]] = True
    a_above = points[a, 2] > points[b, 2]
    out[j[a_above], i[a_above]] = True
    return out


def visible_samples(
    points: np.ndarray, owner: np.ndarray, radius: np.ndarray, K: np.ndarray, T_world_camera: np.ndarray,
    depth_true: np.ndarray, tolerance: float = 0.001,
) -> tuple[np.ndarray, np.ndarray]:
    """Which centreline samples the camera sees (their top surface is the nearest surface), and their pixels.

    A sample counts as visible when the noise-free depth at its pixel matches the depth of the
    cable's surface point facing the camera to within ``tolerance`` (1 mm: less than the depth
    step from one cable to a neighbour lying against it): visibility is decided by geometry alone,
    so it can be checked against the segmentation buffer.
    """
    cam_centre = T_world_camera[:3, 3]
    towards = cam_centre - points
    towards /= np.linalg.norm(towards, axis=1, keepdims=True)
    surface = points + towards * radius[owner][:, None]
    uv, z = project(K, T_world_camera, surface)
    H, W = depth_true.shape
    front = z > 0
    u = np.where(front, np.round(uv[:, 0]), -1).astype(int)
    v = np.where(front, np.round(uv[:, 1]), -1).astype(int)
    inside = (z > 0) & (u >= 0) & (u < W) & (v >= 0) & (v < H)
    vis = np.zeros(len(points), bool)
    idx = np.flatnonzero(inside)
    d = depth_true[v[idx], u[idx]]
    vis[idx] = np.isfinite(d) & (np.abs(d - z[idx]) < tolerance)
    return vis, np.column_stack([u, v])
