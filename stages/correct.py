"""correct: the visual estimate S~ moved onto the grasp that touch and proprioception measure
(paper, Sec. III-B, Algorithm 2 and Eq. 2).

ViTac image and its reference -> contact -> in-hand grasp centre ``tcp_p_g`` (midway between the
jaws, dlo/perception/tactile.py) -> ``p_c = o_tcp tcp_p_g + p_tcp`` with the TCP pose from the
joint encoders -> ``p~_c`` on the bridged (unobserved) stretch of S~ nearest p_c, where the gripper hid the
cable: its centre when the stretch is short enough to be hidden by the jaws alone (the paper's
"nearest cluster centre among the missing segments": it also sees a drift along the cable), else
its point nearest p_c (a stretch also hidden by the gripper's body on one side is not centred on
the grasp); with no bridged stretch within ``match_radius`` the grasp was in view and the nearest
point of S~ serves -> S = S~ + (p_c - p~_c).

A translation cannot undo the calibration's rotation (0.3 deg at 0.3 m from the jaws: 1.6 mm),
and a drift along a straight cable at the grasp is invisible to the nearest point.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from dlo.errors import InputError
from dlo.geometry import is_rigid
from dlo.params import CorrectConfig
from dlo.schema import HeldShape, TactileFrame


def correct(shape: HeldShape, tactile: TactileFrame, config: CorrectConfig,
            tactile_hash: str | None = None) -> HeldShape:
    from dlo.perception.tactile import find_contact, grasp_centre_in_tcp

    if shape.corrected:
        raise InputError("the shape is corrected already (correct takes reconstruct's output)")
    if len(shape.points) < 2:
        raise InputError("the shape has fewer than 2 points")
    T_tcp = np.asarray(tactile.T_world_tcp, float)
    for name, T in (("TCP pose", T_tcp), ("gel pose", np.asarray(tactile.T_tcp_gel, float))):
        if not is_rigid(T, 1e-4):
            raise InputError(f"the tactile frame's {name} is not a rigid transform")
    contact = find_contact(tactile.image, tactile.reference, tuple(tactile.gripper.vitac.sensing_area), config.tactile)
    p_c = (T_tcp @ np.r_[grasp_centre_in_tcp(contact, np.asarray(tactile.T_tcp_gel, float)), 1.0])[:3]
    k, matched_on = match(shape.points, shape.observed, p_c, config)
    correction = p_c - shape.points[k]
    return dataclasses.replace(
        shape, corrected=True, correction=correction.round(6).tolist(), grasp_centre=p_c.round(6).tolist(),
        matched=shape.points[k].round(6).tolist(), matched_on=matched_on, tactile_hash=tactile_hash,
        points=shape.points + correction, raw=shape.raw + correction,
    )


def match(points: np.ndarray, observed: np.ndarray, p_c: np.ndarray, config: CorrectConfig) -> tuple[int, str]:
    """Index of p~_c in the shape, and whether it is a bridged or an observed point."""
    if config.match not in ("auto", "gap-centre", "nearest"):
        raise InputError(f"unknown match rule {config.match!r} (auto, gap-centre or nearest)")
    d = np.linalg.norm(points - p_c, axis=1)
    bridged = ~observed
    edges = np.flatnonzero(np.diff(np.r_[0, bridged.astype(np.int8), 0]))
    gaps = [np.arange(a, b) for a, b in zip(edges[::2], edges[1::2])]
    gaps = [g for g in gaps if d[g].min() <= config.match_radius]
    if not gaps:
        return int(np.argmin(d)), "observed"
    gap = min(gaps, key=lambda g: d[g].min())
    length = float(np.linalg.norm(np.diff(points[gap[0] - 1 if gap[0] else 0:gap[-1] + 2], axis=0), axis=1).sum())
    centre = config.match == "gap-centre" or (config.match == "auto" and length <= config.symmetric_gap)
    return (int(gap[len(gap) // 2]) if centre else int(gap[np.argmin(d[gap])])), "interpolated"
