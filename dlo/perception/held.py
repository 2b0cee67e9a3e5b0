"""The held cable's 3D shape from an inclined RGB-D view (paper, Sec. III-B, Algorithm 2).

1. **Where to look** (``candidate_region``): every pixel with depth is a 3D point; the held
   cable's points lie within ``reach`` of the gripper's TCP (from proprioception, not from the
   truth), above the table, outside the gripper's own volume (fingers, body, and the wrist above
   it, from the gripper's geometry). Of those, the connected regions that come within
   ``near_gripper`` of the TCP are where the cable leaves the jaws.
2. **Prompts and masks**: N prompts spread over the skeleton of that region (farthest-point
   sampling: every branch gets some), one mask per
   prompt from the segmenter (embedded or SAM2, the top view's machinery), Algorithm 1; the
   masks that reach the gripper are the held cable (a mask of something else in reach, a Panda
   or the board, does not). Pixels of another colour than the mask's median are dropped: where
   the walk passes behind a finger it takes some of the finger's dark top along.
3. **Raw points S^** (``raw_pieces``): each connected piece of the mask -> its skeleton's longest
   path (the top view's machinery) -> each pixel's depth as the median of the mask's valid depths
   in a ``depth_window`` square (the D435's noise is ~3 mm per pixel at 0.75 m) -> lifted to the
   cable's axis, one radius beyond the seen surface along the ray; an ordered polyline per piece.
4. **DBSCAN** (eps, min samples: the authors' 0.02 m and 10) labels the points: clusters are the
   unoccluded segments, noise points (isolated depth outliers) are dropped. Each piece splits
   into runs of one label.
5. **Order** (``chain``): the paper sorts the clusters along their principal axis (PCA). A held
   cable sags on both sides of the jaws and folds back along that axis (both ends may hang down
   side by side), so the runs are chained instead: the order and orientations with the least
   total length of the gaps between them — the paper's order wherever the cable runs
   monotonically along its axis — read from the end lower on the principal axis.
6. **Bridging** (``bridge``): a gap longer than ``gap_min`` between consecutive runs is filled by
   a polynomial of order ``poly_order`` per coordinate, fitted over ``poly_support`` points on
   each side against chord length, evaluated at ``poly_fill`` points: the stretch hidden by the
   gripper is where the grasp is (Algorithm 2 matches the tactile grasp centre there).
7. The joined shape S~ is resampled uniformly; every point records whether it was observed or
   bridged.
8. **Where the jaws are seen** (``jaws_offset``): the middle of the gripper body's visible width
   along the cable, against where proprioception puts it: how far along the cable the view has
   drifted, which the cable's own shape cannot tell (stages/correct.py uses it).

Far from the jaws, where one point of the cable is wanted and it hangs clear of everything
(``free_part_at``, the mount's join): the largest piece of the view in a vertical slab across the
cable, lifted onto the axis and read on a line through it; no mask, no chain to the jaws.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from dlo.config import field
from dlo.errors import InputError
from dlo.geometry import Intrinsics, arc_length, is_rigid, pixel_points, resample, smooth
from dlo.perception.segmenter import SegmentConfig
from dlo.schema import Frame, HeldShape, TactileFrame
from dlo.world import BIN_CABLE_DIAMETER, GripperSpec


def _inclined_segment() -> SegmentConfig:
    """The segmenter for the inclined view of a held cable: a cable hanging from the jaws runs away
    from the camera steeply (a vertical cable seen at 45 deg rises by its length's range over 0.7 of
    it), and the D435's depth is noisier than the rc_visard's."""
    base = SegmentConfig()
    return dataclasses.replace(
        base, n_prompts=16, min_mask_area=400, reuse_radius=3.0,
        # no connector growth: at the jaws it took the dark fingers for a connector
        # a single cable with the D435's ~3 mm noise: the height tolerance may reach a diameter
        # (capped at 0.45 of it, the walks on a hanging cable stopped every few centimetres), and
        # at the prompt 1.5 diameters (a cable hanging away from the camera recedes that much
        # across a few pixels, and walks from its prompts did not start)
        embedded=dataclasses.replace(base.embedded, max_slope=3.0, dz_step=0.008, dz_cap=1.0, max_jump=0.010,
                                     start_tolerance=1.5,
                                     connector_length=0.0))


@dataclass
class ReconstructConfig:
    cable_diameter: float = field(BIN_CABLE_DIAMETER, "diameter of the held cable, m: the axis lies a radius "
                                  "beyond the seen surface")
    reach: float = field(0.45, "the held cable's points lie within this of the TCP, m (its free length)")
    table_clearance: float = field(0.03, "... and this far above the table, m (the board, the clips)")
    near_gripper: float = field(0.07, "a region of the image is the held cable's where it comes this near the TCP, m")
    gripper_margin: float = field(0.02, "the gripper's volume is inflated by this before it is cut out, m: more than "
                                  "the inclined camera's calibration error (its points and the TCP disagree by that)")
    depth_window: int = field(5, "each skeleton pixel's depth: median of the mask's valid depths in this square, px")
    prune: int = field(5, "skeleton ends pruned by min(prune, n/4) pixels (the raw points keep the cable's ends)")
    spur: float = field(10.0, "skeleton branches shorter than this that end freely are spurs, px")
    min_piece: int = field(60, "mask pieces smaller than this are not lifted, px")
    dbscan_eps: float = field(0.02, "DBSCAN neighbourhood radius, m", "Alg. 2; authors' implementation", gt=0)
    dbscan_min_samples: int = field(10, "DBSCAN core-point threshold T_n", "Alg. 2; authors' implementation")
    gap_min: float = field(0.01, "gaps longer than this are bridged by a polynomial, m", "authors' implementation")
    max_bridge: float = field(0.12, "gaps longer than this are not bridged: the shape is the chain of stretches "
                              "around the jaws up to such a gap, m")
    poly_order: int = field(5, "order of the bridging polynomial", "authors' implementation")
    poly_support: int = field(20, "points taken on each side of a gap for the fit (at `run_spacing`)",
                              "authors' implementation")
    run_spacing: float = field(0.002, "the observed stretches are resampled at this before bridging, m: 20 "
                               "support points reach 4 cm into each side (at 5 mm, 10 cm of a drooping end "
                               "bent the fit, and the bridge missed the grasp by 4.4 mm instead of 3.0)")
    poly_fill: int = field(100, "points that fill a bridged gap", "authors' implementation")
    spacing: float = field(0.005, "point spacing of the reconstructed shape, m", gt=0)
    segment: SegmentConfig = field(_inclined_segment(), "the segmenter on the inclined view (prompts: step 2)")


WRIST_RADIUS = 0.09  # m: the F/T sensor, flange and wrist above the gripper body lie within this of its axis


@dataclass
class Estimate:
    points: np.ndarray  # N x 3, uniform spacing
    observed: np.ndarray  # N bool
    raw: np.ndarray  # S^: M x 3
    labels: np.ndarray  # M: DBSCAN label, -1 noise
    clusters: int


def gripper_zone(p_tcp: np.ndarray, gripper: GripperSpec, margin: float) -> np.ndarray:
    """Which TCP-frame points (... x 3; z towards the fingertips) lie in the gripper's volume:
    the fingers at full stroke, the body, and the wrist above the body, inflated by ``margin``."""
    x, y, z = p_tcp[..., 0], p_tcp[..., 1], p_tcp[..., 2]
    tips = gripper.tcp_above_tips
    root = -(gripper.finger_length - tips)  # where the fingers leave the body
    top = root - gripper.body_size[2]
    fingers = ((np.abs(x) < gripper.stroke / 2 + gripper.finger_thickness + margin)
               & (np.abs(y) < gripper.finger_width / 2 + margin) & (z < tips + margin) & (z > root - margin))
    body = ((np.abs(x) < gripper.body_size[0] / 2 + margin) & (np.abs(y) < gripper.body_size[1] / 2 + margin)
            & (z <= root + margin) & (z > top - margin))
    wrist = (z <= top + margin) & (np.hypot(x, y) < WRIST_RADIUS + margin)
    return fingers | body | wrist


def in_tcp_frame(points: np.ndarray, T_world_tcp: np.ndarray) -> np.ndarray:
    """World points (... x 3) in the TCP frame (NaN stays NaN)."""
    T = np.asarray(T_world_tcp, float)
    return (points - T[:3, 3]) @ T[:3, :3]


def candidate_region(points: np.ndarray, p_tcp: np.ndarray, gripper: GripperSpec, *, reach: float,
                     table_clearance: float, near_gripper: float, margin: float,
                     ceiling: float | None = None, also_near: np.ndarray | None = None,
                     near_radius: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """(pixels where the held cable may be, pixels of the gripper's volume); ``points`` are the
    pixels' world points, ``p_tcp`` the same in the TCP frame; with ``ceiling`` (a world height)
    nothing above it is the cable (the arm above a cable held level); ``also_near`` (world
    points, M x 3): a region that comes within ``near_radius`` of one of them is the cable's too
    (where it should lie beyond a stretch that the arm hides near the jaws)."""
    import cv2

    valid = np.isfinite(points[..., 2])
    p = np.where(valid[..., None], p_tcp, 1e3)
    dist = np.linalg.norm(p, axis=-1)
    zone = valid & gripper_zone(p, gripper, margin)
    height = np.where(valid, points[..., 2], -np.inf)
    region = valid & (dist < reach) & (height > table_clearance) & ~zone
    if ceiling is not None:
        region &= height < ceiling
    n, labels = cv2.connectedComponents(region.astype(np.uint8), connectivity=8)
    near = dist < near_gripper
    if also_near is not None and len(also_near):
        from scipy.spatial import cKDTree

        idx = np.flatnonzero(region.ravel())
        d, _ = cKDTree(np.asarray(also_near, float)).query(points.reshape(-1, 3)[idx])
        near = near.ravel()
        near[idx[d < near_radius]] = True
        near = near.reshape(region.shape)
    touching = np.unique(labels[region & near])
    touching = touching[touching > 0]
    return np.isin(labels, touching) & region, zone


def prompts(region: np.ndarray, n: int) -> np.ndarray:
    """``n`` prompts on the region's skeleton by farthest-point sampling: each next prompt is the
    skeleton pixel farthest from those taken, so every branch gets its share (equal spacing along
    a longest path left the short end of a held cable, hanging beside the long one, without a
    prompt)."""
    from dlo.perception.skeleton import skeletonize

    ys, xs = np.nonzero(skeletonize(region))
    if len(xs) == 0:
        raise InputError("no cable visible at the gripper in the inclined view (the region has no skeleton)")
    pts = np.column_stack([xs, ys]).astype(float)
    chosen = [int(np.argmin(pts[:, 1]))]  # start at the top, nearest the jaws in an inclined view
    dist = np.linalg.norm(pts - pts[chosen[0]], axis=1)
    for _ in range(min(n, len(pts)) - 1):
        k = int(np.argmax(dist))
        chosen.append(k)
        dist = np.minimum(dist, np.linalg.norm(pts - pts[k], axis=1))
    return pts[chosen]


def one_colour(rgb: np.ndarray, mask: np.ndarray, max_delta: float) -> np.ndarray:
    """The mask without the pixels whose colour (CIELAB) lies farther than ``max_delta`` from the
    median colour of their own piece of the mask: a cable has one colour, and where the walk passes
    behind a finger the mask took some of the finger's dark top with it. Per piece, because the
    two ends of a held cable can be lit very differently."""
    import cv2

    if not mask.any():
        return mask
    ys, xs = np.nonzero(mask)
    y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    box = mask[y0:y1, x0:x1]
    lab = cv2.cvtColor(np.ascontiguousarray(rgb[y0:y1, x0:x1]), cv2.COLOR_RGB2LAB).astype(np.float32)
    n, labels = cv2.connectedComponents(box.astype(np.uint8), connectivity=8)
    kept = box.copy()
    for k in range(1, n):
        piece = labels == k
        colours = lab[piece]
        kept[piece] = np.linalg.norm(colours - np.median(colours, axis=0), axis=1) <= max_delta
    out = np.zeros_like(mask)
    out[y0:y1, x0:x1] = kept
    return out


def raw_pieces(mask: np.ndarray, depth: np.ndarray, intrinsics: Intrinsics, T_world_camera, *, diameter: float,
               prune: int, spur: float, depth_window: int, min_pixels: int) -> list[np.ndarray]:
    """S^ as ordered polylines, one per connected piece of the mask (world, the cable's axis)."""
    import warnings

    import cv2
    from scipy.ndimage import binary_fill_holes

    from dlo.perception.shape import consistent, lift, skeleton_pixels

    pieces = []
    valid = np.where(mask & np.isfinite(depth), depth, np.nan)
    padded = np.pad(valid, depth_window // 2, constant_values=np.nan)
    close = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    for k in range(1, n):
        x0, y0, w, h_box, area = stats[k]
        if area < min_pixels:
            continue
        # on the piece's bounding box (+ a margin for the closing): pinholes (pixels of another
        # colour, dropped depth) would make the skeleton a ladder
        x0, y0 = max(x0 - 3, 0), max(y0 - 3, 0)
        box = (labels[y0:y0 + h_box + 6, x0:x0 + w + 6] == k).astype(np.uint8)
        solid = binary_fill_holes(cv2.morphologyEx(box, cv2.MORPH_CLOSE, close) > 0)
        pixels = skeleton_pixels(solid, prune, spur)
        if len(pixels) < 2:
            continue
        pixels = pixels + (x0, y0)
        xs, ys = pixels[:, 0].astype(int), pixels[:, 1].astype(int)
        windows = np.lib.stride_tricks.sliding_window_view(padded, (depth_window, depth_window))[ys, xs]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN windows stay NaN
            z = np.nanmedian(windows.reshape(len(xs), -1), axis=1)
        keep = consistent(z, 0.5 * diameter)
        if keep.sum() < 2:
            continue
        pieces.append(lift(pixels[keep], z[keep], intrinsics, T_world_camera, diameter / 2))
    return pieces


def _keep_part(ordered: list[np.ndarray], max_bridge: float, anchor) -> list[np.ndarray]:
    """The stretch of consecutive runs with no gap over ``max_bridge`` nearest ``anchor``."""
    cuts = [k for k in range(1, len(ordered)) if np.linalg.norm(ordered[k][0] - ordered[k - 1][-1]) > max_bridge]
    parts = [ordered[a:b] for a, b in zip([0] + cuts, cuts + [len(ordered)])]
    if len(parts) == 1:
        return ordered
    if anchor is None:
        return max(parts, key=lambda p: sum(arc_length(r)[-1] for r in p))
    return min(parts, key=lambda p: min(float(np.linalg.norm(r - anchor, axis=1).min()) for r in p))


def runs_of(pieces: list[np.ndarray], labels: np.ndarray, min_points: int) -> list[np.ndarray]:
    """Each piece split into runs of consecutive points with one DBSCAN label (noise dropped)."""
    out, start = [], 0
    for piece in pieces:
        lab = labels[start:start + len(piece)]
        start += len(piece)
        cuts = np.flatnonzero(np.diff(lab) != 0) + 1
        for idx in np.split(np.arange(len(piece)), cuts):
            if len(idx) >= min_points and lab[idx[0]] >= 0:
                out.append(piece[idx])
    return out


def chain(runs: list[np.ndarray], exact_up_to: int = 8) -> list[np.ndarray]:
    """Runs ordered end to end, each oriented along the chain (see the module docstring, step 5):
    the order and orientations with the least total gap length between consecutive runs (exact
    by dynamic programming over subsets up to ``exact_up_to`` runs, greedy from the principal
    axis's extreme beyond), read from the end that lies lower on the principal axis."""
    if len(runs) <= 1:
        return list(runs)
    ends = np.array([[r[0], r[-1]] for r in runs])  # n x 2 x 3: start, end
    n = len(runs)
    if n <= exact_up_to:
        order = _least_gap_order(ends)
    else:
        order = _greedy_order(runs, ends)
    out = [runs[k] if not flipped else runs[k][::-1] for k, flipped in order]
    centroids = np.array([r.mean(0) for r in runs])
    axis = np.linalg.svd(centroids - centroids.mean(0), full_matrices=False)[2][0]
    if (out[0][0] - out[-1][-1]) @ axis > 0:
        out = [r[::-1] for r in out[::-1]]
    return out


def _least_gap_order(ends: np.ndarray) -> list[tuple[int, bool]]:
    """Held-Karp over (visited set, last run, its orientation): the run order with the least sum
    of gaps; orientation False = as given (leaving from its end), True = reversed."""
    n = len(ends)
    # gap[a, fa, b, fb]: from run a's exit (its end, or its start when flipped) to b's entry
    exit_ = np.stack([ends[:, 1], ends[:, 0]], 1)  # n x 2 x 3
    entry = np.stack([ends[:, 0], ends[:, 1]], 1)
    gap = np.linalg.norm(exit_[:, :, None, None, :] - entry[None, None, :, :, :], axis=-1)
    best = {(1 << k, k, f): (0.0, None) for k in range(n) for f in (0, 1)}
    for size in range(1, n):
        for (mask, last, f), (cost, _) in [item for item in best.items() if bin(item[0][0]).count("1") == size]:
            for b in range(n):
                if mask & (1 << b):
                    continue
                for fb in (0, 1):
                    key = (mask | (1 << b), b, fb)
                    c = cost + gap[last, f, b, fb]
                    if key not in best or c < best[key][0]:
                        best[key] = (c, (mask, last, f))
    full = (1 << n) - 1
    state = min((k for k in best if k[0] == full), key=lambda k: best[k][0])
    order = []
    while state is not None:
        order.append((state[1], bool(state[2])))
        state = best[state][1]
    return order[::-1]


def _greedy_order(runs, ends) -> list[tuple[int, bool]]:
    centroids = np.array([r.mean(0) for r in runs])
    axis = np.linalg.svd(centroids - centroids.mean(0), full_matrices=False)[2][0]
    first = int(np.argmin((centroids - centroids.mean(0)) @ axis))
    order = [(first, bool((ends[first, 0] - ends[first, 1]) @ axis > 0))]
    left = set(range(len(runs))) - {first}
    while left:
        k, f = order[-1]
        tail = ends[k, 0] if f else ends[k, 1]
        nxt = min(((b, fb) for b in left for fb in (False, True)),
                  key=lambda bf: np.linalg.norm(ends[bf[0], 1 if bf[1] else 0] - tail))
        order.append(nxt)
        left.remove(nxt[0])
    return order


def bridge(a: np.ndarray, b: np.ndarray, order: int, support: int, fill: int) -> np.ndarray:
    """``fill`` points across the gap from the end of ``a`` to the start of ``b``: one polynomial
    per coordinate over the last/first ``support`` points of each, against chord length."""
    sa, sb = a[-support:], b[:support]
    pts = np.vstack([sa, sb])
    t = arc_length(pts)
    t_a, t_b = t[len(sa) - 1], t[len(sa)]
    deg = int(min(order, len(pts) - 1))
    scale = max(t[-1], 1e-9)  # a well-conditioned fit on [0, 1]
    coeffs = [np.polyfit(t / scale, pts[:, k], deg) for k in range(3)]
    tt = np.linspace(t_a, t_b, fill + 2)[1:-1] / scale
    return np.column_stack([np.polyval(c, tt) for c in coeffs])


def estimate(pieces: list[np.ndarray], *, eps: float, min_samples: int, gap_min: float, order: int,
             support: int, fill: int, spacing: float, diameter: float, max_bridge: float = np.inf,
             anchor=None, run_spacing: float = 0.002) -> Estimate:
    """S~ from the raw pieces (module docstring, steps 4-7). A gap longer than ``max_bridge`` ends
    the shape: of the chain's parts between such gaps the one nearest ``anchor`` (the jaws) is kept
    (the longest without an anchor). The stretches are resampled at ``run_spacing`` before the
    bridging, so ``support`` points reach that many times it into each side."""
    from sklearn.cluster import DBSCAN

    raw = np.concatenate(pieces) if pieces else np.zeros((0, 3))
    if len(raw) < min_samples:
        raise InputError(f"{len(raw)} points of the held cable, fewer than DBSCAN's {min_samples} min samples")
    labels = DBSCAN(eps=eps, min_samples=min_samples).fit_predict(raw)
    clusters = int(labels.max()) + 1
    if clusters == 0:
        raise InputError("DBSCAN found no cluster among the held cable's points (too sparse or too noisy)")
    runs = []
    for run in runs_of(pieces, labels, min_samples):
        # the lifted skeleton zigzags pixel by pixel: averaged over a cable's width it is the axis
        pitch = float(np.median(np.linalg.norm(np.diff(run, axis=0), axis=1)))
        run = smooth(run, max(1, int(round(diameter / max(pitch, 1e-6)))))
        if arc_length(run)[-1] > spacing:
            runs.append(resample(run, run_spacing))
    if not runs:
        raise InputError("no stretch of the held cable is long enough to reconstruct")
    parts, flags = [], []
    ordered = _keep_part(chain(runs), max_bridge, anchor)
    for k, run in enumerate(ordered):
        if k:
            gap = float(np.linalg.norm(run[0] - ordered[k - 1][-1]))
            if gap > gap_min:
                filled = bridge(ordered[k - 1], run, order, support, fill)
                parts.append(filled)
                flags.append(np.zeros(len(filled), bool))
        parts.append(run)
        flags.append(np.ones(len(run), bool))
    joined = np.vstack(parts)
    seen = np.concatenate(flags).astype(float)
    s = arc_length(joined)
    points = resample(joined, spacing)
    observed = np.interp(arc_length(points), s, seen) > 0.5
    return Estimate(points, observed, raw, labels.astype(np.int32), clusters)


def jaws_offset(p_tcp: np.ndarray, use: np.ndarray, T_world_tcp: np.ndarray, gripper: GripperSpec, *,
                search: float, min_points: int = 100, tail: float = 2.0) -> np.ndarray | None:
    """Where along the cable (the TCP's y: the fingers' width) the camera sees the jaws, minus
    where proprioception puts them (world vector, m): the middle of the visible extent of the
    gripper's body along that axis (its ``tail`` and ``100 - tail`` percentiles), from the depth
    points (``p_tcp``: TCP frame, H x W x 3; ``use``: which, not the cable's) within ``search`` of
    the body's volume (more than the calibration error). The body is symmetric about the TCP, and
    a face seen from the front spans its whole width: this is what the cable cannot tell, how far
    along itself the view has drifted (``stages/correct.py``). None when fewer than
    ``min_points`` see the body."""
    root = -(gripper.finger_length - gripper.tcp_above_tips)
    top = root - gripper.body_size[2]
    bx, by = gripper.body_size[0] / 2, gripper.body_size[1] / 2
    x, y, z = p_tcp[..., 0], p_tcp[..., 1], p_tcp[..., 2]
    with np.errstate(invalid="ignore"):  # NaN compares False: pixels without depth drop out
        body = use & (np.abs(x) < bx + search) & (np.abs(y) < by + search) & (z < root - 0.005) & (z > top + 0.005)
    if body.sum() < min_points:
        return None
    lo, hi = np.percentile(y[body], [tail, 100 - tail])
    return np.asarray(T_world_tcp, float)[:3, 1] * float((lo + hi) / 2)


@dataclass
class Reconstruction:
    shape: HeldShape
    prompts: np.ndarray  # N x 2, x y
    region: np.ndarray  # H x W bool: where the prompts were placed
    timings: dict[str, float]  # s per step


def reconstruct(frame: Frame, holder: TactileFrame, config: "ReconstructConfig",
                frame_hash: str | None = None, ceiling: float | None = None,
                also_near: np.ndarray | None = None, near_radius: float = 0.05) -> Reconstruction:
    """``holder``: the holding gripper's state at the frame's instant (the TCP pose from its joint
    encoders, its geometry and opening), as its tactile frame records it. ``ceiling``: a world
    height above which nothing is the held cable, ``also_near`` where else it should lie (see
    ``candidate_region``)."""
    import time

    from dlo.perception import segmenter
    import dlo.perception.held as held

    T_world_tcp = np.asarray(holder.T_world_tcp, float)
    gripper, robot = holder.gripper, holder.robot
    if not is_rigid(T_world_tcp, 1e-4):
        raise InputError("the TCP pose is not a rigid transform (rotation not orthonormal or last row not 0 0 0 1)")
    if frame.depth.size == 0:
        raise InputError(f"frame from camera {frame.camera!r} has no depth: the held cable cannot be reconstructed")
    segmenter.check_image(frame.rgb, frame.depth)
    t0 = time.perf_counter()
    seg_cfg = dataclasses.replace(config.segment, embedded=dataclasses.replace(
        config.segment.embedded, cable_diameter=config.cable_diameter))
    sam = segmenter.load_sam2(seg_cfg)
    T_wc = np.asarray(frame.T_world_camera, float)
    points = pixel_points(frame.depth, frame.intrinsics, T_wc)
    p_tcp = held.in_tcp_frame(points, T_world_tcp)
    region, zone = held.candidate_region(points, p_tcp, gripper, reach=config.reach,
                                         table_clearance=config.table_clearance,
                                         near_gripper=config.near_gripper, margin=config.gripper_margin,
                                         ceiling=ceiling, also_near=also_near, near_radius=near_radius)
    if region.sum() < config.min_piece:
        raise InputError("no cable visible at the gripper in the inclined view")
    prompt_xy = held.prompts(region, seg_cfg.n_prompts)
    t1 = time.perf_counter()
    valid = np.isfinite(frame.depth)
    masks, scores = segmenter.masks_for_prompts(frame.rgb, frame.depth, frame.intrinsics, valid, prompt_xy,
                                                seg_cfg, sam)
    H, W = frame.depth.shape
    small = seg_cfg.scaled_px(seg_cfg.min_mask_area, W, H)
    masks = [m for m in masks if m.sum() >= small]
    # One cable, many masks of it: not Algorithm 1, whose discard rule drops a whole cable's mask
    # for overlapping a piece of it, but the union of the masks from prompts on the region that
    # touches the gripper (a walk from there stays on the cable).
    mask = np.zeros((H, W), bool)
    for m in masks:
        mask |= m
    # a walk may leave the region (onto the board, the table's edge): the held cable is within reach
    with np.errstate(invalid="ignore"):  # NaN compares False: no depth, not within reach
        mask &= (np.linalg.norm(p_tcp, axis=-1) < config.reach) & (points[..., 2] > config.table_clearance)
        if ceiling is not None:
            mask &= points[..., 2] < ceiling
    mask = held.one_colour(frame.rgb, mask, seg_cfg.embedded.max_colour_delta)
    if mask.sum() < config.min_piece:
        raise InputError("no cable visible at the gripper in the inclined view (no mask reaches the jaws)")
    t2 = time.perf_counter()
    pieces = held.raw_pieces(mask, frame.depth, frame.intrinsics, T_wc, diameter=config.cable_diameter,
                             prune=config.prune, spur=config.spur, depth_window=config.depth_window,
                             min_pixels=config.min_piece)
    est = held.estimate(pieces, eps=config.dbscan_eps, min_samples=config.dbscan_min_samples,
                        gap_min=config.gap_min, order=config.poly_order, support=config.poly_support,
                        fill=config.poly_fill, spacing=config.spacing, diameter=config.cable_diameter,
                        max_bridge=config.max_bridge, anchor=T_world_tcp[:3, 3], run_spacing=config.run_spacing)
    offset = held.jaws_offset(p_tcp, ~mask, T_world_tcp, gripper, search=config.gripper_margin + 0.01)
    t3 = time.perf_counter()
    shape = HeldShape(frame_hash=frame_hash, robot=robot, diameter=config.cable_diameter, clusters=est.clusters,
                      points=est.points, observed=est.observed, raw=est.raw, raw_cluster=est.labels, mask=mask,
                      jaws_offset=None if offset is None else offset.round(6).tolist())
    return Reconstruction(shape, prompt_xy, region,
                          {"prompts": t1 - t0, "segment": t2 - t1, "shape": t3 - t2, "total": t3 - t0})


@dataclass
class CrossSection:
    """Where a held cable's free part crosses a vertical slab of the view (``free_part_at``)."""

    point: np.ndarray | None  # world, on the cable's axis; None where it is not seen
    pixels: int  # the seen cross-section's pixels
    why: str


def free_part_at(frame: Frame, held_at: np.ndarray, along: np.ndarray, reach_out: float, *, diameter: float,
                 floor_z: float, ceiling: float, half_length: float = 0.02, half_width: float = 0.12,
                 exclude: list[tuple[np.ndarray, np.ndarray]] = (), min_pixels: int = 12) -> CrossSection:
    """The held cable where it crosses the slab ``reach_out`` +- ``half_length`` along the
    horizontal unit vector ``along`` from the jaws at ``held_at``, up to ``half_width`` beside
    that line, between ``floor_z`` and ``ceiling`` (world heights).

    The whole-shape reconstruction needs a mask that reaches the jaws; far out (25 cm) the free
    part hangs clear of everything, and all it takes is the slab: the largest connected piece of
    the view in it, outside the ``exclude`` boxes (T_world_box, half extents: the clips, a margin
    included), is the cable. Its seen surface lifted onto the axis (a cylinder's visible pixels lie
    pi/4 of a radius nearer the camera than its axis, on average), a line through them (PCA), read
    at ``reach_out``. Moves of the calibration along the board are not corrected here."""
    import cv2

    T_wc = np.asarray(frame.T_world_camera, float)
    points = pixel_points(frame.depth, frame.intrinsics, T_wc)
    along = np.array([along[0], along[1], 0.0]) / np.hypot(along[0], along[1])
    across = np.array([-along[1], along[0], 0.0])
    rel = points - np.asarray(held_at, float)
    with np.errstate(invalid="ignore"):
        s, c, z = rel @ along, rel @ across, points[..., 2]
        inside = (np.abs(s - reach_out) <= half_length) & (np.abs(c) <= half_width) & (z > floor_z) & (z < ceiling)
        for T_box, half in exclude:
            local = (points - np.asarray(T_box, float)[:3, 3]) @ np.asarray(T_box, float)[:3, :3]
            inside &= ~np.all(np.abs(local) <= np.asarray(half, float), axis=-1)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(inside.astype(np.uint8), connectivity=8)
    if n < 2:
        return CrossSection(None, 0, f"nothing in the slab {100 * reach_out:.0f} cm out")
    best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    area = int(stats[best, cv2.CC_STAT_AREA])
    if area < min_pixels:
        return CrossSection(None, area, f"{area} px in the slab {100 * reach_out:.0f} cm out (fewer than {min_pixels})")
    P = points[labels == best]
    rays = P - T_wc[:3, 3]
    P = P + (np.pi / 4) * (diameter / 2) * rays / np.linalg.norm(rays, axis=1, keepdims=True)
    centre = P.mean(0)
    direction = np.linalg.svd(P - centre, full_matrices=False)[2][0]
    rate = float(direction @ along)
    if abs(rate) < 0.3:  # the piece runs across the slab's normal: its middle is the crossing
        return CrossSection(centre, area, f"{area} px, across the row")
    point = centre + direction * (reach_out - float((centre - held_at) @ along)) / rate
    return CrossSection(point, area, f"{area} px")
