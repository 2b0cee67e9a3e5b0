"""Where and how the mounting robot takes the cable over (paper, Sec. III-B, Eq. 3).

The grasp point p_g lies ``L_g`` along the (corrected) shape from the holding robot's grasp point,
towards the shape's longer free end (the part that goes on to the clips) unless told otherwise.
Its orientation (Eq. 3): o_gx = t_g, the tangent (central difference, DESIGN.md); o_gy = n_g, a
normal; o_gz = o_gx x o_gy, the approach. The normal is defined from gravity: n_0 is the world's up
direction with its component along t_g removed (for a cable that is not vertical), so that with
o_gy = n_0 the fingers close across the cable vertically and the hand approaches horizontally;
the candidates roll n_g about the tangent by ``rolls`` (from both sides: roll + pi flips the
approach), and take both signs of the tangent (the hand turned end for end).
"""

from __future__ import annotations

import numpy as np

from dlo.errors import InputError
from dlo.geometry import arc_length, tangents


def grasp_on_shape(shape: np.ndarray, held_at, offset: float, toward: str = "longer") -> tuple[int, np.ndarray]:
    """(index, point) of the shape ``offset`` m along it from its point nearest ``held_at``."""
    S = np.asarray(shape, float)
    s = arc_length(S)
    k0 = int(np.argmin(np.linalg.norm(S - np.asarray(held_at, float), axis=1)))
    room = {"first": s[k0], "last": s[-1] - s[k0]}
    if toward == "longer":
        toward = "last" if room["last"] >= room["first"] else "first"
    if toward not in room:
        raise InputError(f"toward {toward!r}: expected longer, first or last")
    if room[toward] < offset:
        raise InputError(f"the shape reaches {100 * room[toward]:.1f} cm from the holding grasp towards its "
                         f"{toward} end, less than L_g = {100 * offset:.1f} cm")
    target = s[k0] + offset if toward == "last" else s[k0] - offset
    k = int(np.argmin(np.abs(s - target)))
    return k, S[k]


def base_normal(t: np.ndarray) -> np.ndarray:
    up = np.array([0.0, 0.0, 1.0])
    n = up - (up @ t) * t
    if np.linalg.norm(n) < 1e-6:  # a vertical cable: any horizontal normal
        n = np.array([1.0, 0.0, 0.0]) - t[0] * t
    return n / np.linalg.norm(n)


def candidate_poses(shape: np.ndarray, k: int, rolls) -> list[tuple[np.ndarray, float, int]]:
    """(T_world_tcp, roll, tangent sign) for each candidate at shape point ``k`` (Eq. 3)."""
    S = np.asarray(shape, float)
    t0 = tangents(S)[k]
    out = []
    for sign in (1, -1):
        t = sign * t0
        n0 = base_normal(t)
        for roll in rolls:
            n = np.cos(roll) * n0 + np.sin(roll) * np.cross(t, n0)
            T = np.eye(4)
            T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = t, n, np.cross(t, n), S[k]
            out.append((T, float(roll), sign))
    return out


def tcp_pose(T_eq3: np.ndarray, closing_axis: str) -> np.ndarray:
    """T_world_tcp of an Eq. 3 grasp frame for a hand whose fingers close along ``closing_axis``
    of its TCP frame. Eq. 3 closes them along its y (the normal n_g, as the Franka Hand does); a
    hand closing along x takes the frame turned a quarter about the approach (x = n_g, y = -t_g)."""
    if closing_axis == "y":
        return np.asarray(T_eq3, float)
    turn = np.eye(4)
    turn[:2, :2] = [[0.0, -1.0], [1.0, 0.0]]
    return np.asarray(T_eq3, float) @ turn
