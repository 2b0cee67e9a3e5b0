"""The cable graph: a binary foreground of cables -> one ordered centre line and one mask per cable.

Where cables of one colour cross, touch or loop over themselves, nothing local tells them apart;
their continuity does. The foreground's skeleton is a graph whose edges are stretches of cable
and whose nodes are the places where cables meet. Each cable is a path through that graph that
goes *straight on* at every crossing. The method follows mBEST (Choi et al., RA-L 2023):

1. **Skeleton and width.** The foreground, its small holes filled (a highlight on a cable, the
   gap an automatic foreground leaves where two cables cross), is thinned to a one-pixel
   skeleton; its distance transform gives the cable's half-width at every skeleton pixel.
2. **Graph.** Skeleton pixels with three or more neighbours are junctions; each 8-connected
   cluster of them is a node, the runs between nodes and free ends are branches.
3. **Topological clean-up.** Spurs — branches shorter than ``spur`` widths that end freely at a
   node — are the skeleton's answer to a ragged edge or a cable's cut end and are pruned
   (shortest first; the graph is updated after each). A node left with two branches is no
   junction and joins them. Two nodes joined by a branch shorter than ``merge`` widths are one
   crossing that the skeleton split in two: they are merged, the short branch inside the
   crossing. Cables crossing at a shallow angle share a longer stretch of skeleton (up to
   ``crossing_span`` widths): its two nodes are merged where, as one crossing, their branches
   pair with less bending than at each node alone.
4. **Pairing at each crossing.** The branches meeting at a node are paired so that the total
   bending is least: each branch's direction is measured over a stretch of ``tangent`` widths
   away from the node, and a pair costs the squared turn from the one branch onto the chord
   between their ends plus the squared turn from the chord onto the other (the bending energy of
   the shortest smooth connection), plus terms for unlike width and chroma. A branch may also
   stay unpaired (a cable that ends against another, an odd number of branches), at a cost of
   ``end_bend`` degrees of bending. Every matching of up to eight branches is tried. Two free
   ends that face each other across a gap shorter than ``max_gap`` widths are paired too (a
   cable cut by a hole in the foreground).
5. **Cables.** Following the pairings from every unpaired end (and round every closed loop)
   gives each cable as an ordered path of branches; inside a crossing the centre line is the
   chord between the two branch ends.
6. **Over and under.** At a crossing of two cables the one on top is the one whose image stays
   even along its chord (the lower one's chord runs across the upper one's edges): the lower
   cable's mask leaves the crossing to the upper one, as the visible region of each does.
7. **Masks.** Every foreground pixel belongs to the cable whose centre line is nearest, if it
   lies within ``reach`` of that cable's half-widths (the median of the distance transform along
   its skeleton): the mask is the foreground itself, cut along the middle between cables, so its
   width is the cable's measured width, not a fixed one.

Score: a whole cable ends at two free ends (a cut end in the image, or the image's border) or
closes on itself; a piece of one ends where it vanishes at a crossing. The score is 0.5 plus 0.25
for every end that is a free end: 1.0 for a whole cable, 0.5 for a piece between two crossings.
No cable length enters it.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from dataclasses import field as dc_field

import numpy as np

from dlo.config import field
from dlo.perception.skeleton import _branches, path_length, ridge_width, skeletonize


@dataclass
class GraphConfig:
    spur: float = field(1.2, "skeleton branches shorter than this many cable widths that end freely are spurs")
    merge: float = field(2.0, "nodes joined by a branch shorter than this many widths are one crossing")
    crossing_span: float = field(
        8.0, "nodes joined by a branch shorter than this many widths are one crossing if, merged, their branches "
        "pair with less bending (cables crossing at a shallow angle share a long stretch of skeleton)")
    tangent: float = field(2.0, "a branch's direction at a node is measured over this many widths")
    end_bend: float = field(75.0, "a branch left unpaired at a node costs as much as a bend of this many degrees")
    doubled: float = field(1.5, "a branch between two nodes whose half-width is this many of a cable's holds two "
                           "cables side by side")
    near: float = field(0.75, "branch ends closer than this many widths are paired by their directions alone, "
                        "farther ones by the turns onto and off the chord between them")
    off_foreground: float = field(20.0, "pairing cost per share of the chord between two branch ends that lies "
                                  "outside the foreground")
    width_weight: float = field(1.0, "pairing cost per relative difference of width between two branches")
    colour_weight: float = field(0.02, "pairing cost per CIELAB unit of chroma (a*, b*) between two branches' colours "
                                 "(lightness is left out: it changes with the shading along one cable)")
    max_gap: float = field(3.0, "two free ends facing each other closer than this many widths are one cable ...")
    gap_bend: float = field(30.0, "... if the connection turns by less than this at each end, deg")
    hole: float = field(2.0, "holes in the foreground smaller than this many squared widths are filled")
    reach: float = field(2.5, "a foreground pixel belongs to the nearest cable within this many of its half-widths")


@dataclass
class Cable:
    points: np.ndarray  # M x 2 (x, y) px, the ordered centre line (chords across crossings included)
    radius: float  # half-width, px (median distance transform along its skeleton)
    ends: tuple[str, str]  # "free", "border" or "crossing" at each end; ("loop", "loop") when closed
    crossings: list[np.ndarray] = dc_field(default_factory=list)  # chords (2 x 2) where it passes a node
    under: list[np.ndarray] = dc_field(default_factory=list)  # those chords where another cable lies on top
    gaps: list[np.ndarray] = dc_field(default_factory=list)  # chords across a gap in the foreground

    @property
    def score(self) -> float:
        if self.ends == ("loop", "loop"):
            return 1.0
        return 0.5 + 0.25 * sum(e in ("free", "border") for e in self.ends)


@dataclass
class Graph:
    cables: list[Cable]
    foreground: np.ndarray  # the cleaned foreground the cables were traced in
    owner: np.ndarray  # H x W int: index of the cable each foreground pixel belongs to, -1 none


def fill_holes(mask: np.ndarray, max_area: float) -> np.ndarray:
    """``mask`` with every hole (background not connected to the border) under ``max_area`` px filled."""
    import cv2

    # the background reached from the border is no hole: flood it first, label only what is left
    H, W = mask.shape
    outside = np.pad(~mask, 1).astype(np.uint8)
    cv2.floodFill(outside, None, (0, 0), 2, flags=4)
    holes = (outside[1:-1, 1:-1] == 1).astype(np.uint8)
    if not holes.any():
        return mask
    n, labels, stats, _ = cv2.connectedComponentsWithStats(holes, connectivity=4)
    small = stats[:, cv2.CC_STAT_AREA] < max_area
    small[0] = False
    return mask | small[labels]


def trace(rgb: np.ndarray, foreground: np.ndarray, cfg: GraphConfig | None = None) -> Graph:
    """The cables in ``foreground`` (H x W bool) of ``rgb`` (for colour and over/under)."""
    import cv2

    cfg = cfg or GraphConfig()
    fg = np.asarray(foreground, bool)
    # the width before the holes are filled: twice the distance transform on its ridges (a
    # skeleton's worth of pixels, without thinning twice)
    dt = cv2.distanceTransform(fg.astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    width = ridge_width(dt) or 2.0
    filled = fill_holes(fg, cfg.hole * width * width)
    if filled.sum() != fg.sum():
        fg = filled
        dt = cv2.distanceTransform(fg.astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    skel = skeletonize(fg)
    if not skel.any():
        return Graph([], fg, np.full(fg.shape, -1, np.int32))
    width = max(2.0, 2.0 * float(np.median(dt[skel])))
    lab = _LazyLab(rgb)
    g = _SkeletonGraph(skel, dt, lab, width, cfg)
    g.clean()
    links = g.pair()
    cables = g.cables(links)
    _order_crossings(cables, lab)
    owner = _owners(cables, fg, dt.shape, cfg.reach)
    return Graph(cables, fg, owner)


class _LazyLab:
    """CIELAB of the pixels asked for only: pairing and over/under read a few thousand pixels,
    converting the whole image cost more than the rest of the pairing."""

    def __init__(self, rgb: np.ndarray):
        self.rgb = rgb

    def __getitem__(self, index) -> np.ndarray:
        import cv2

        ys, xs = index
        px = np.ascontiguousarray(self.rgb[ys, xs].reshape(-1, 1, 3))
        return cv2.cvtColor(px, cv2.COLOR_RGB2LAB).reshape(-1, 3).astype(np.float32)

    @property
    def shape(self):
        return self.rgb.shape


class _SkeletonGraph:
    """Branches (ordered pixel runs) between nodes (junction clusters) and free ends."""

    def __init__(self, skel, dt, lab, width, cfg: GraphConfig):
        import cv2

        self.dt, self.lab, self.w, self.cfg = dt, lab, width, cfg
        self.H, self.W = skel.shape
        paths, junction = _branches(skel)
        n, jl = cv2.connectedComponents(junction.astype(np.uint8), connectivity=8)
        self.node_xy = {}
        ys, xs = np.nonzero(junction)
        for k in range(1, n):
            sel = jl[ys, xs] == k
            self.node_xy[k] = np.array([xs[sel].mean(), ys[sel].mean()])
        pad = np.pad(jl, 1)
        self.branches: dict[int, np.ndarray] = {}
        self.end_node: dict[int, list[int]] = {}
        self.at: dict[int, set[tuple[int, int]]] = {k: set() for k in self.node_xy}  # node -> its branch ends
        self._length: dict[int, float] = {}
        self._next_id = 0
        self._props: dict[tuple[int, int], tuple] = {}
        self._costs: dict[tuple, float] = {}  # _link_cost's answers (merges ask the same again and again)
        self.link_cost: dict[tuple[int, int], float] = {}  # the pairing cost of each link
        self.attached: set[tuple[int, int]] = set()  # free ends joined to a crossing across a gap
        self.gap_links: set[tuple[int, int]] = set()  # ends linked across a gap in the foreground
        self.strands: set[int] = set()  # the two halves of a branch where two cables lie side by side
        for i, p in enumerate(paths):
            first, last = self._nodes_at(pad, p[0]), self._nodes_at(pad, p[-1])
            # a branch of a pixel or two may touch two nodes at each end: it joins them
            a = first[0] if first else 0
            others = [n for n in last if n != a]
            ends = [a, others[0] if others else (last[0] if last else 0)]
            if len(p) > 2 and ends == [0, 0] and np.abs(p[0] - p[-1]).max() <= 1:
                ends = [-1, -1]  # a closed loop without a junction
            self._add(p, ends)

    def _cut_at_border(self) -> bool:
        """Cables leave the image at its border; they do not turn back along it. Where two cables
        reach the border side by side, their foreground joins there and the skeleton runs from one
        into the other along the border: a branch that comes as close to the border as a cable's
        end does (the cable's disk there touches it), for no longer than a few widths, between
        stretches away from it, is two cables' ends, and is cut there into two free ends."""
        changed = False
        for b in list(self.branches):
            p = self.branches[b]
            if len(p) < 3:
                continue
            xs, ys = p[:, 0].astype(int), p[:, 1].astype(int)
            border = np.minimum(np.minimum(p[:, 0], p[:, 1]), np.minimum(self.W - 1 - p[:, 0], self.H - 1 - p[:, 1]))
            near = border <= self.dt[ys, xs] + 1.0
            if not near[1:-1].any() or near[0] or near[-1]:
                continue
            idx = np.flatnonzero(near)
            if path_length(p[idx[0]:idx[-1] + 1]) > 3.0 * self.w:
                continue  # a cable lying along the border
            if not self._runs_into_border(p, idx[0], idx[-1]):
                continue  # a loop or a bend that touches the border on its way along it
            ends = self.end_node[b]
            self._remove(b)
            self._add(p[:idx[0]], [ends[0], 0])
            self._add(p[idx[-1] + 1:], [0, ends[1]])
            changed = True
        return changed

    def _runs_into_border(self, p: np.ndarray, k0: int, k1: int) -> bool:
        """Whether path ``p`` runs into the border before index ``k0`` and out of it after ``k1``,
        each within 70 degrees of the border's normal over a cable's width, as two cables leaving
        the image do (at any angle but along it); a loop touching the border meets it at a
        glancing angle. (On Ariadne's `simple` set 60 degrees kept one of the three photos this
        cut mends, 70 all three.)"""
        mid = p[(k0 + k1) // 2]
        gaps = [mid[0], mid[1], self.W - 1 - mid[0], self.H - 1 - mid[1]]
        normal = [(-1.0, 0.0), (0.0, -1.0), (1.0, 0.0), (0.0, 1.0)][int(np.argmin(gaps))]
        step = max(2, int(round(self.w)))
        before, after = p[max(0, k0 - step)], p[min(len(p) - 1, k1 + step)]
        into, out = p[k0] - before, after - p[k1]
        cos = math.cos(math.radians(70.0))
        return (float(into @ normal) >= cos * max(np.linalg.norm(into), 1e-9)
                and float(-(out @ normal)) >= cos * max(np.linalg.norm(out), 1e-9))

    @staticmethod
    def _nodes_at(pad, xy) -> list[int]:
        """The nodes next to a branch's end pixel (none: a free end)."""
        x, y = int(xy[0]) + 1, int(xy[1]) + 1
        ids = pad[y - 1:y + 2, x - 1:x + 2]
        return sorted(set(ids[ids > 0].tolist()))

    def _add(self, p: np.ndarray, ends: list[int]) -> int:
        b = self._next_id  # never reused: ``strands`` names branches by id
        self._next_id += 1
        self.branches[b], self.end_node[b], self._length[b] = p, list(ends), path_length(p) + 1.0
        for s in (0, 1):
            if ends[s] > 0:
                self.at[ends[s]].add((b, s))
        return b

    def _remove(self, b: int) -> None:
        for s in (0, 1):
            n = self.end_node[b][s]
            if n > 0:
                self.at[n].discard((b, s))
        del self.branches[b], self.end_node[b], self._length[b]

    def ends_at(self, node: int) -> list[tuple[int, int]]:
        return sorted(self.at.get(node, ()))

    def length(self, b: int) -> float:
        return self._length[b]

    # --- clean-up ------------------------------------------------------------------------------
    def clean(self) -> None:
        """Spurs pruned, two-branch nodes dissolved, split crossings merged, until nothing changes.
        Each pass works on the whole graph: a textured background can make a skeleton of
        thousands of branches, and one change per pass would be quadratic in them."""
        for shallow in (False, True):
            for _ in range(20):
                changed = self._prune_spurs()
                changed |= self._dissolve_nodes()
                changed |= self._cut_at_border()
                changed |= self._merge_split_crossings(shallow)
                changed |= self._dissolve_nodes()
                if not changed:
                    break
            if not shallow:
                # before the long merges: a stretch where two cables lie side by side is no crossing
                self._split_doubled()

    def _prune_spurs(self) -> bool:
        limit = self.cfg.spur * self.w
        changed = False
        for b in [b for b, (a, z) in self.end_node.items() if a == 0 and z == 0 and self.length(b) < limit]:
            self._remove(b)  # a speck
            changed = True
        for n in list(self.at):
            ends = self.at[n]
            spurs = sorted((self.length(b), b) for b, s in ends
                           if self.end_node[b][1 - s] == 0 and self.length(b) < limit)
            # shortest first, while the node stays a junction: of a forked cable end one fork stays
            for _, b in spurs:
                if len(self.at[n]) <= 2:
                    break
                self._remove(b)
                changed = True
        return changed

    def _match_cost(self, ends: list[tuple[int, int]]) -> float:
        """The least bending with which ``ends`` pair at one node (see ``pair``)."""
        return self._matching(ends)[0]

    def _matching(self, ends: list[tuple[int, int]]):
        """The least-cost pairing of ``ends`` at one node: its total cost (unpaired ends at
        ``end_bend``), the pairs (indices into ``ends``) and the cost matrix."""
        cost = self._cost_matrix(ends)
        end_cost = np.radians(self.cfg.end_bend) ** 2
        pairs = _best_matching(cost, end_cost)
        return float(sum(cost[i, j] for i, j in pairs) + end_cost * (len(ends) - 2 * len(pairs))), pairs, cost

    def _overlap_fits(self, length: float, ends, pairs) -> bool:
        """Whether two cables crossing at the angle their pairs make would overlap as long as
        ``length``: at an angle t, two cables of width w lie on each other over w / tan(t / 2)."""
        if len(pairs) != 2:
            return False
        (i1, j1), (i2, j2) = pairs
        d1 = self._end_props(*ends[j1])[0] - self._end_props(*ends[i1])[0]
        d2 = self._end_props(*ends[j2])[0] - self._end_props(*ends[i2])[0]
        t = _angle(d1, d2)
        t = min(t, np.pi - t)
        return length <= 1.5 * self.w / max(np.tan(t / 2), 1e-3) + self.w

    def _merge_split_crossings(self, shallow: bool) -> bool:
        changed = False
        for b in list(self.branches):
            if b not in self.branches:
                continue
            a, z = self.end_node[b]
            if a <= 0 or z <= 0:
                continue
            if self.length(b) >= self.cfg.merge * self.w:
                if not shallow or a == z or b in self.strands or self.length(b) >= self.cfg.crossing_span * self.w:
                    continue
                # A crossing the skeleton split leaves an odd node on each side (two cables in,
                # the shared stretch out); two nodes where every cable can go on are two crossings.
                if len(self.at[a]) % 2 == 0 and len(self.at[z]) % 2 == 0:
                    continue
                # Two cables crossing at a shallow angle share a stretch of skeleton as long as
                # several widths: one crossing if, as one, its branches pair with less bending.
                inner = {(b, 0), (b, 1)}
                outer = [e for e in self.ends_at(a) + self.ends_at(z) if e not in inner]
                if len(outer) > 8:
                    continue
                merged, pairs, _ = self._matching(outer)
                if (merged >= self._match_cost(self.ends_at(a)) + self._match_cost(self.ends_at(z))
                        or not self._overlap_fits(self.length(b), outer, pairs)):
                    continue
            # a short branch from a node back to itself is a hole inside a crossing
            self._remove(b)
            if a != z:
                la, lz = len(self.at[a]), len(self.at[z])
                self.node_xy[a] = (self.node_xy[a] * la + self.node_xy[z] * lz) / max(la + lz, 1)
                for bb, ss in self.at.pop(z):
                    self.end_node[bb][ss] = a
                    self.at[a].add((bb, ss))
                del self.node_xy[z]
            changed = True
        return changed

    def _split_doubled(self) -> None:
        """A branch between two nodes as wide as two cables holds two, lying side by side: it
        becomes two strands, each half its width off the skeleton on either side, so that each
        cable that enters it can leave it on its own side.

        Two nodes of three branches each, joined by two of them, are a loop whose way out runs
        beside its way in, or on it: one cable can pass them only along the shorter branch twice
        (four odd ends cannot be one path otherwise), so that branch is two strands however wide
        it is (the two may lie right on each other)."""
        for b in list(self.branches):
            a, z = self.end_node[b]
            p = self.branches[b]
            if a <= 0 or z <= 0 or a == z or len(p) < 3:
                continue
            r = float(np.median(self.dt[p[:, 1].astype(int), p[:, 0].astype(int)]))
            twins = [bb for bb, _ in self.ends_at(a) if bb != b and sorted(self.end_node[bb]) == sorted((a, z))]
            loop_beside = (len(self.at[a]) == 3 and len(self.at[z]) == 3 and len(twins) == 1
                           and self.length(twins[0]) > self.length(b))
            if not loop_beside and r < self.cfg.doubled * 0.5 * self.w:
                continue
            t = np.gradient(p, axis=0)
            t = np.apply_along_axis(lambda v: np.convolve(v, np.ones(5) / 5, mode="same"), 0, t)
            n = np.column_stack([-t[:, 1], t[:, 0]]) / np.maximum(np.linalg.norm(t, axis=1), 1e-9)[:, None]
            self._remove(b)
            for side in (0.5, -0.5):
                q = p + side * r * n
                q[:, 0] = np.clip(q[:, 0], 0, self.W - 1)
                q[:, 1] = np.clip(q[:, 1], 0, self.H - 1)
                self.strands.add(self._add(q, [a, z]))

    def _dissolve_nodes(self) -> bool:
        changed = False
        for n in list(self.at):
            ends = self.ends_at(n)
            if len(ends) > 2:
                continue
            changed = True
            del self.at[n]
            if len(ends) == 1:
                (b, s), = ends
                self.end_node[b][s] = 0
                self.branches[b] = _with_end(self.branches[b], s, self.node_xy[n])
                self._props.pop((b, 0), None)
                self._props.pop((b, 1), None)
                self._costs = {k: v for k, v in self._costs.items() if k[0][0] != b and k[1][0] != b}
                self._length[b] = path_length(self.branches[b]) + 1.0
            elif len(ends) == 2 and ends[0][0] == ends[1][0]:  # a loop through a junction only it made
                self.end_node[ends[0][0]] = [-1, -1]
            elif len(ends) == 2:
                (b1, s1), (b2, s2) = ends
                p1 = self.branches[b1] if s1 == 1 else self.branches[b1][::-1]  # ... ending at n
                p2 = self.branches[b2] if s2 == 0 else self.branches[b2][::-1]  # starting at n
                far1, far2 = self.end_node[b1][1 - s1], self.end_node[b2][1 - s2]
                for b in (b1, b2):
                    self.end_node[b] = [0, 0]  # n is gone; the far ends are re-indexed below
                self._remove(b1)
                self._remove(b2)
                for far, b, s in ((far1, b1, 1 - s1), (far2, b2, 1 - s2)):
                    if far > 0:
                        self.at[far].discard((b, s))
                self._add(np.concatenate([p1, _segment(p1[-1], p2[0])[1:-1], p2]), [far1, far2])
            del self.node_xy[n]
        return changed

    # --- pairing ---------------------------------------------------------------------------------
    def _end_props(self, b: int, s: int):
        """Position, outward direction (away from the node, into the branch), radius and colour of
        a branch at one end (kept per branch end: merges, gaps and pairing ask again and again)."""
        key = (b, s)
        if key not in self._props:
            self._props[key] = self._measure_end(b, s)
        return self._props[key]

    def _measure_end(self, b: int, s: int):
        p = self.branches[b] if s == 0 else self.branches[b][::-1]
        span = max(3.0, self.cfg.tangent * self.w)
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
        # skip the first half-width: the skeleton bends towards the node there
        a0 = min(0.5 * self.w, 0.3 * arc[-1])
        a1 = min(a0 + span, arc[-1])
        q0 = np.array([np.interp(a0, arc, p[:, 0]), np.interp(a0, arc, p[:, 1])])
        q1 = np.array([np.interp(a1, arc, p[:, 0]), np.interp(a1, arc, p[:, 1])])
        u = q1 - q0
        nu = np.linalg.norm(u)
        u = u / nu if nu > 1e-6 else np.array([1.0, 0.0])
        stretch = p[(arc >= a0) & (arc <= a1)].astype(int)
        if len(stretch) == 0:
            stretch = p[:1].astype(int)
        xs, ys = stretch[:, 0], stretch[:, 1]
        radius = float(np.median(self.dt[ys, xs]))
        colour = np.median(self.lab[ys, xs], axis=0)
        return p[0], u, radius, colour

    def _pair_cost(self, ei, ej, across_gap: bool = False) -> float:
        # scalar arithmetic: a node's pairing asks this for every pair of its branches, and numpy's
        # per-call overhead on 2-vectors was half the segmenter's time
        pi, ui, ri, ci = ei
        pj, uj, rj, cj = ej
        dx, dy = float(pj[0] - pi[0]), float(pj[1] - pi[1])
        nd = math.hypot(dx, dy)
        uix, uiy, ujx, ujy = float(ui[0]), float(ui[1]), float(uj[0]), float(uj[1])
        # ends closer than a cable's width: the chord between them says nothing of the direction
        if nd < self.cfg.near * self.w:
            bend = _angle2(-uix, -uiy, ujx, ujy) ** 2
        else:
            dx, dy = dx / nd, dy / nd
            bend = _angle2(-uix, -uiy, dx, dy) ** 2 + _angle2(dx, dy, ujx, ujy) ** 2
            # inside a crossing a cable runs through the foreground: a chord across background
            # joins two cables that only meet at the crossing's far sides
            if not across_gap:
                seg = np.round(_segment(pi, pj)).astype(int)
                bend += self.cfg.off_foreground * float(np.count_nonzero(self.dt[seg[:, 1], seg[:, 0]] <= 0)) / len(seg)
        dc = math.hypot(float(ci[1] - cj[1]), float(ci[2] - cj[2]))
        return (bend + self.cfg.width_weight * abs(ri - rj) / max(ri, rj, 1e-6) + self.cfg.colour_weight * dc)

    def _cost_matrix(self, ends) -> np.ndarray:
        # A branch that leaves a node and comes back to it is a loop of a cable crossing (or
        # touching) itself: its two ends are never paired with each other, which would make a
        # ring of it. Cables are open curves; the loop belongs to the cable that passes the node.
        return np.array([[self._link_cost(a, b) if a[0] != b[0] else np.inf for b in ends] for a in ends])

    def pair(self) -> dict[tuple[int, int], tuple[int, int]]:
        """Which branch end continues into which (both directions)."""
        links: dict[tuple[int, int], tuple[int, int]] = {}
        self._attach_ends()
        for n in list(self.node_xy):
            ends = self.ends_at(n)
            if len(ends) < 2:
                continue
            _, pairs, cost = self._matching(ends)
            for i, j in pairs:
                links[ends[i]] = ends[j]
                links[ends[j]] = ends[i]
                self.link_cost[ends[i]] = self.link_cost[ends[j]] = float(cost[i, j])
                if ends[i] in self.attached or ends[j] in self.attached:
                    self.gap_links |= {ends[i], ends[j]}
        self._open_rings(links)
        self._close_lassos(links)
        self._bridge_gaps(links)
        return links

    def _open_rings(self, links) -> None:
        """Pairings made node by node can close a chain of branches into a ring, but a cable is an
        open curve. A ring that passes a node where another cable passes too is a loop of that
        cable (the two go straight on there, but one cable could not pass both ways otherwise):
        it is spliced into it, at the node and in the way that bends least. A ring that meets
        no other cable is opened at its most bent link."""
        seen: set[int] = set()
        for b0 in list(self.branches):
            if b0 in seen or self.end_node[b0] == [-1, -1]:
                continue
            chain, e = [], (b0, 0)
            while True:  # walk from (b0, 0) through the other end of each branch
                seen.add(e[0])
                out = (e[0], 1 - e[1])
                nxt = links.get(out)
                if nxt is None:
                    break
                chain.append(out)
                if nxt[0] == b0:
                    if not self._splice(chain, links):
                        worst = max(chain, key=lambda x: self.link_cost.get(x, 0.0))
                        other = links.pop(worst)
                        links.pop(other, None)
                        self.gap_links -= {worst, other}
                    break
                if nxt[0] in seen:
                    break
                e = nxt

    def _close_lassos(self, links) -> None:
        """A chain of branches that leaves a node and comes back to it, unpaired at both ends, is
        a loop whose two ends the node's pairing could not join to each other (a hairpin costs
        more than two ends left over): a cable does not end twice in one crossing. Where another
        cable passes that node, the loop is its loop and is spliced into it like a ring."""
        for n, at in self.at.items():
            for a in sorted(e for e in at if e not in links):
                if a in links:  # spliced in the meantime
                    continue
                chain, e = [], a
                while True:
                    out = (e[0], 1 - e[1])
                    chain.append(e)
                    nxt = links.get(out)
                    if nxt is None or len(chain) > len(self.branches):
                        break
                    e = nxt
                z = out
                if z == a or z in links or self.end_node[z[0]][z[1]] != n:
                    continue
                links[a], links[z] = z, a  # the loop closed at its node, then spliced
                ring = [(b, 1 - s) for b, s in chain]
                if not self._splice(ring, links, only=z):
                    del links[a], links[z]

    def _link_cost(self, a, b) -> float:
        """The cost of continuing branch end ``a`` into ``b`` (an end joined to its crossing across
        a gap in the foreground pays nothing for the chord's stretch outside it)."""
        gap = a in self.attached or b in self.attached
        key = (a, b, gap)
        if key not in self._costs:
            self._costs[key] = self._pair_cost(self._end_props(*a), self._end_props(*b), gap)
        return self._costs[key]

    def _splice(self, ring: list[tuple[int, int]], links, only: tuple[int, int] | None = None) -> bool:
        """Join ``ring`` (the ends leaving each of its branches, each linked to the next) into
        a cable passing one of its nodes, opening it at its link from ``only`` where that is
        given; False where none passes."""
        on_ring = {b for b, _ in ring}
        best = None
        for x in ring:
            if only is not None and x != only:
                continue
            y = links[x]
            n = self.end_node[x[0]][x[1]]
            if n <= 0 or self.end_node[y[0]][y[1]] != n:
                continue
            for u in self.at[n]:
                v = links.get(u)
                if v is None or u[0] in on_ring or v[0] in on_ring or u > v:
                    continue
                before = self._link_cost(x, y) + self._link_cost(u, v)
                for (p, q), (r, t) in (((u, x), (y, v)), ((u, y), (x, v))):
                    extra = self._link_cost(p, q) + self._link_cost(r, t) - before
                    if best is None or extra < best[0]:
                        best = (extra, (p, q), (r, t))
        if best is None:
            return False
        for p, q in best[1:]:
            links[p], links[q] = q, p
            self.link_cost[p] = self.link_cost[q] = self._link_cost(p, q)
        return True

    def _attach_ends(self) -> None:
        """A free end that points at a crossing close ahead is cut from it by a gap in the
        foreground (the shadow an upper cable casts on the lower one beside it): it joins that
        crossing's pairing."""
        radius = self.cfg.max_gap * self.w
        limit = np.radians(self.cfg.gap_bend)
        nodes = list(self.node_xy)
        if not nodes:
            return
        centres = np.array([self.node_xy[n] for n in nodes])
        for b, ns in list(self.end_node.items()):
            for s in (0, 1):
                if ns[s] != 0 or self._at_border(self.branches[b][0 if s == 0 else -1]):
                    continue
                p, u, *_ = self._end_props(b, s)
                v = centres - p
                d = np.linalg.norm(v, axis=1)
                ahead = np.arccos(np.clip(-(v @ u) / np.maximum(d, 1e-9), -1, 1))
                ok = (d < radius) & (d > 0.5 * self.w) & (ahead < limit) & (np.array(nodes) != ns[1 - s])
                if ok.any():
                    n = nodes[int(np.argmin(np.where(ok, d, np.inf)))]
                    ns[s] = n
                    self.at[n].add((b, s))
                    self.attached.add((b, s))

    def _bridge_gaps(self, links) -> None:
        free = [(b, s) for b, ns in self.end_node.items() for s in (0, 1) if ns[s] == 0
                and not self._at_border(self.branches[b][0 if s == 0 else -1])]
        if len(free) < 2:
            return
        props = [self._end_props(*e) for e in free]
        P = np.array([p[0] for p in props], float)
        U = np.array([p[1] for p in props], float)
        pairs = _close_pairs(P, self.cfg.max_gap * self.w)
        i, j = pairs[:, 0], pairs[:, 1]
        keep = np.array([free[a][0] != free[b][0] for a, b in pairs], bool).reshape(-1)
        i, j = i[keep], j[keep]
        d = P[j] - P[i]
        nd = np.maximum(np.linalg.norm(d, axis=1), 1e-9)
        d /= nd[:, None]
        # the turn from each end onto the chord between them: both small when they face each other
        a1 = np.arccos(np.clip(-(U[i] * d).sum(1), -1, 1))
        a2 = np.arccos(np.clip((U[j] * d).sum(1), -1, 1))
        limit = np.radians(self.cfg.gap_bend)
        ok = (a1 < limit) & (a2 < limit)
        for k in np.argsort(a1 ** 2 + a2 ** 2):
            if not ok[k]:
                continue
            e1, e2 = free[i[k]], free[j[k]]
            if e1 not in links and e2 not in links:
                links[e1], links[e2] = e2, e1
                self.gap_links |= {e1, e2}

    def _at_border(self, xy) -> bool:
        m = max(2.0, 0.5 * self.w)
        return xy[0] < m or xy[1] < m or xy[0] > self.W - 1 - m or xy[1] > self.H - 1 - m

    # --- cables ------------------------------------------------------------------------------------
    def cables(self, links) -> list[Cable]:
        done: set[int] = set()
        out = []
        starts = [(b, s) for b, ns in self.end_node.items() for s in (0, 1)
                  if (b, s) not in links and ns[s] != -1]
        # unpaired ends first, then whatever is left (closed loops through crossings, true loops)
        for start in starts + [(b, 0) for b in self.branches]:
            if start[0] in done:
                continue
            out.append(self._follow(start, links, done))
        return out

    def _follow(self, start, links, done) -> Cable:
        pieces, chords, radii, gaps = [], [], [], []
        b, s = start
        first_end = self._end_kind(b, s, links)
        last_end = "loop"
        while True:
            done.add(b)
            p = self.branches[b] if s == 0 else self.branches[b][::-1]
            pieces.append(p)
            radii.append(self.dt[p[:, 1].astype(int), p[:, 0].astype(int)])
            other = (b, 1 - s)
            nxt = links.get(other)
            if nxt is None or self.end_node[b] == [-1, -1]:
                last_end = "loop" if self.end_node[b] == [-1, -1] else self._end_kind(*other, links)
                break
            nb, ns = nxt
            q = self.branches[nb] if ns == 0 else self.branches[nb][::-1]
            chord = np.array([p[-1], q[0]])
            chords.append(chord)
            if other in self.gap_links:
                gaps.append(chord)
            pieces.append(_segment(p[-1], q[0])[1:-1])
            if nb in done:  # back at the start: a closed loop through crossings
                first_end = last_end = "loop"
                break
            b, s = nb, ns
        if first_end == "loop" or last_end == "loop":
            first_end = last_end = "loop"
        pts = np.concatenate([x for x in pieces if len(x)])
        r = np.concatenate(radii)
        # the half-width is measured away from crossings, where the distance transform sees the other cable
        return Cable(pts, float(np.median(r)) if len(r) else 0.5 * self.w, (first_end, last_end), chords, gaps=gaps)

    def _end_kind(self, b, s, links) -> str:
        if self.end_node[b][s] > 0:
            return "crossing"
        if (b, s) in links:
            return "crossing"
        xy = self.branches[b][0 if s == 0 else -1]
        return "border" if self._at_border(xy) else "free"


def _order_crossings(cables: list[Cable], lab: np.ndarray) -> None:
    """At each pair of chords that cross, the one whose image varies more along it lies under."""
    chords = [(k, c) for k, cab in enumerate(cables) for c in cab.crossings]
    for (k1, c1), (k2, c2) in itertools.combinations(chords, 2):
        if not _chords_cross(c1, c2):
            continue
        v1, v2 = _variation(lab, c1), _variation(lab, c2)
        lower, chord = (k1, c1) if v1 > v2 else (k2, c2)
        cables[lower].under.append(chord)


def _chords_cross(a, b) -> bool:
    def side(p, q, r):
        return np.sign((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]))

    return (side(a[0], a[1], b[0]) != side(a[0], a[1], b[1])
            and side(b[0], b[1], a[0]) != side(b[0], b[1], a[1]))


def _variation(lab: np.ndarray, chord: np.ndarray) -> float:
    seg = _segment(chord[0], chord[1])
    H, W = lab.shape[:2]
    xs = np.clip(np.round(seg[:, 0]).astype(int), 0, W - 1)
    ys = np.clip(np.round(seg[:, 1]).astype(int), 0, H - 1)
    v = lab[ys, xs]
    return float(np.abs(np.diff(v, axis=0)).sum(1).mean()) if len(v) > 1 else 0.0


def _owners(cables: list[Cable], fg: np.ndarray, shape, reach: float) -> np.ndarray:
    """Per foreground pixel, the cable whose centre line is nearest within its half-width
    (+ margin); a crossing belongs to the cable on top."""
    import cv2

    H, W = shape
    owner = np.full((H, W), -1, np.int32)
    if not cables:
        return owner
    line = np.zeros((H, W), np.int32)  # cable index + 1 on each centre-line pixel
    for k, c in enumerate(cables):
        xs = np.clip(np.round(c.points[:, 0]).astype(int), 0, W - 1)
        ys = np.clip(np.round(c.points[:, 1]).astype(int), 0, H - 1)
        line[ys, xs] = k + 1
    # the lower cable's chords are not its centre line where it is hidden: the upper one owns that
    for k, c in enumerate(cables):
        for chord in c.under:
            seg = np.round(_segment(chord[0], chord[1])).astype(int)
            xs, ys = np.clip(seg[:, 0], 0, W - 1), np.clip(seg[:, 1], 0, H - 1)
            hidden = line[ys, xs] == k + 1
            line[ys[hidden], xs[hidden]] = 0
    for k, c in enumerate(cables):  # an upper cable's chord is drawn last: it wins the crossing
        for chord in c.crossings:
            if not any(chord is u for u in c.under):
                seg = np.round(_segment(chord[0], chord[1])).astype(int)
                line[np.clip(seg[:, 1], 0, H - 1), np.clip(seg[:, 0], 0, W - 1)] = k + 1
    dist, nearest = cv2.distanceTransformWithLabels((line == 0).astype(np.uint8), cv2.DIST_L2, 5,
                                                    labelType=cv2.DIST_LABEL_PIXEL)
    zy, zx = np.nonzero(line)
    lut = np.zeros(int(nearest.max()) + 1, np.int32)
    lut[nearest[zy, zx]] = line[zy, zx] - 1
    who = lut[nearest]
    # inside a crossing the nearest centre line may be a chord a few half-widths away
    radius = np.array([c.radius for c in cables]) * reach + 1.0
    ok = fg & (dist <= radius[who])
    owner[ok] = who[ok]
    # where a link crosses a gap in the foreground the cable is there, only darker (in a shadow)
    for k, c in enumerate(cables):
        for chord in c.gaps:
            pad = int(np.ceil(c.radius)) + 2
            x0, y0 = np.maximum(np.floor(chord.min(0)).astype(int) - pad, 0)
            x1, y1 = np.minimum(np.ceil(chord.max(0)).astype(int) + pad + 1, (W, H))
            band = np.zeros((y1 - y0, x1 - x0), np.uint8)
            a, b = np.round(chord - (x0, y0)).astype(int)
            cv2.line(band, (int(a[0]), int(a[1])), (int(b[0]), int(b[1])), 1, max(1, int(round(2 * c.radius))))
            view = owner[y0:y1, x0:x1]
            fill = (band > 0) & (view < 0) & ~fg[y0:y1, x0:x1]
            view[fill] = k
    return owner


def _close_pairs(points: np.ndarray, radius: float) -> np.ndarray:
    """Index pairs (i < j) of points closer than ``radius``, by a grid of ``radius`` cells (a
    textured background leaves thousands of free ends; scipy's tree costs a quarter second to import)."""
    cells: dict[tuple[int, int], list[int]] = {}
    keys = np.floor(points / max(radius, 1e-9)).astype(int)
    for i, (cx, cy) in enumerate(keys.tolist()):
        cells.setdefault((cx, cy), []).append(i)
    out = []
    for (cx, cy), members in cells.items():
        near = [j for dx in (-1, 0, 1) for dy in (-1, 0, 1) for j in cells.get((cx + dx, cy + dy), ())]
        for i in members:
            for j in near:
                if j > i and (points[i, 0] - points[j, 0]) ** 2 + (points[i, 1] - points[j, 1]) ** 2 < radius ** 2:
                    out.append((i, j))
    return np.array(sorted(out), int).reshape(-1, 2)


def _best_matching(cost: np.ndarray, end_cost: float) -> list[tuple[int, int]]:
    """The pairs of a least-cost matching (each index in at most one pair, unpaired ones costing
    ``end_cost``): exhaustive up to eight, greedy beyond."""
    n = len(cost)
    if n > 8:
        pairs, used = [], set()
        for c, i, j in sorted((cost[i, j], i, j) for i in range(n) for j in range(i + 1, n)):
            if c < 2 * end_cost and i not in used and j not in used:
                pairs.append((i, j))
                used |= {i, j}
        return pairs

    best = (np.inf, [])

    def search(left: tuple[int, ...], total: float, pairs: list):
        nonlocal best
        if total >= best[0]:
            return
        if not left:
            best = (total, list(pairs))
            return
        i, rest = left[0], left[1:]
        search(rest, total + end_cost, pairs)
        for j in rest:
            pairs.append((i, j))
            search(tuple(x for x in rest if x != j), total + cost[i, j], pairs)
            pairs.pop()

    search(tuple(range(n)), 0.0, [])
    return best[1]


def _angle(u, v) -> float:
    return _angle2(float(u[0]), float(u[1]), float(v[0]), float(v[1]))


def _angle2(ux: float, uy: float, vx: float, vy: float) -> float:
    """The angle between (ux, uy) and (vx, vy), radians."""
    c = (ux * vx + uy * vy) / max(math.hypot(ux, uy) * math.hypot(vx, vy), 1e-12)
    return math.acos(min(1.0, max(-1.0, c)))


def _segment(a, b) -> np.ndarray:
    """Points every pixel from a to b, both included."""
    n = max(int(np.ceil(np.max(np.abs(np.asarray(b, float) - a)))), 1)
    t = np.linspace(0, 1, n + 1)[:, None]
    return np.asarray(a, float) * (1 - t) + np.asarray(b, float) * t


def _with_end(p: np.ndarray, s: int, xy) -> np.ndarray:
    """Branch ``p`` extended at end ``s`` to the point ``xy`` (a node that is no longer one)."""
    if s == 0:
        return np.concatenate([_segment(xy, p[0])[:-1], p])
    return np.concatenate([p, _segment(p[-1], xy)[1:]])


def masks_for_prompts(graph: Graph, prompt_xy: np.ndarray) -> tuple[list[np.ndarray], list[float]]:
    """Each prompt selects the cable whose centre line it lies on: that cable's mask and score."""
    masks, scores, cache = [], [], {}
    H, W = graph.owner.shape
    for x, y in np.asarray(prompt_xy, float).reshape(-1, 2):
        if not graph.cables:
            masks.append(np.zeros((H, W), bool))
            scores.append(0.0)
            continue
        k = int(np.argmin([np.min(np.hypot(c.points[:, 0] - x, c.points[:, 1] - y)) for c in graph.cables]))
        if k not in cache:
            cache[k] = graph.owner == k
        masks.append(cache[k])
        scores.append(graph.cables[k].score)
    return masks, scores
