"""select-grasp: masks -> the 3D shape S of the most accessible cable and a top-down grasp on it.

Paper, Sec. III-A (end) and Fig. 2a: every kept mask's skeleton is lifted to 3D; the cable with
the longest visible shape is the most accessible; the grasp lies at fraction R of its length
with o_gx = o_gy = 0 and o_gz from the tangent there. Beyond the paper, the open fingers must
fit (dlo/perception/grasp.py); a refused position gives way to the next one along the same
cable (R -+ k r_step), then to the next-longest cable. Also beyond the paper, with
``prefer_free`` a cable seen to pass under another one comes after every cable that is not
(``grasp.passes_under``): lifting it would drag the other one along.
"""

from __future__ import annotations

import numpy as np

from dlo.errors import ActionError, InputError
from dlo.geometry import ConvexPolygon
from dlo.perception.grasp import FingerCheck, SelectGraspConfig, from_lower_end, passes_under, pose_on, positions
from dlo.perception.shape import shape_from_mask
from dlo.schema import Frame, Grasp, GraspPose, Segmentation


def grasp_frame(position: np.ndarray, yaw: float) -> np.ndarray:
    """T_world_grasp: x along o_gz, z down (see schema.Grasp)."""
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, position
    return T


def select_grasp(seg: Segmentation, frame: Frame, config: SelectGraspConfig) -> Grasp:
    if len(seg.masks) == 0:
        raise InputError("the segmentation has no masks: nothing to grasp")
    H, W = frame.depth.shape
    if (seg.height, seg.width) != (H, W):
        raise InputError(f"the masks are {seg.width}x{seg.height} but the frame is {W}x{H}")
    if not np.isfinite(frame.depth).any():
        raise InputError("the frame has no depth: a grasp needs the cable's height")
    shapes = {}
    for k, mask in enumerate(seg.masks):
        shape = shape_from_mask(mask, frame.depth, frame.intrinsics, frame.T_world_camera,
                                diameter=config.cable_diameter, prune=config.prune,
                                median=config.median_filter, spacing=config.spacing, spur=config.spur)
        if shape is not None:
            shapes[k] = shape
    if not shapes:
        raise InputError("depth is missing under the skeleton of every mask: no 3D shape")
    g = config.gripper
    fingers = FingerCheck(frame.depth, frame.intrinsics, frame.T_world_camera, frame.workspace_floor,
                          opening=config.jaw_opening, finger_width=g.finger_width,
                          finger_thickness=g.finger_thickness, height_clearance=config.height_clearance,
                          blocked_fraction=config.blocked_fraction, wall_clearance=config.wall_clearance,
                          body_size=g.body_size[:2], wrist_margin=config.wrist_margin,
                          gap_inner=config.cable_diameter / 2 + config.gap_margin, gap_height=config.gap_height,
                          gap_fraction=config.gap_fraction)
    if frame.workspace_floor:
        # a "cable" lying at the floor's own height is the floor (a nearly empty bin's top layer
        # reaches down to it, and a walk along the floor can pass for a cable): its axis, a radius
        # under the seen surface, lies a radius under the floor, a real cable's a radius above it
        floor = frame.floor_z()
        for k in [k for k, sh in shapes.items() if np.median(sh.points[:, 2]) < floor]:
            del shapes[k]
        if not shapes:
            raise ActionError("every mask lies on the bin's floor: no cable left to grasp")
    covered = {}
    if config.prefer_free:
        outline = ConvexPolygon(frame.workspace) if frame.workspace else None
        for k, shape in shapes.items():
            why = passes_under(seg.masks[k], shape.pixels, frame.depth, frame.intrinsics, frame.T_world_camera,
                               config.cable_diameter, reach=config.prune, workspace=outline)
            if why:
                covered[k] = why
    order = sorted(shapes, key=lambda k: (k in covered, -shapes[k].length))  # the longest free cable first
    radius = config.cable_diameter / 2
    passed: list[list[GraspPose]] = []
    rejected: dict[str, int] = {}
    for k in order:
        S = from_lower_end(shapes[k].points)
        ok_here = []
        for r in positions(config.r, config.r_step, *config.r_range):
            p, yaw = pose_on(S, r)
            why = fingers.check(p, yaw, float(p[2]) + radius)
            if why:
                rejected[why] = rejected.get(why, 0) + 1
                continue
            ok_here.append(GraspPose(mask=int(k), r=float(r), position=[float(v) for v in p], yaw=float(yaw)))
            if passed or len(ok_here) >= 2:  # enough on this cable; the chosen one needs only one
                break
        if ok_here:
            passed.append(ok_here)
        if sum(map(len, passed)) > config.alternatives:
            break
    if not passed:
        reasons = ", ".join(f"{n} x {why}" for why, n in sorted(rejected.items(), key=lambda x: -x[1]))
        raise ActionError(f"no grasp the fingers fit on any of {len(shapes)} cables ({reasons})")
    ranked = [pose for per_cable in passed for pose in per_cable[:1]] + \
             [pose for per_cable in passed for pose in per_cable[1:]]
    chosen = ranked[0]
    S = from_lower_end(shapes[chosen.mask].points)
    return Grasp(
        frame_hash=None, segmentation_hash=None, chosen=chosen,
        T_world_grasp=grasp_frame(np.array(chosen.position), chosen.yaw).round(12).tolist(),
        jaw_opening=config.jaw_opening, length=shapes[chosen.mask].length,
        alternatives=ranked[1:1 + config.alternatives], rejected=rejected,
        covered={str(k): why for k, why in sorted(covered.items())},
        shape=S, skeleton=shapes[chosen.mask].pixels,
    )
