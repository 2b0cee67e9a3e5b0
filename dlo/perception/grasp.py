"""Top-down grasps on a cable's shape, and whether a two-finger gripper's open fingers fit there.

The paper grasps at fraction R of the longest visible skeleton with the jaw rotated to the
tangent (Sec. III-A). A grasp there can still be impossible: another cable lying higher inside
the footprint of an open finger, or a finger that would hit the bin's wall. The check here is
the gripper-aware step beyond the paper: the two finger footprints (finger width along the cable,
finger thickness across it, one on each side at half the jaw opening) must be free of anything
higher than the target cable's top, and lie inside the bin's walls with a clearance. And the gap
between the open fingers must hold nothing but the target: a cable lying beside it there, as high
as its axis, is swept in by the closing jaws and lifted with it (in Table I's bins, 10 of the 16
picks that lifted two cables had their second one in the jaws, side by side with the first).

Which cable is most accessible: the paper takes the longest visible skeleton. A long cable can
still pass under another one (a crossing, or an end buried in the pile), and lifting it drags
what lies on it along: the entanglement the pick then has to detect and undo. ``passes_under``
reads that from the same depth frame: a visible piece that ends where the surface just beyond it,
along the cable's own direction, is higher than the cable by half a diameter or more has dived
under what lies there; a mask in several pieces is a cable whose hidden stretches are covered.
select-grasp prefers the longest cable without that evidence (the longest overall where every
cable shows it), which is the paper's rule wherever the top layer has a free cable.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dlo.config import field
from dlo.geometry import ConvexPolygon, Intrinsics, arc_length, project, tangents
from dlo.world import BIN_CABLE_DIAMETER, GripperSpec


@dataclass
class SelectGraspConfig:
    r: float = field(
        0.5, "grasp position as a fraction of the visible length, measured from the shape's lower end "
        "(so that at 0.9 the grasp is near the higher, freer end and most of the cable hangs beyond it "
        "for the handover and the clips)", "Fig. 3 (full run 0.9, Sec. IV-C)")
    median_filter: int = field(15, "depth-hole filling median filter size, px", "authors' implementation")
    prune: int = field(20, "skeleton ends pruned by min(prune, n/4) points", "authors' implementation")
    spur: float = field(10.0, "skeleton branches shorter than this (px) that end freely are spurs, pruned")
    spacing: float = field(0.005, "point spacing of the shape S, m", gt=0)
    cable_diameter: float = field(BIN_CABLE_DIAMETER, "diameter of the cables, m: the axis lies a radius "
                                  "below the seen surface; depth jumps of half of it are outliers")
    r_step: float = field(0.05, "alternative grasp positions on a cable: R +- k r_step ...")
    r_range: tuple[float, float] = field((0.05, 0.95), "... within this fraction of the length", le=1, ordered=True)
    jaw_opening: float = field(0.040, "finger opening while descending, m (the 2F-85 opens up to 0.085)")
    height_clearance: float = field(
        0.004, "a finger footprint is blocked where something is higher than the target's top by this, m "
        "(above the depth noise)")
    blocked_fraction: float = field(0.05, "... on this share of the footprint's pixels or more")
    gap_margin: float = field(
        0.003, "between the open fingers, beyond the target's radius plus this (m), another cable is looked for: "
        "the closing jaws sweep in whatever lies there")
    gap_height: float = field(0.0, "... a surface higher than the target's axis by this, m ...")
    gap_fraction: float = field(
        0.25, "... on this share of the gap's pixels or more refuses the position (on 141 picks of a Table I run: "
        "9 of 16 picks that lifted two cables, 1 of 105 that lifted one; at 0.15, 10 and 7, and select-grasp's "
        "20 bins lost one top-layer grasp: one bin's free cables all refused)")
    wall_clearance: float = field(0.010, "the fingers keep this far from the bin's walls, m")
    wrist_margin: float = field(0.020, "the gripper body keeps this much more: the wrist above it is wider "
                                "(a grasp 45 mm from a wall stopped the descent 14 cm short)")
    alternatives: int = field(8, "ranked alternative grasps kept for retries")
    prefer_free: bool = field(True, "a cable seen to pass under another comes after every one that is not "
                              "(beyond the paper, which takes the longest)")
    gripper: GripperSpec = field(GripperSpec(), "finger geometry (the handling robot's gripper)")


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


def heights_at(depth: np.ndarray, intrinsics: Intrinsics, T_world_camera: np.ndarray, xs: np.ndarray,
               ys: np.ndarray) -> np.ndarray:
    """World z of the seen surface at integer pixels (NaN where the depth is missing)."""
    K = intrinsics
    d = depth[ys, xs].astype(float)
    rays = np.column_stack([(xs - K.cx) / K.fx, (ys - K.cy) / K.fy, np.ones(len(xs))])
    return (rays * d[:, None]) @ T_world_camera[2, :3] + T_world_camera[2, 3]


def passes_under(mask: np.ndarray, path: np.ndarray, depth: np.ndarray, intrinsics: Intrinsics,
                 T_world_camera, diameter: float, reach: float, workspace: ConvexPolygon | None = None,
                 tangent_px: int = 10) -> str:
    """Why a cable seems to have something on it ('' where nothing says so): see the module
    docstring. ``path`` is the mask's pruned skeleton path (x y); each of its ends is followed
    outwards for ``reach`` px plus two diameters, and two consecutive pixels outside the mask
    higher than the end's top by half a diameter mean the cable went under them. Pixels outside
    ``workspace`` (the bin floor's outline in the image, where known) are not looked at: a cable
    that ends against the bin's wall is not under it."""
    import cv2

    T = np.asarray(T_world_camera, float)
    if len(path) < 2:
        return ""
    my_y, my_x = np.nonzero(mask)
    crop = mask[my_y.min():my_y.max() + 1, my_x.min():my_x.max() + 1].astype(np.uint8)
    _, _, stats, _ = cv2.connectedComponentsWithStats(crop, connectivity=8)
    H, W = depth.shape
    K = intrinsics
    z_path = depth[path[:, 1].astype(int), path[:, 0].astype(int)].astype(float)
    if not np.isfinite(z_path).any():
        return ""
    diameter_px = diameter * K.fx / float(np.nanmedian(z_path))
    pieces = int(np.sum(stats[1:, cv2.CC_STAT_AREA] >= 2 * diameter_px ** 2))
    if pieces > 1:
        return f"mask in {pieces} pieces"
    seen = np.isfinite(depth[my_y, my_x])
    my_x, my_y = my_x[seen], my_y[seen]
    my_top = heights_at(depth, K, T, my_x, my_y)
    m = min(tangent_px, len(path) - 1)
    length = reach + 2 * diameter_px
    for end, inner in ((path[0], path[m]), (path[-1], path[-1 - m])):
        direction = end - inner
        norm = float(np.linalg.norm(direction))
        if norm == 0:
            continue
        # the cable's own top there, connector included: a connector only partly inside the mask
        # is no higher than its masked part
        near = np.hypot(my_x - end[0], my_y - end[1]) <= length
        if not near.any():
            continue
        own_top = float(np.percentile(my_top[near], 90))
        steps = np.arange(1, int(np.ceil(length)) + 1)
        ahead = np.round(end + steps[:, None] * direction / norm).astype(int)
        inside = (ahead[:, 0] >= 0) & (ahead[:, 0] < W) & (ahead[:, 1] >= 0) & (ahead[:, 1] < H)
        ahead = ahead[inside]
        if workspace is not None:
            ahead = ahead[np.cumprod(workspace.inside_each(ahead)).astype(bool)]  # up to where the floor ends
        if len(ahead) < 2:
            continue
        outside = ~mask[ahead[:, 1], ahead[:, 0]]
        higher = outside & (heights_at(depth, K, T, ahead[:, 0], ahead[:, 1]) > own_top + 0.5 * diameter)
        if np.any(higher[1:] & higher[:-1]):
            x, y = ahead[int(np.argmax(higher[1:] & higher[:-1]))]
            return f"passes under something at pixel ({x}, {y})"
    return ""


class FingerCheck:
    """Whether the open fingers fit at a grasp, from one depth frame (see the module docstring)."""

    def __init__(self, depth: np.ndarray, intrinsics: Intrinsics, T_world_camera, floor: list[list[float]],
                 *, opening: float, finger_width: float, finger_thickness: float, height_clearance: float,
                 blocked_fraction: float, wall_clearance: float, body_size=(0.085, 0.065), wrist_margin: float = 0.02,
                 gap_inner: float | None = None, gap_height: float = 0.0, gap_fraction: float = 1.0):
        self.depth = depth
        self.K = intrinsics
        self.T = np.asarray(T_world_camera, float)
        self.floor = ConvexPolygon(floor) if floor else None
        self.opening, self.width, self.thickness = opening, finger_width, finger_thickness
        self.height_clearance, self.blocked_fraction = height_clearance, blocked_fraction
        # the gap: from gap_inner off the target's axis out to the fingers' inner faces (None: not looked at)
        self.gap_inner, self.gap_height, self.gap_fraction = gap_inner, gap_height, gap_fraction
        self.wall_clearance = wall_clearance
        self.body_size, self.wrist_margin = body_size, wrist_margin

    def rectangles(self, position: np.ndarray, yaw: float) -> list[np.ndarray]:
        return finger_rectangles(position, yaw, self.opening, self.width, self.thickness)

    def check(self, position: np.ndarray, yaw: float, top_z: float) -> str:
        """'' when the fingers fit at ``position`` (on the target's axis), else why not; ``top_z``:
        the target's top there."""
        rects = self.rectangles(position, yaw)
        if self.floor is not None:
            if not all(self.floor.inside(r, self.wall_clearance) for r in rects):
                return "bin wall"
            # the gripper's body and the wrist above it come down into the bin too
            # (two half-bodies side by side: across the jaws body_size[0], along them body_size[1])
            hull = np.vstack(finger_rectangles(position, yaw, 0.0, self.body_size[1], self.body_size[0] / 2))
            if not self.floor.inside(hull, self.wall_clearance + self.wrist_margin):
                return "bin wall (gripper body)"
        for rect in rects:
            heights = self._heights_under(rect, top_z)
            if heights is None:
                return "finger outside the image"
            if len(heights) and np.mean(heights > top_z + self.height_clearance) >= self.blocked_fraction:
                return "higher object under a finger"
        if self.gap_inner is not None and self.opening / 2 > self.gap_inner:
            band = self.opening / 2 - self.gap_inner
            sides = finger_rectangles(position, yaw, 2 * self.gap_inner, self.width, band)
            heights = [self._heights_under(side, float(position[2])) for side in sides]
            if any(h is None for h in heights):
                return "finger outside the image"
            heights = np.concatenate(heights)
            if len(heights) and np.mean(heights > position[2] + self.gap_height) >= self.gap_fraction:
                return "another cable between the fingers"
        return ""

    def _heights_under(self, rect: np.ndarray, z: float) -> np.ndarray | None:
        """World heights of the seen surface inside a footprint (4 x 2 corners) lying at height z,
        where the depth has them; None where the footprint leaves the image."""
        import cv2

        H, W = self.depth.shape
        uv, zc = project(self.K.matrix(), self.T, np.column_stack([rect, np.full(4, z)]))
        if np.any(zc <= 0):
            return None
        x0, y0 = np.floor(uv.min(0)).astype(int)
        x1, y1 = np.ceil(uv.max(0)).astype(int) + 1
        if x0 < 0 or y0 < 0 or x1 > W or y1 > H:
            return None
        box = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.fillConvexPoly(box, np.round(uv - (x0, y0)).astype(np.int32), 1)
        ys, xs = np.nonzero(box)
        d = self.depth[ys + y0, xs + x0].astype(float)
        ok = np.isfinite(d)  # no depth, no evidence either way
        return heights_at(self.depth, self.K, self.T, xs[ok] + x0, ys[ok] + y0)
