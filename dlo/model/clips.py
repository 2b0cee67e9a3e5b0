"""Snap-fit clips as geometry: their boxes, their top as a camera sees it, and where a cable's
centreline lies in one (mounted or not).

A clip (``ClipSpec``; frame: origin on the board's top at the clip's centre, x across the slot,
y along the cable, z up) is a base plate and two posts, each with a lip at its top on the inner
side: the lips leave an entrance ``slot_width`` wide, narrower than the cable; the pocket below
them is ``pocket_width`` wide, wider than the cable, and ``slot_depth - lip_height`` high.
:func:`clip_boxes` describes that shape once: the simulated clip (dlo/sim/clips.py) is built from
it and the planning scene (dlo/planning/scene.py) adds the same boxes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dlo.geometry import apply, invert, resample, transform
from dlo.world import ClipSpec

MOUNTED_SPACING = 0.0005  # m between the centreline samples that seat() tests


@dataclass(frozen=True)
class ClipBox:
    """One box of a clip: which part it belongs to, its half extents, its pose in the clip frame."""

    part: str  # "base", "post0" (+x) or "post1" (-x)
    half_extents: tuple[float, float, float]
    T_clip_box: np.ndarray


def clip_boxes(clip: ClipSpec) -> list[ClipBox]:
    """The clip's boxes: the base plate, then each post and its lip."""
    c = clip
    top = c.base_height + c.slot_depth
    half_len = c.length / 2
    lip = (c.pocket_width - c.slot_width) / 2
    boxes = [ClipBox("base", (c.pocket_width / 2 + c.post_thickness, half_len, c.base_height / 2),
                     transform(None, [0.0, 0.0, c.base_height / 2]))]
    for k, s in enumerate((1, -1)):
        boxes.append(ClipBox(f"post{k}", (c.post_thickness / 2, half_len, c.slot_depth / 2),
                             transform(None, [s * (c.pocket_width / 2 + c.post_thickness / 2), 0.0,
                                              c.base_height + c.slot_depth / 2])))
        boxes.append(ClipBox(f"post{k}", (lip / 2, half_len, c.lip_height / 2),
                             transform(None, [s * (c.slot_width / 2 + lip / 2), 0.0, top - c.lip_height / 2])))
    return boxes


def top_face(clip: ClipSpec) -> tuple[np.ndarray, float, np.ndarray]:
    """The clip's flat top (its posts' and lips' tops, the entrance between them) as a camera sees
    it from above: the world point at its centre, its height, its half extents along world x and y."""
    T = np.asarray(clip.T_world_clip, float)
    boxes = [(T @ b.T_clip_box, np.asarray(b.half_extents)) for b in clip_boxes(clip)]
    tops = [Tb[2, 3] + np.abs(Tb[2, :3]) @ h for Tb, h in boxes]
    z = max(tops)
    face = [(Tb, h) for (Tb, h), t in zip(boxes, tops) if t >= z - 1e-9]
    lo = np.min([Tb[:2, 3] - np.abs(Tb[:2, :3]) @ h for Tb, h in face], axis=0)
    hi = np.max([Tb[:2, 3] + np.abs(Tb[:2, :3]) @ h for Tb, h in face], axis=0)
    return np.r_[(lo + hi) / 2, z], float(z), (hi - lo) / 2


@dataclass
class Seat:
    """Where a cable's centreline lies in a clip, over the clip's length (|y| <= length / 2)."""

    mounted: bool  # the centreline runs through the pocket from one end of the clip to the other
    depth: float | None  # m the axis lies below the lips' underside at its highest (> 0: under the lips)
    lateral: float | None  # m: the axis' largest offset from the slot's middle (|x|)
    covered: float  # fraction of the clip's length along which the centreline lies in the pocket
    floor_clearance: float | None  # m from the slot's floor up to the axis at its lowest


def seat(centreline: np.ndarray, clip: ClipSpec) -> Seat:
    """Where the polyline ``centreline`` (N x 3, world) lies in ``clip``. ``depth`` and the rest
    are None when no part of the centreline crosses the clip's length."""
    S = np.asarray(centreline, float)
    if len(S) < 2:
        return Seat(False, None, None, 0.0, None)
    pts = apply(invert(np.asarray(clip.T_world_clip, float)), resample(S, MOUNTED_SPACING))
    half_len = clip.length / 2
    floor = clip.base_height
    ceiling = clip.base_height + clip.slot_depth - clip.lip_height
    within = np.abs(pts[:, 1]) <= half_len
    if not within.any():
        return Seat(False, None, None, 0.0, None)
    in_pocket = (np.abs(pts[:, 0]) <= clip.pocket_width / 2) & (pts[:, 2] >= floor) & (pts[:, 2] <= ceiling)
    # Runs of consecutive samples in the pocket's cross-section: mounted when one enters at one
    # end of the clip and leaves at the other (a cable that dips in and turns back is not).
    mounted, covered = False, 0.0
    edges = np.flatnonzero(np.diff(np.concatenate([[0], in_pocket.astype(np.int8), [0]])))
    for a, b in zip(edges[::2], edges[1::2]):
        y = pts[a:b, 1]
        covered = max(covered, max(min(y.max(), half_len) - max(y.min(), -half_len), 0.0) / clip.length)
        mounted |= bool(y.min() <= -half_len + MOUNTED_SPACING and y.max() >= half_len - MOUNTED_SPACING)
    w = pts[within]
    return Seat(mounted=mounted, depth=float(ceiling - w[:, 2].max()), lateral=float(np.abs(w[:, 0]).max()),
                covered=min(covered, 1.0), floor_clearance=float(w[:, 2].min() - floor))


def mounted(centreline: np.ndarray, clip: ClipSpec) -> bool:
    """Is the cable mounted in the clip: does its (true) centreline pass through the pocket —
    below the lips, between the posts — along the clip's whole length? Judge it after both
    robots have let go: while a gripper holds the cable, it is where the gripper puts it."""
    return seat(centreline, clip).mounted
