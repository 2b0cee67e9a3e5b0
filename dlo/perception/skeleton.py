"""Skeletons of binary masks as ordered pixel paths (shared by prompts and grasp selection)."""

from __future__ import annotations

import numpy as np

_OFFSETS = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]


def skeletonize(mask: np.ndarray) -> np.ndarray:
    from skimage.morphology import skeletonize as sk

    return sk(np.asarray(mask, bool))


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
    paths = []
    ys, xs = np.nonzero(branch)
    order = np.argsort(labels[ys, xs], kind="stable")
    ys, xs = ys[order], xs[order]
    bounds = np.searchsorted(labels[ys, xs], np.arange(1, n + 1))
    for k in range(1, n):
        pix = list(zip(ys[bounds[k - 1]:bounds[k]].tolist(), xs[bounds[k - 1]:bounds[k]].tolist()))
        members = set(pix)

        def nbrs(p):
            y, x = p
            return [(y + dy, x + dx) for dy, dx in _OFFSETS if (y + dy, x + dx) in members]

        ends = [p for p in pix if len(nbrs(p)) <= 1]
        start = ends[0] if ends else pix[0]  # a closed loop has no end: start anywhere
        path, seen, cur = [start], {start}, start
        while True:
            nxt = [q for q in nbrs(cur) if q not in seen]
            if not nxt:
                break
            # prefer the 4-connected step so diagonal shortcuts do not skip pixels
            nxt.sort(key=lambda q: abs(q[0] - cur[0]) + abs(q[1] - cur[1]))
            cur = nxt[0]
            seen.add(cur)
            path.append(cur)
        paths.append(np.array([(x, y) for y, x in path], dtype=float))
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


def path_length(xy: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()) if len(xy) > 1 else 0.0


def sample_equidistant(paths: list[np.ndarray], n: int) -> np.ndarray:
    """``n`` points spaced equally along the concatenated paths (never across a gap between paths)."""
    if n <= 0 or not paths:
        return np.zeros((0, 2))
    lengths = np.array([path_length(p) for p in paths])
    total = lengths.sum()
    if total <= 0:
        return np.zeros((0, 2))
    targets = (np.arange(n) + 0.5) * total / n
    starts = np.concatenate([[0.0], np.cumsum(lengths)[:-1]])
    out = []
    for t in targets:
        k = int(np.searchsorted(starts, t, side="right") - 1)
        p = paths[k]
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
        local = t - starts[k]
        out.append([np.interp(local, s, p[:, 0]), np.interp(local, s, p[:, 1])])
    return np.array(out)
