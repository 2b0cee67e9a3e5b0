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

import numpy as np

from dlo.model.cable import SegmentGeometry, segment_frames
from dlo.world import CableSpec

CONNECTOR_COLOUR = (0.12, 0.12, 0.13)


def tube_mesh(nodes: np.ndarray, radius: float, ring: int = 10, spacing: float = 0.004):
    """Triangle mesh of the tube of ``radius`` around a polyline, with its vertex normals and
    closed ends: the surface of a chain of capsules (a swept sphere) along the same nodes."""
    from dlo.geometry import resample

    path = resample(nodes, spacing)
    frames = _tube_frames(path)
    angles = np.linspace(0, 2 * np.pi, ring, endpoint=False)
    dirs = np.cos(angles)[None, :, None] * frames[:, None, :, 0] + np.sin(angles)[None, :, None] * frames[:, None, :, 1]
    verts = (path[:, None, :] + radius * dirs).reshape(-1, 3)
    normals = dirs.reshape(-1, 3)
    m = len(path)
    k = np.arange(ring)
    rows = np.arange(m - 1)[:, None] * ring
    a, b = rows + k, rows + (k + 1) % ring
    c, d = a + ring, b + ring
    tris = np.concatenate([np.stack([a, b, d], -1), np.stack([a, d, c], -1)], 0).reshape(-1, 3)
    caps = []
    for end, sign, base in ((0, -1.0, 0), (m - 1, 1.0, (m - 1) * ring)):
        tip = len(verts) + len(caps)
        caps.append((path[end] + sign * radius * frames[end][:, 2], sign * frames[end][:, 2]))
        fan = np.stack([np.full(ring, tip), base + k, base + (k + 1) % ring], -1)
        tris = np.concatenate([tris, fan if sign > 0 else fan[:, [0, 2, 1]]])
    verts = np.concatenate([verts, [v for v, _ in caps]])
    normals = np.concatenate([normals, [n for _, n in caps]])
    return verts, normals, tris.astype(np.int32)


def _tube_frames(path: np.ndarray) -> np.ndarray:
    """Smooth frames (z along the path) at every vertex. The x axes are the projection of one
    fixed axis — the normal of the cable's best-fit plane, least aligned with its tangents — which
    is vectorised; a cable that runs along that axis somewhere falls back to parallel transport."""
    t = np.gradient(path, axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    helper = np.linalg.svd(t, full_matrices=False)[2][-1]
    if np.abs(t @ helper).max() > 0.9:
        _, frames = segment_frames(path)
        return np.concatenate([frames, frames[-1:]])
    x = helper - t * (t @ helper)[:, None]
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    return np.stack([x, np.cross(t, x), t], -1)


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
        """World-frame torque on every body (n_bodies x 3) for the current orientations (x y z w)
        and spins. In quaternions throughout: through rotation matrices and scipy it took 2 ms a
        step of a 31-cable bin, a sixth of the step."""
        if self._arrays is None:
            self._arrays = (
                np.asarray(self.body_i), np.asarray(self.body_j), np.asarray(self.k), np.asarray(self.c)[:, None]
            )
        bi, bj, k, c = self._arrays
        out = np.zeros((len(quats), 3))
        if len(bi) == 0:
            return out
        qi, qj = quats[bi], quats[bj]
        vi, wi, vj, wj = qi[:, :3], qi[:, 3:], qj[:, :3], qj[:, 3:]
        # q_i^-1 q_j, the rotation R_i^T R_j, on the short way round (w >= 0)
        v = wi * vj - wj * vi - np.cross(vi, vj)
        w = wi * wj + np.sum(vi * vj, axis=1, keepdims=True)
        flip = np.where(w < 0, -1.0, 1.0)
        v, w = v * flip, w * flip
        norm = np.linalg.norm(v, axis=1, keepdims=True)
        safe = np.maximum(norm, 1e-12)
        theta = v * np.where(norm > 1e-12, 2 * np.arctan2(norm, w) / safe, 2 / np.maximum(w, 1e-12))
        u = k * theta  # in body i's frame: rotate it into the world's by q_i
        t = 2 * np.cross(vi, u)
        tau = -(u + wi * t + np.cross(vi, t)) - c * (angvel[bj] - angvel[bi])
        np.add.at(out, bj, tau)
        np.add.at(out, bi, -tau)
        return out
