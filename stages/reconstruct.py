"""reconstruct: the held cable's shape S~ from the inclined RGB-D camera (paper, Sec. III-B,
Algorithm 2 up to the correction; the method in dlo/perception/held.py)."""

from __future__ import annotations

import dataclasses

import numpy as np

from dlo.errors import InputError
from dlo.geometry import is_rigid
from dlo.params import ReconstructConfig
from dlo.schema import Frame, HeldShape, TactileFrame


@dataclasses.dataclass
class Reconstruction:
    shape: HeldShape
    prompts: np.ndarray  # N x 2, x y
    region: np.ndarray  # H x W bool: where the prompts were placed
    timings: dict[str, float]  # s per step


def reconstruct(frame: Frame, holder: TactileFrame, config: ReconstructConfig,
                frame_hash: str | None = None) -> Reconstruction:
    """``holder``: the holding gripper's state at the frame's instant (the TCP pose from its joint
    encoders, its geometry and opening), as its tactile frame records it."""
    import time

    from dlo.perception import held, segmenter

    T_world_tcp = np.asarray(holder.T_world_tcp, float)
    gripper, robot = holder.gripper, holder.robot
    if not is_rigid(T_world_tcp, 1e-4):
        raise InputError("the TCP pose is not a rigid transform (rotation not orthonormal or last row not 0 0 0 1)")
    if frame.depth.size == 0:
        raise InputError(f"frame from camera {frame.camera!r} has no depth: the held cable cannot be reconstructed")
    segmenter.check_image(frame.rgb, frame.depth)
    t0 = time.perf_counter()
    seg_cfg = dataclasses.replace(config.segment, embedded=dataclasses.replace(
        config.segment.embedded, cable_diameter=config.cable_diameter))
    sam = segmenter.load_sam2(seg_cfg)
    T_wc = np.asarray(frame.T_world_camera, float)
    points = held.pixel_points(frame.depth, frame.intrinsics, T_wc)
    p_tcp = held.in_tcp_frame(points, T_world_tcp)
    region, zone = held.candidate_region(points, p_tcp, gripper, reach=config.reach,
                                         table_clearance=config.table_clearance,
                                         near_gripper=config.near_gripper, margin=config.gripper_margin)
    if region.sum() < config.min_piece:
        raise InputError("no cable visible at the gripper in the inclined view")
    prompt_xy = held.prompts(region, seg_cfg.n_prompts)
    t1 = time.perf_counter()
    valid = np.isfinite(frame.depth)
    masks, scores = segmenter.masks_for_prompts(frame.rgb, frame.depth, frame.intrinsics, valid, prompt_xy,
                                                seg_cfg, sam)
    H, W = frame.depth.shape
    small = seg_cfg.scaled_px(seg_cfg.min_mask_area, W, H)
    masks = [m for m in masks if m.sum() >= small]
    # One cable, many masks of it: not Algorithm 1, whose discard rule drops a whole cable's mask
    # for overlapping a piece of it, but the union of the masks from prompts on the region that
    # touches the gripper (a walk from there stays on the cable).
    mask = np.zeros((H, W), bool)
    for m in masks:
        mask |= m
    # a walk may leave the region (onto the board, the table's edge): the held cable is within reach
    with np.errstate(invalid="ignore"):  # NaN compares False: no depth, not within reach
        mask &= (np.linalg.norm(p_tcp, axis=-1) < config.reach) & (points[..., 2] > config.table_clearance)
    mask = held.one_colour(frame.rgb, mask, seg_cfg.embedded.max_colour_delta)
    if mask.sum() < config.min_piece:
        raise InputError("no cable visible at the gripper in the inclined view (no mask reaches the jaws)")
    t2 = time.perf_counter()
    pieces = held.raw_pieces(mask, frame.depth, frame.intrinsics, T_wc, diameter=config.cable_diameter,
                             prune=config.prune, spur=config.spur, depth_window=config.depth_window,
                             min_pixels=config.min_piece)
    est = held.estimate(pieces, eps=config.dbscan_eps, min_samples=config.dbscan_min_samples,
                        gap_min=config.gap_min, order=config.poly_order, support=config.poly_support,
                        fill=config.poly_fill, spacing=config.spacing, diameter=config.cable_diameter,
                        max_bridge=config.max_bridge, anchor=T_world_tcp[:3, 3], run_spacing=config.run_spacing)
    offset = held.jaws_offset(p_tcp, ~mask, T_world_tcp, gripper, search=config.gripper_margin + 0.01)
    t3 = time.perf_counter()
    shape = HeldShape(frame_hash=frame_hash, robot=robot, diameter=config.cable_diameter, clusters=est.clusters,
                      points=est.points, observed=est.observed, raw=est.raw, raw_cluster=est.labels, mask=mask,
                      jaws_offset=None if offset is None else offset.round(6).tolist())
    return Reconstruction(shape, prompt_xy, region,
                          {"prompts": t1 - t0, "segment": t2 - t1, "shape": t3 - t2, "total": t3 - t0})
