"""What the cell's calibration (the world, not the truth) says about a camera's image: where the
bin's floor lies in it. Simulated and real captures both attach it to their frames."""

from __future__ import annotations

import numpy as np

from dlo.schema import World


def bin_floor(world: World) -> np.ndarray:
    """The bin's inner floor outline in the world (4 x 3, counter-clockwise seen from above)."""
    L, W, _ = world.bin.inner_size
    cx, cy = world.bin.centre
    return np.array([[cx + sx * L / 2, cy + sy * W / 2, world.bin.floor_z]
                     for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))])


def bin_floor_polygon(world: World, intr, T_world_camera: np.ndarray) -> list[list[float]]:
    """The bin's inner floor outline in the image, from the cell's calibration (not the truth).
    At floor height the polygon leaves out the inner wall faces, which perspective shows."""
    from dlo.geometry import project

    uv, z = project(intr.matrix(), T_world_camera, bin_floor(world))
    return [] if np.any(z <= 0) else uv.round(2).tolist()


def level_on_plane(frame, footprint: np.ndarray, plane_z: float, *, window: float = 0.04,
                   inlier: float = 0.005, min_points: int = 500):
    """The frame with its camera pose refined on a horizontal plane of known height that it sees
    (a board, a table): the points over ``footprint`` (a convex outline in XY, world) within
    ``window`` of ``plane_z`` are fitted with a plane (least squares, then again on the points
    within ``inlier`` of the first fit), and the pose is turned and lifted so that the plane lies
    level at ``plane_z``. This removes a calibration's tilt and height error (the two rotations
    about horizontal axes and the vertical offset), not its error along the plane. The frame
    unchanged, and None, where too few points lie on the plane; else (frame, its tilt in rad,
    its lift in m)."""
    import dataclasses

    from dlo.geometry import ConvexPolygon, pixel_points

    T = np.asarray(frame.T_world_camera, float)
    pts = pixel_points(frame.depth, frame.intrinsics, T).reshape(-1, 3)
    pts = pts[np.isfinite(pts[:, 2])]
    pts = pts[(np.abs(pts[:, 2] - plane_z) < window) & ConvexPolygon(footprint).inside_each(pts[:, :2])]
    if len(pts) < min_points:
        return frame, None
    keep = np.ones(len(pts), bool)
    for _ in range(2):
        A = np.column_stack([pts[keep, 0], pts[keep, 1], np.ones(keep.sum())])
        (a, b, c), *_ = np.linalg.lstsq(A, pts[keep, 2], rcond=None)
        keep = np.abs(pts[:, 0] * a + pts[:, 1] * b + c - pts[:, 2]) < inlier
        if keep.sum() < min_points:
            return frame, None
    centre = pts[keep].mean(0)
    centre[2] = a * centre[0] + b * centre[1] + c
    normal = np.array([-a, -b, 1.0]) / np.linalg.norm([-a, -b, 1.0])
    axis = np.cross(normal, [0.0, 0.0, 1.0])
    angle = float(np.arcsin(min(np.linalg.norm(axis), 1.0)))
    R = np.eye(3)
    if angle > 1e-9:
        k = axis / np.linalg.norm(axis)
        Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        R = np.eye(3) + np.sin(angle) * Kx + (1 - np.cos(angle)) * Kx @ Kx
    fix = np.eye(4)
    fix[:3, :3] = R
    fix[:3, 3] = centre - R @ centre + [0.0, 0.0, plane_z - centre[2]]
    refined = dataclasses.replace(frame, T_world_camera=(fix @ T).round(12).tolist())
    return refined, (angle, float(plane_z - centre[2]))


def shift_onto_tops(frame, tops: list[tuple[np.ndarray, float, np.ndarray]], *, band: float = 0.008,
                    min_points: int = 30):
    """The frame with its camera pose moved along the board so that fixtures of known pose that it
    sees come out where they stand: after ``level_on_plane`` (which cannot tell a shift along the
    plane) what is left of a calibration error is that shift and a turn about the vertical, here
    taken as the shift alone (0.3 deg at 1.3 m: ~7 mm at the view's far side, the shift ~1 cm).
    ``tops``: per fixture, a world point at the centre of its flat top face (its xy is used), the
    top's height and its half extents in xy (a box around the centre, world axes: dlo/model/clips.py
    ``top_face``); the points within ``band`` of the top's
    height inside that box grown by 2 cm are the top face seen, their centroid is where the view
    puts the face's centre (the face is seen whole from above: the centroid of what is seen is
    the face's). The frame unchanged, and None, where no fixture shows ``min_points``; else
    (frame, the shift in m, world xy, that was removed)."""
    import dataclasses

    from dlo.geometry import pixel_points

    T = np.asarray(frame.T_world_camera, float)
    pts = pixel_points(frame.depth, frame.intrinsics, T).reshape(-1, 3)
    pts = pts[np.isfinite(pts[:, 2])]
    offsets, weights = [], []
    for centre, top_z, half in tops:
        box = (np.all(np.abs(pts[:, :2] - centre[:2]) <= np.asarray(half) + 0.02, axis=1)
               & (np.abs(pts[:, 2] - top_z) <= band))
        if box.sum() >= min_points:
            offsets.append(pts[box, :2].mean(0) - centre[:2])
            weights.append(box.sum())
    if not offsets:
        return frame, None
    shift = np.average(offsets, axis=0, weights=weights)
    fix = np.eye(4)
    fix[:2, 3] = -shift
    return dataclasses.replace(frame, T_world_camera=(fix @ T).round(12).tolist()), shift
