"""A cable's state as geometry: the segments it is simulated as (dlo/sim/cable.py) and the
centreline through their joint nodes, from a world's saved segment poses alone."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dlo.geometry import quat_to_matrix
from dlo.world import CableSpec, SimParams


@dataclass
class SegmentGeometry:
    """Body-frame geometry of one segment (the body frame is its centre of mass, z along the cable)."""

    length: float
    mass: float
    com: float  # capsule centre relative to the COM, along z (non-zero on connector segments)
    connector_z: float | None  # connector box centre relative to the COM, or None
    inertia: float  # isotropic, raised for spring stability

    @property
    def node_back(self) -> float:
        return self.com - self.length / 2

    @property
    def node_front(self) -> float:
        return self.com + self.length / 2


def segment_geometry(spec: CableSpec, sim: SimParams) -> list[SegmentGeometry]:
    n = spec.n_segments
    seg = spec.length / n
    m_seg = (spec.mass - 2 * spec.connector_mass) / n
    if m_seg <= 0:
        raise ValueError("cable mass must exceed the connectors' mass")
    r = spec.radius
    cl, cw, ch = spec.connector_size
    k_max = max(spec.bending_stiffness, spec.torsion_stiffness) / seg
    stable_inertia = 2 * k_max * (sim.timestep / sim.spring_omega_dt) ** 2
    out = []
    for i in range(n):
        box = None
        if i == 0:
            box = -seg / 2 - cl / 2 + r  # connector sleeve over the cable end, overlapping by one radius
        elif i == n - 1:
            box = seg / 2 + cl / 2 - r
        m_box = spec.connector_mass if box is not None else 0.0
        mass = m_seg + m_box
        com = (m_box * (box or 0.0)) / mass  # COM relative to the capsule centre
        inertia = m_seg * (3 * r * r + seg * seg) / 12 + m_seg * com * com
        if box is not None:
            inertia += m_box * ((cl * cl + max(cw, ch) ** 2) / 12 + (box - com) ** 2)
        out.append(
            SegmentGeometry(
                length=seg,
                mass=mass,
                com=-com,
                connector_z=None if box is None else box - com,
                inertia=max(inertia, stable_inertia),
            )
        )
    return out


def segment_frames(nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation-minimising (parallel-transport) frames for the segments of a node polyline.

    Returns (centres n x 3, rotations n x 3 x 3) with each frame's z along its segment and no
    twist from one segment to the next, so that the torsion springs start at rest.
    """
    d = np.diff(nodes, axis=0)
    t = d / np.linalg.norm(d, axis=1, keepdims=True)
    helper = np.array([0.0, 0.0, 1.0]) if abs(t[0, 2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, t[0])
    x /= np.linalg.norm(x)
    Rs = []
    for k in range(len(t)):
        if k:
            x = x - t[k] * (x @ t[k])
            x /= np.linalg.norm(x)
        y = np.cross(t[k], x)
        Rs.append(np.column_stack([x, y, t[k]]))
    return (nodes[:-1] + nodes[1:]) / 2, np.array(Rs)


def segment_ends(pos: np.ndarray, quat: np.ndarray, geometry: list[SegmentGeometry]) -> tuple[np.ndarray, np.ndarray]:
    """World positions of each segment's back and front joint node, from its COM poses."""
    z = quat_to_matrix(quat)[:, :, 2]
    back = pos + z * np.array([g.node_back for g in geometry])[:, None]
    front = pos + z * np.array([g.node_front for g in geometry])[:, None]
    return back, front


def centreline(pos: np.ndarray, quat: np.ndarray, geometry: list[SegmentGeometry]) -> np.ndarray:
    """The cable's (n_segments + 1) joint nodes; a joint's node is the mean of its two segment ends."""
    back, front = segment_ends(pos, quat, geometry)
    return np.vstack([back[:1], (front[:-1] + back[1:]) / 2, front[-1:]])


def world_centrelines(world) -> list[np.ndarray]:
    """Every cable's centreline from a world's saved state, without building the simulation."""
    out = []
    for index, spec in enumerate(world.cables):
        rows = np.flatnonzero(world.seg_cable == index)
        out.append(centreline(world.seg_pos[rows], world.seg_quat[rows], segment_geometry(spec, world.sim)))
    return out
