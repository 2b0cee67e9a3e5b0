"""The correction: the visual estimate S~ moved onto the grasp that touch and proprioception measure
(paper, Sec. III-B, Algorithm 2 and Eq. 2).

ViTac image and its reference -> contact -> in-hand grasp centre ``tcp_p_g`` (midway between the
jaws, dlo/perception/tactile.py) -> ``p_c = o_tcp tcp_p_g + p_tcp`` with the TCP pose from the
joint encoders -> ``p~_c``, the grasp's counterpart on S~: on the bridged (unobserved) stretch nearest p_c, where
the gripper hid the cable (Algorithm 2), the point that lies as far along the jaws' axis (the
TCP's y, along which the fingers clamp the cable) as the grasp does *in the camera's view*:
p_c shifted by the jaws' offset that reconstruct measured (where the camera sees the gripper's body
along that axis, minus where proprioception puts it) -> S = S~ + (p_c - p~_c).

Why not the paper's plain rule: the point of S~ nearest p_c is blind to a drift of the view along
the cable (on a straight stretch every shifted copy of the cable passes by p_c as closely), and
the centre of the bridged gap is off the grasp wherever the gripper's body hides more of the cable
on one side. On 8 frames each of trials 0-3 of the tracking experiment the mean error after the
correction was 2.7-3.7 mm this way, 4-13 mm with the nearest point and 3-12 mm with the gap's
centre (``match`` selects them; without a jaws' offset auto takes the gap's centre where the gap
is short enough to be the jaws' alone, else its nearest point). With no bridged stretch within
``match_radius`` the grasp was in view and the observed point that way serves; a grasp beyond
the shape's end (only one side of the jaws seen) is no correspondence at all: exit 1. A gel that
shows no imprint is bad input (exit 2), or with ``without_contact = "keep"`` leaves S~ as it is.

A translation cannot undo the calibration's rotation (0.3 deg at 0.3 m from the jaws: 1.6 mm)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from dlo.config import field
from dlo.errors import ActionError, InputError
from dlo.geometry import is_rigid
from dlo.perception.tactile import TactileConfig, find_contact, grasp_centre_in_tcp
from dlo.schema import HeldShape, TactileFrame


@dataclass
class CorrectConfig:
    match: str = field(
        "auto", "p~_c on the bridged gap nearest p_c: auto, the point as far along the jaws' axis as the grasp in "
        "the camera's view (p_c + reconstruct's jaws offset; without one as below), gap-centre (its centre: the "
        "paper's 'nearest cluster centre among the missing segments'), or nearest (its point nearest p_c: blind "
        "to a drift along the cable)", "Alg. 2, Sec. III-B", choices=("auto", "gap-centre", "nearest"))
    symmetric_gap: float = field(
        0.05, "auto without a jaws offset: the centre of a gap up to this long (the jaws' alone: 22 mm pads plus "
        "what the walks leave on each side), else its nearest point, m")
    match_radius: float = field(
        0.05, "only a bridged gap within this of p_c is where the jaws are; with none that near, p~_c is the "
        "nearest point of S~ (the grasp was in view), m", gt=0)
    without_contact: str = field(
        "fail", "when the gel shows no imprint (the cable slid along the fingers): fail (exit 2), or keep the visual "
        "shape, uncorrected (the full run: the handover's ViTac re-grasps then do the correcting)",
        choices=("fail", "keep"))
    tactile: TactileConfig = field(TactileConfig(), "the contact in the ViTac image (dlo/perception/tactile.py)")


def correct(shape: HeldShape, tactile: TactileFrame, config: CorrectConfig,
            tactile_hash: str | None = None) -> HeldShape:

    if shape.corrected:
        raise InputError("the shape is corrected already (correct takes reconstruct's output)")
    if len(shape.points) < 2:
        raise InputError("the shape has fewer than 2 points")
    T_tcp = np.asarray(tactile.T_world_tcp, float)
    for name, T in (("TCP pose", T_tcp), ("gel pose", np.asarray(tactile.T_tcp_gel, float))):
        if not is_rigid(T, 1e-4):
            raise InputError(f"the tactile frame's {name} is not a rigid transform")
    if config.without_contact not in ("fail", "keep"):
        raise InputError(f"without_contact {config.without_contact!r}: expected fail or keep")
    try:
        contact = find_contact(tactile.image, tactile.reference, tuple(tactile.gripper.vitac.sensing_area),
                               config.tactile)
    except InputError:
        if config.without_contact == "keep":
            return dataclasses.replace(shape, tactile_hash=tactile_hash)
        raise
    p_c = (T_tcp @ np.r_[grasp_centre_in_tcp(contact, np.asarray(tactile.T_tcp_gel, float)), 1.0])[:3]
    k, matched_on = match(shape.points, shape.observed, p_c, config, shape.jaws_offset, T_tcp[:3, 1])
    correction = p_c - shape.points[k]
    return dataclasses.replace(
        shape, corrected=True, correction=correction.round(6).tolist(), grasp_centre=p_c.round(6).tolist(),
        matched=shape.points[k].round(6).tolist(), matched_on=matched_on, tactile_hash=tactile_hash,
        points=shape.points + correction, raw=shape.raw + correction,
    )


def match(points: np.ndarray, observed: np.ndarray, p_c: np.ndarray, config: CorrectConfig,
          jaws_offset=None, along=None) -> tuple[int, str]:
    """Index of p~_c in the shape, and whether it is a bridged or an observed point. ``along``: the
    cable's direction in the jaws (the TCP's y), with ``jaws_offset`` (reconstruct's, along it)."""
    if config.match not in ("auto", "gap-centre", "nearest"):
        raise InputError(f"unknown match rule {config.match!r} (auto, gap-centre or nearest)")
    d = np.linalg.norm(points - p_c, axis=1)
    seen = None
    if config.match == "auto" and jaws_offset is not None and along is not None:
        # where along the cable the camera sees the jaws: the jaws clamp the cable straight along
        # ``along``, so near them that coordinate tells the cable's points apart; a nearest-point
        # projection of p_c + offset slid along the bent bridge by the drift across the cable
        u = np.asarray(along, float)
        seen = np.abs((points - p_c) @ u - float(np.asarray(jaws_offset, float) @ u))
    bridged = ~observed
    edges = np.flatnonzero(np.diff(np.r_[0, bridged.astype(np.int8), 0]))
    gaps = [np.arange(a, b) for a, b in zip(edges[::2], edges[1::2])]
    gaps = [g for g in gaps if d[g].min() <= config.match_radius]
    if not gaps:
        near = np.flatnonzero(d <= config.match_radius)
        k = int(np.argmin(d)) if seen is None or not len(near) else int(near[np.argmin(seen[near])])
        if k in (0, len(points) - 1):
            raise ActionError(f"the grasp lies beyond the reconstructed shape ({1000 * d[k]:.0f} mm from its end): "
                              "the camera saw the cable on one side of the jaws only")
        return k, "observed"
    gap = min(gaps, key=lambda g: d[g].min())
    if seen is not None:
        return int(gap[np.argmin(seen[gap])]), "interpolated"
    length = float(np.linalg.norm(np.diff(points[gap[0] - 1 if gap[0] else 0:gap[-1] + 2], axis=0), axis=1).sum())
    centre = config.match == "gap-centre" or (config.match == "auto" and length <= config.symmetric_gap)
    return (int(gap[len(gap) // 2]) if centre else int(gap[np.argmin(d[gap])])), "interpolated"
