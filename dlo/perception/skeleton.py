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
    import cv2

    skel = np.asarray(skel, bool)
    branch = skel & (neighbour_count(skel) < 3)
    n, labels = cv2.connectedComponents(branch.astype(np.uint8), connectivity=8)
    paths = []
    ys, xs = np.nonzero(branch)
    order = np.argsort(labels[ys, xs], kind="stable")
    ys, xs = ys[order], xs[order]
    bounds = np.searchsorted(labels[ys, xs], np.arange(1, n + 1))
    H, W = skel.shape
    for k in range(1, n):
        pix = list(zip(ys[bounds[k - 1]:bounds[k]].tolist(), xs[bounds[k - 1]:bounds[k]].tolist()))
        if len(pix) < 2:
            continue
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
        xy = np.array([(x, y) for y, x in path], dtype=float)
        if path_length(xy) >= min_length:
            paths.append(xy)
    paths.sort(key=path_length, reverse=True)
    return paths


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
