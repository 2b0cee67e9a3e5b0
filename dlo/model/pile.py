"""How a pile of cables lies, from the cables' centrelines (a world's truth): what makes a bin
hard to pick from is cables lying over each other and connectors against other cables, so that
lifting one drags another. The paper's bins (Sec. IV-A) were hard in this way: 29 of its 155
picks were detected entangled (Table I). These figures say how far a simulated bin is from that.

A *crossing* is a place where two cables' centrelines cross seen from above with one at least
half a diameter over the other (cables lying side by side touch without crossing). A cable lies
*under* another where such a crossing has the other on top. The *stack* at a point of a cable is
the number of cables there, itself included, whose centrelines pass within one diameter of it seen
from above and at another height: 1 on the floor alone, 3 where it lies between two others.
A connector lies *against* another cable where that cable's centreline passes within the
connector's half-size plus the cable's radius (and 2 mm) of the connector's centre."""

from __future__ import annotations

import dataclasses

import numpy as np

from dlo.geometry import resample
from dlo.model.cable import world_centrelines


@dataclasses.dataclass
class PileStats:
    cables: int
    crossings: int  # cable-over-cable crossings in the pile
    under: list[int]  # per cable: how many other cables lie over it somewhere
    max_stack: int  # the most cables stacked over one point
    stacked_share: float  # share of the cables' length with another cable over or under it
    connectors_against: int  # connectors lying against another cable
    height: float  # the pile's top over the lowest centreline, m

    def line(self) -> str:
        under = np.asarray(self.under) if self.under else np.zeros(1)
        free = int(np.sum(under == 0))
        return (f"{self.cables} cables, {self.crossings} crossings, under {under.mean():.1f} cables on average "
                f"(max {int(under.max())}), {free} with none over them, up to {self.max_stack} stacked, "
                f"{100 * self.stacked_share:.0f} % of the length on or under another, "
                f"{self.connectors_against} connectors against another cable, "
                f"{100 * self.height:.1f} cm high")

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def _crossings(a: np.ndarray, b: np.ndarray, min_dz: float) -> tuple[int, int]:
    """(crossings with a over b, with b over a) of two polylines (N x 3, M x 3) seen from above."""
    p, r = a[:-1], a[1:] - a[:-1]
    q, s = b[:-1], b[1:] - b[:-1]
    rxs = r[:, None, 0] * s[None, :, 1] - r[:, None, 1] * s[None, :, 0]
    qp = q[None, :, :2] - p[:, None, :2]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (qp[..., 0] * s[None, :, 1] - qp[..., 1] * s[None, :, 0]) / rxs
        u = (qp[..., 0] * r[:, None, 1] - qp[..., 1] * r[:, None, 0]) / rxs
    hit = (np.abs(rxs) > 1e-12) & (t >= 0) & (t < 1) & (u >= 0) & (u < 1)
    if not hit.any():
        return 0, 0
    i, j = np.nonzero(hit)
    za = p[i, 2] + t[i, j] * r[i, 2]
    zb = q[j, 2] + u[i, j] * s[j, 2]
    dz = za - zb
    return int(np.sum(dz > min_dz)), int(np.sum(dz < -min_dz))


def pile_statistics(centrelines: list[np.ndarray], diameter: float, connector_size=None) -> PileStats:
    """The pile of these cables (world centrelines, ends at the cable's ends; ``connector_size``:
    the connectors' box, length along the cable first, None for cables without)."""
    lines = [np.asarray(c, float) for c in centrelines if len(c) >= 2]
    n = len(lines)
    under = np.zeros(n, int)
    crossings = 0
    for i in range(n):
        for j in range(i + 1, n):
            i_over, j_over = _crossings(lines[i], lines[j], 0.5 * diameter)
            crossings += i_over + j_over
            under[j] += i_over > 0
            under[i] += j_over > 0
    # stacks: points every half diameter along each cable against every other cable's points
    pts = [resample(c, 0.5 * diameter) for c in lines]
    stacked_len = total = 0
    max_stack = 1 if n else 0
    for i, a in enumerate(pts):
        count = np.ones(len(a), int)
        for j, b in enumerate(pts):
            if i == j:
                continue
            d_xy = np.linalg.norm(a[:, None, :2] - b[None, :, :2], axis=2)
            near = d_xy < diameter
            dz = np.abs(a[:, None, 2] - b[None, :, 2])
            count += np.any(near & (dz > 0.5 * diameter), axis=1)
        stacked_len += int(np.sum(count > 1))
        total += len(a)
        max_stack = max(max_stack, int(count.max()))
    against = 0
    if connector_size is not None:
        length, width, height = connector_size
        reach = 0.5 * max(width, height) + 0.5 * diameter + 0.002
        for i, c in enumerate(lines):
            for end, inward in ((c[0], c[1]), (c[-1], c[-2])):
                out = end - inward
                centre = end + out / (np.linalg.norm(out) or 1.0) * (0.5 * length - 0.5 * diameter)
                if any(np.min(np.linalg.norm(pts[j] - centre, axis=1)) < reach for j in range(n) if j != i):
                    against += 1
    zs = np.concatenate(lines)[:, 2] if lines else np.zeros(1)
    return PileStats(cables=n, crossings=crossings, under=under.tolist(), max_stack=max_stack,
                     stacked_share=stacked_len / total if total else 0.0, connectors_against=against,
                     height=float(zs.max() - zs.min()))


def pile_of(world, cables: list[int] | None = None) -> PileStats:
    """The pile of a world's cables (those given, else all), from its saved state."""
    lines = world_centrelines(world)
    chosen = range(len(lines)) if cables is None else cables
    specs = [world.cables[i] for i in chosen]
    if not specs:
        return pile_statistics([], 0.0)
    return pile_statistics([lines[i] for i in chosen], max(s.diameter for s in specs), specs[0].connector_size)
