"""Skeletons of binary masks as ordered pixel paths (shared by prompts and grasp selection)."""

from __future__ import annotations

import numpy as np

# neighbour steps (dy, dx), the 4-connected ones first
_STEP_ORDER = [(-1, 0), (0, -1), (0, 1), (1, 0), (-1, -1), (-1, 1), (1, -1), (1, 1)]


# scikit-image 0.26's table for its Zhang-Suen thinning (skimage.morphology.skeletonize, 2D), by
# the code of a pixel's 8 neighbours (bits NW N NE E SE S SW W = 1 2 4 ... 128): 1 removable in
# the first sub-iteration, 2 in the second, 3 in both. Not the textbook conditions: 25 entries
# differ from them, so this table is what makes the skeletons skimage's.
_ZS_TABLE = np.array([
    0, 0, 0, 1, 0, 0, 1, 3, 0, 0, 3, 1, 1, 0, 1, 3, 0, 0, 0, 0, 0, 0, 0, 0, 2, 0, 2, 0, 3, 0, 3, 3,
    0, 0, 0, 0, 0, 0, 0, 0, 3, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 2, 0, 0, 0, 3, 0, 2, 2,
    0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
    2, 0, 0, 0, 0, 0, 0, 0, 2, 0, 0, 0, 2, 0, 0, 0, 3, 0, 0, 0, 0, 0, 0, 0, 3, 0, 0, 0, 3, 0, 2, 0,
    0, 0, 3, 1, 0, 0, 1, 3, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1,
    3, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 2, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
    2, 3, 1, 3, 0, 0, 1, 3, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
    2, 3, 0, 1, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 3, 3, 0, 1, 0, 0, 0, 0, 2, 2, 0, 0, 2, 0, 0, 0,
], np.uint8)
_REMOVABLE = ((_ZS_TABLE & 1) > 0, (_ZS_TABLE & 2) > 0)  # per sub-iteration
_CODE_KERNEL = np.array([[1, 2, 4], [128, 0, 8], [64, 32, 16]], np.float32)
# a pixel's bit in the code of its neighbour in each direction NW N NE E SE S SW W: the opposite one
_BIT_SEEN_FROM = np.array([16, 32, 64, 128, 1, 2, 4, 8], np.uint8)


def skeletonize(mask: np.ndarray) -> np.ndarray:
    """The skeleton of a binary mask: the same pixels as scikit-image's ``skeletonize`` (tested).

    Zhang and Suen's thinning as scikit-image runs it: sub-iterations alternate between the two
    tables; in each, every pixel is judged on its neighbours as they were at its start, and the
    removable ones go together; it ends after a pair of sub-iterations that removed nothing.
    Here, a sub-iteration judges only the pixels whose neighbours changed since that table last
    judged them (at first, every pixel beside the background), their codes kept up to date as
    pixels go: as fast as scikit-image's compiled loop, which scans the whole image each time,
    without importing scikit-image and the scipy it pulls in (0.3-0.85 s of every command)."""
    import cv2

    mask = np.asarray(mask, bool)
    H, W = mask.shape
    padded = np.zeros((H + 2, W + 2), np.uint8)  # beyond the image is background
    padded[1:-1, 1:-1] = mask
    step = W + 2
    offsets = np.array([-step - 1, -step, -step + 1, 1, step + 1, step, step - 1, -1], np.intp)
    on = padded.ravel()
    code = cv2.filter2D(padded, -1, _CODE_KERNEL, borderType=cv2.BORDER_CONSTANT).ravel()
    edge = np.flatnonzero((on > 0) & (code != 255))  # an inner pixel (code 255) is never removable
    pending = [edge, edge]
    queued = [np.zeros(on.shape, bool), np.zeros(on.shape, bool)]
    for q in queued:
        q[edge] = True
    owner = np.empty(on.shape, np.intp)
    removed = True
    while removed:
        removed = False
        for k in (0, 1):
            judge = pending[k]
            queued[k][judge] = False
            pending[k] = judge[:0]
            judge = judge[on[judge] > 0]
            gone = judge[_REMOVABLE[k][code[judge]]]
            if not len(gone):
                continue
            removed = True
            on[gone] = 0
            for off, bit in zip(offsets, _BIT_SEEN_FROM):
                code[gone + off] -= bit  # distinct pixels per direction: no index repeats
            near = (gone[:, None] + offsets).ravel()
            near = near[on[near] > 0]
            first = np.arange(len(near))
            owner[near] = first
            near = near[owner[near] == first]  # each pixel once
            for j in (0, 1):
                new = near[~queued[j][near]]
                queued[j][new] = True
                pending[j] = np.concatenate([pending[j], new])
    return padded[1:-1, 1:-1] > 0


