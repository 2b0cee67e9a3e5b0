"""Cables as chains of capsule bodies with bending and torsion springs.

Model (measured in tests/test_cable.py and printed by ``dlo bench sim``):

* Each cable is ``n`` separate capsule bodies (one per segment) joined at the nodes by
  ``JOINT_POINT2POINT`` constraints: stretch is held by the constraint solver (measured under 1 %
  after settling). Separate bodies are ~10x faster than one Featherstone chain per cable in a pile
  (DESIGN.md), and give instance masks for free (segmentation buffer -> body -> cable).
* Point-to-point joints carry no moment, so every step a linear spring-damper torque acts between
  neighbours: ``tau = -R_i diag(kb, kb, kt) log(R_i^T R_j) - c (w_j - w_i)`` with
  ``kb = EI / l_seg`` (bending) and ``kt = GJ / l_seg`` (torsion), rest shape straight and untwisted.
  The torques are computed for all joints at once with numpy; pybullet sees one external torque per
  body per step.
* The springs are explicit, so they are stable only while ``omega dt = sqrt(2 k / I) dt`` stays
  small. With the segments' true rotational inertia (~4e-7 kg m^2) a realistic EI would need a
  ~5 kHz step. Each segment's rotational inertia is therefore raised (isotropically) to the value
  that puts ``omega dt`` at ``SimParams.spring_omega_dt`` (0.5; ~175x the true inertia for the
  default cable): rotations react more slowly, the static equilibrium — the shapes that perception
  and grasping see — does not change (tests/test_sim.py measures a cantilever against
  Euler-Bernoulli). The damping term is evaluated implicitly for each joint
  (``c / (1 + c dt (1/I_i + 1/I_j))``), which keeps it stable at any damping ratio.
* Dummy connectors are boxes rigidly part of the end segments (one compound body each): their mass
  shifts the end segments' centre of mass, and their corners are what snags other cables.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dlo.geometry import quat_to_matrix, rotvec_of_matrix
from dlo.world import CableSpec, SimParams

CONNECTOR_COLOUR = (0.12, 0.12, 0.13)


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


class SpringNetwork:
    """The bending/torsion springs of every cable in the scene, evaluated together."""

    def __init__(self, timestep: float):
        self.dt = timestep
        self.body_i: list[int] = []  # indices into the body list, not pybullet ids
        self.body_j: list[int] = []
        self.k: list[tuple[float, float, float]] = []
        self.c: list[float] = []
        self._arrays = None

    def add_cable(self, first_body: int, spec: CableSpec, geometry: list[SegmentGeometry]) -> None:
        seg = geometry[0].length
        kb = spec.bending_stiffness / seg
        kt = spec.torsion_stiffness / seg
        for a in range(len(geometry) - 1):
            Ia, Ib = geometry[a].inertia, geometry[a + 1].inertia
            inv = 1 / Ia + 1 / Ib
            c = spec.damping_ratio * 2 * np.sqrt(max(kb, kt) / inv)
            self.body_i.append(first_body + a)
            self.body_j.append(first_body + a + 1)
            self.k.append((kb, kb, kt))
            self.c.append(c / (1 + c * self.dt * inv))
        self._arrays = None

    def torques(self, quats: np.ndarray, angvel: np.ndarray) -> np.ndarray:
        """World-frame torque on every body (n_bodies x 3) for the current orientations and spins."""
        if self._arrays is None:
            self._arrays = (
                np.asarray(self.body_i), np.asarray(self.body_j), np.asarray(self.k), np.asarray(self.c)[:, None]
            )
        bi, bj, k, c = self._arrays
        out = np.zeros((len(quats), 3))
        if len(bi) == 0:
            return out
        R = quat_to_matrix(quats)
        Ri = R[bi]
        rel = np.einsum("nji,njk->nik", Ri, R[bj])  # R_i^T R_j
        theta = rotvec_of_matrix(rel)
        tau = -np.einsum("nij,nj->ni", Ri, k * theta) - c * (angvel[bj] - angvel[bi])
        np.add.at(out, bj, tau)
        np.add.at(out, bi, -tau)
        return out