def neighbour_count(skel: np.ndarray) -> np.ndarray:
    import cv2

    k = np.ones((3, 3), np.float32)
    k[1, 1] = 0
    return cv2.filter2D(skel.astype(np.float32), -1, k, borderType=cv2.BORDER_CONSTANT).astype(np.int32) * skel


def skeleton_paths(skel: np.ndarray, min_length: float = 5.0) -> list[np.ndarray]:
    """The skeleton cut at its junctions into simple paths, each ordered end to end, as M x 2 (x, y).

    Junction pixels (3 or more neighbours) are left out, so the paths are the branches between
    junctions and ends; paths shorter than ``min_length`` pixels (spurs) are dropped.
    """
    paths = [p for p in _branches(np.asarray(skel, bool))[0] if path_length(p) >= min_length]
    paths.sort(key=path_length, reverse=True)
    return paths


def _branches(skel: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
    """Every branch of the skeleton (ordered x y pixels, junction pixels left out) and the
    junction pixels (bool image)."""
    import cv2

    junction = skel & (neighbour_count(skel) >= 3)
    branch = skel & ~junction
    n, labels = cv2.connectedComponents(branch.astype(np.uint8), connectivity=8)
    ys, xs = np.nonzero(branch)
    order = np.argsort(labels[ys, xs], kind="stable")
    ys, xs = ys[order], xs[order]
    bounds = np.searchsorted(labels[ys, xs], np.arange(1, n + 1))
    # Each branch pixel's neighbours as indices (-1: none), the 4-connected steps first so that
    # the trace never takes a diagonal shortcut past a pixel. A table, not a set per branch: the
    # trace runs over every skeleton pixel of every frame.
    H, W = skel.shape
    index = np.full((H + 2, W + 2), -1, np.int64)
    index[ys + 1, xs + 1] = np.arange(len(ys))
    nbrs = np.stack([index[ys + 1 + dy, xs + 1 + dx] for dy, dx in _STEP_ORDER], 1)
    degree = (nbrs >= 0).sum(1)
    table = nbrs.tolist()
    seen = [False] * len(ys)
    paths = []
    for k in range(1, n):
        lo, hi = int(bounds[k - 1]), int(bounds[k])
        ends = np.flatnonzero(degree[lo:hi] <= 1)
        cur = lo + (int(ends[0]) if len(ends) else 0)  # a closed loop has no end: start anywhere
        path = [cur]
        seen[cur] = True
        while True:
            for cur in table[cur]:
                if cur >= 0 and not seen[cur]:
                    break
            else:
                break
            seen[cur] = True
            path.append(cur)
        paths.append(np.column_stack([xs[path], ys[path]]).astype(float))
    return paths, junction


def longest_path(mask: np.ndarray, spur: float = 10.0, max_branches: int = 24) -> np.ndarray:
    """The longest continuous path through the skeleton of ``mask``, ordered end to end (M x 2,
    x y pixels; empty when the mask has no skeleton).

    The skeleton is a graph: branches are its edges, junction clusters and free ends its nodes.
    Spurs — branches shorter than ``spur`` px that end freely — are pruned first (a ragged mask
    edge or a connector's corner grows them), then the heaviest simple path is found by
    exhaustive search, which is cheap on a cable's skeleton (a handful of branches; only the
    ``max_branches`` longest are kept).
    """
    import cv2

    skel = skeletonize(mask)
    branches, junction = _branches(skel)
    if not branches:
        return np.zeros((0, 2))
    branches.sort(key=path_length, reverse=True)
    branches = branches[:max_branches]
    _, jlabel = cv2.connectedComponents(junction.astype(np.uint8), connectivity=8)
    H, W = skel.shape

    def junction_at(xy) -> int:
        x, y = int(xy[0]), int(xy[1])
        near = jlabel[max(0, y - 1):y + 2, max(0, x - 1):x + 2]
        ids = near[near > 0]
        return int(ids[0]) if len(ids) else 0

    # nodes: junction clusters by label (> 0); free ends get their own negative ids
    edges = []  # (node_a, node_b, branch index)
    for i, b in enumerate(branches):
        a, z = junction_at(b[0]), junction_at(b[-1])
        edges.append((a if a else -(2 * i + 1), z if z else -(2 * i + 2), i))
    lengths = [path_length(b) for b in branches]

    def degree(node):
        return sum((e[0] == node) + (e[1] == node) for e in edges)

    changed = True
    while changed and len(edges) > 1:
        changed = False
        for e in list(edges):
            free = e[0] < 0 or e[1] < 0
            other = e[1] if e[0] < 0 else e[0]
            if free and lengths[e[2]] < spur and (other < 0 or degree(other) >= 3):
                edges.remove(e)
                changed = True
                break

    adjacency: dict[int, list[tuple[int, int]]] = {}
    for a, z, i in edges:
        adjacency.setdefault(a, []).append((z, i))
        adjacency.setdefault(z, []).append((a, i))
    best: tuple[float, list[tuple[int, int]]] = (-1.0, [])
    budget = [20000]  # expansions: a mesh-like skeleton (a blob) must not hang the search

    def search(node, used, total, route):
        nonlocal best
        if total > best[0]:
            best = (total, list(route))
        budget[0] -= 1
        if budget[0] <= 0:
            return
        for nxt, i in adjacency.get(node, []):
            if i not in used:
                used.add(i)
                route.append((node, i))
                search(nxt, used, total + lengths[i], route)
                route.pop()
                used.discard(i)

    for start in adjacency:
        search(start, set(), 0.0, [])
    pieces = []
    for node, i in best[1]:
        b = branches[i]
        a = edges[[e[2] for e in edges].index(i)][0]
        pieces.append(b if a == node else b[::-1])
    return np.concatenate(pieces) if pieces else branches[0]


def ridge_width(dt: np.ndarray) -> float:
    """A cable's width from the distance transform of its mask: twice the median on the ridge
    (the pixels no neighbour exceeds), a skeleton's worth of samples without thinning; 0 where
    the mask is empty."""
    import cv2

    ridge = (dt > 0) & (dt >= cv2.dilate(dt, np.ones((3, 3), np.uint8)))
    return 2.0 * float(np.median(dt[ridge])) if ridge.any() else 0.0


def path_length(xy: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()) if len(xy) > 1 else 0.0


def sample_equidistant(paths: list[np.ndarray], n: int, min_path: float = np.inf) -> np.ndarray:
    """``n`` points spaced equally along the concatenated paths (never across a gap between paths).

    A path at least ``min_path`` long that none of the ``n`` fell on gets one more, at its middle:
    spaced over several cables, the ``n`` can skip a short one entirely."""
    if n <= 0 or not paths:
        return np.zeros((0, 2))
    # arc length along each path, once (not once per point)
    arcs = [np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))]) for p in paths]
    lengths = np.array([a[-1] for a in arcs])
    total = lengths.sum()
    if total <= 0:
        return np.zeros((0, 2))
    targets = (np.arange(n) + 0.5) * total / n
    starts = np.concatenate([[0.0], np.cumsum(lengths)[:-1]])
    which = np.searchsorted(starts, targets, side="right") - 1
    missed = np.setdiff1d(np.flatnonzero(lengths >= min_path), which)
    targets = np.concatenate([targets, starts[missed] + 0.5 * lengths[missed]])
    which = np.concatenate([which, missed])
    out = np.zeros((len(targets), 2))
    for k in np.unique(which).tolist():
        sel = which == k
        local = targets[sel] - starts[k]
        out[sel, 0] = np.interp(local, arcs[k], paths[k][:, 0])
        out[sel, 1] = np.interp(local, arcs[k], paths[k][:, 1])
    return out
