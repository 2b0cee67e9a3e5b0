"""The embedded segmenter: one point prompt -> the mask of the cable under it. No learned weights.

The difficulty is separating cables of one colour where they cross, touch or run side by side.
Colour cannot do it; geometry can. The segmenter walks along the cable from the prompt, both ways:

* **Ridge following.** A cable seen from above is a ridge: in depth its centre is the nearest
  point across it; without depth, the centre is the ridge of the foreground's distance
  transform. Each step goes ``step`` pixels ahead and re-centres across the walking direction
  onto that ridge; the direction is the smoothed displacement (momentum), so the walk keeps the
  continuation of least bending through a crossing instead of turning into the other cable.
* **Depth continuity.** With depth, a step is accepted only where the cable's top surface is
  within ``dz_step`` of the last one: a cable lying across ours (nearer by about a diameter) or
  one beside it at another height cannot capture the walk.
* **Depth ordering at crossings.** Where the continuation is hidden — the surface ahead is nearer
  by more than half a diameter (a cable or connector on top) or missing (a depth hole) — the walk
  looks further along its direction, up to ``max_gap``, for a surface at its own height and
  continues there; the hidden stretch is not painted. If the surface ahead falls away (the floor,
  a lower cable), the cable ends there.
* **Colour continuity.** A step is refused where the colour differs from the cable's running mean
  by more than ``max_colour_delta`` (CIELAB): cables of different colours never merge, cables of
  one colour are left to the geometry.
* **Range, not depth.** The walker reads depth as range (distance from the camera centre): the
  range minimum across a cable lies on the ray through its axis, so runs around it are centred
  on the cable's image; the depth minimum (its top) is off-centre away from the image centre.
* **Mask.** The walked centre line, averaged over a few steps (each step's centre is a run middle
  in whole pixels, good to ~0.45 px alone), is widened to the cable's image width at each step's
  height, measured exactly from the sub-pixel line and stopping ``edge_margin`` short of the
  edge; of those pixels it keeps the ones whose depth lies in the band of the cable's own
  surface there: the occluding cable's pixels (nearer) and the neighbours' (farther) stay out.
  The cables are 6-7 px wide in the top camera, so a mask a pixel too wide on one side is 15 %
  impure: the placement is worth the care.

Score: with depth, how each side of the walk ended, times how well the surface heights agreed (1 =
every step on a clean ridge): a confidence that the mask is a whole cable, not a piece of one
(``END_WEIGHT``). A side is *closed* (1) where the cable really ends: at its connector (another
colour at about its height just beyond the end, or where the cable slopes on down into one), or,
where no connector could show, where the surface falls away to something lower. It is *open*
(0.45) where the cable goes on out of sight: hidden under something nearer, or out of the image.
An end where the cable visibly goes on down more steeply than the walk follows, against a surface
at its own height, or at a depth hole tells neither (0.7). Where the image shows colour and the
cables carry connectors (``connector_length`` > 0; 0 for plain cables), a fall without a connector
is open too: the cable dives into the pile or bends away there (on the 10 bins of issue 3, 23 of 26
walks ending so on one side and at a connector on the other covered less than three quarters of
their cable's visible region). So a walk closed at both ends scores its agreement (0.75-0.95 in the
bins), one open at one end under 0.45, at both under 0.2: the default ``min_score`` 0.5 keeps whole
cables, the full run's 0.3 also cables that pass under another at one end. A cable length, where
given (``cable_length``; unknown by default), refines the score by the share of it seen, lowering
it by at most a quarter: no length decides alone whether a mask survives. Algorithm 1 keeps the
clean, whole top-layer cables first. Without depth: the visible fraction of the walked length
times the agreement.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dlo.config import field
from dlo.geometry import Intrinsics
from dlo.perception.cablegraph import GraphConfig
from dlo.perception.prompts import FAR
from dlo.world import BIN_CABLE_DIAMETER


@dataclass
class EmbeddedConfig:
    graph: bool = field(True, "without depth: segment by the crossing-aware cable graph (dlo/perception/cablegraph.py); "
                        "false: walk the cable from each prompt (the previous implementation)")
    cable_graph: GraphConfig = field(GraphConfig(), "the cable graph (dlo/perception/cablegraph.py)")
    cable_diameter: float = field(BIN_CABLE_DIAMETER, "diameter of the cables in the bin, m (sets the mask width)")
    cable_length: float = field(0.0, "length of the cables, m, where known (0: unknown, the default). With depth it "
                                "refines a walk's score by the share of it seen, lowering it by at most a quarter; "
                                "whether a mask survives rests on how its walk ended, never on this")
    step: float = field(3.0, "walking step, px", gt=0)
    max_shift: float = field(1.5, "largest sideways correction per step, px (bounds the turn per step)")
    dz_step: float = field(0.003, "largest deviation of the cable's top surface from its predicted height per step, m")
    max_slope: float = field(0.7, "steepest slope the walk follows (rise over run; 0.7 = 35 deg)")
    dz_growth: float = field(0.25, "looking further ahead, the height tolerance grows by this fraction per step")
    dz_cap: float = field(0.45, "... up to this fraction of the diameter (a crossing cable is a diameter away)")
    max_jump: float = field(0.004, "largest depth step between neighbouring pixels along a visible step, m")
    max_gap: float = field(30.0, "longest hidden stretch (under a crossing cable or a connector), px")
    short_hole: int = field(3, "a continuation this many steps ahead needs no occluder (noise, a depth hole)")
    max_section: float = field(1.6, "widest accepted cross-section, in cable widths")
    valley: float = field(0.002, "a cross-section is cut where it dips this much between two tops, m")
    start_tolerance: float = field(
        0.5, "at the prompt, the cable's pixels are those within this many diameters of its depth (its "
        "direction and centre are found from them)")
    momentum: float = field(0.75, "weight of the previous direction in each new one (0..1)")
    heading_steps: int = field(8, "the heading a walk found: the direction of its first this many steps")
    heading_redo_deg: float = field(20.0, "where the longer side's heading differs from the prompt's direction by more "
                                    "than this, the shorter side is walked again along its reverse, deg")
    edge_margin: float = field(0.4, "the mask stops this far inside the cable's edge, px: its centre line is good "
                               "to ~0.3 px, and a neighbour's pixel costs more purity than a missed edge pixel IoU")
    smooth_steps: int = field(2, "the centre line is averaged over +-this many steps (0: as walked)")
    max_colour_delta: float = field(40.0, "largest CIELAB distance to the cable's running colour")
    width_px_rgb: float = field(0.0, "cable width in px when there is no depth (0: from the foreground)")
    connector_length: float = field(0.032, "dummy connector length along the cable, m (0: no connectors)")
    connector_width: float = field(0.024, "dummy connector width across the cable, m")


@dataclass
class Image:
    """What the segmenter needs of one frame, prepared once for all prompts."""

    rgb: np.ndarray
    lab: np.ndarray  # float32 H x W x 3
    depth: np.ndarray | None  # range (distance from the camera centre), cleaned (median), FAR where missing
    raw_depth: np.ndarray | None  # range as measured, NaN where missing
    foreground: np.ndarray  # bool
    centre_field: np.ndarray  # lower = nearer the centre line: range, or minus the distance transform
    width_px: np.ndarray | float  # cable width in px (per pixel with depth)
    focal: np.ndarray | float  # px per metre at unit range: fx / cos(angle off the optical axis)

    def __post_init__(self):
        self.lab_channels = tuple(np.ascontiguousarray(self.lab[..., k], np.float64) for k in range(3))
        self.valley_depth = self.surface = None
        self.focal_max = float(np.max(self.focal))
        if self.depth is not None:
            self.depth = self.depth.astype(np.float64)
            # measured depth where there is some, else the cleaned one (for valleys, see recentre)
            raw = self.raw_depth.astype(np.float64)
            self.valley_depth = np.where(np.isfinite(raw), raw, self.depth)
            # the cable's surface where there is foreground, +inf elsewhere: one read per sample
            # of a cross-section instead of two (the walker's hot loop)
            self.surface = np.where(self.foreground, self.depth, np.inf)
        # The walker's hot loop reads ~10^4 single pixels a frame: through a memoryview a read is a
        # Python float (the same value), which reads and computes in half the time of a numpy scalar.
        self.views = {name: None if plane is None else memoryview(np.ascontiguousarray(plane))
                      for name, plane in (("foreground", self.foreground), ("depth", self.depth),
                                          ("surface", self.surface), ("valley_depth", self.valley_depth),
                                          ("L", self.lab_channels[0]), ("A", self.lab_channels[1]),
                                          ("B", self.lab_channels[2]))}


def prepare(rgb: np.ndarray, depth: np.ndarray | None, intrinsics: Intrinsics, foreground: np.ndarray,
            config: EmbeddedConfig) -> Image:
    """``depth`` is along the optical axis (the frame's convention); the walker works on range.

    Why range: the nearest point of a cable's cross-section *in range* lies on the ray through
    its axis, so the run of pixels around the range minimum is centred on the cable's image.
    The minimum along the optical axis is the cable's top, which off the image centre projects
    outwards by f R tan(angle) / z — half a pixel at the bin's edge, 7 % of a cable's width.
    """
    import cv2

    from dlo.perception.prompts import clean_depth

    lab = cv2.cvtColor(rgb, cv2.COLOR_RGB2LAB).astype(np.float32)
    if depth is not None:
        H, W = depth.shape
        xn = (np.arange(W) - intrinsics.cx) / intrinsics.fx
        yn = (np.arange(H) - intrinsics.cy) / intrinsics.fy
        ray = np.sqrt(1 + xn[None, :] ** 2 + yn[:, None] ** 2)
        rng = depth * ray
        # A 3 x 3 median: enough against speckle, and it keeps the 1-2 px valley between two
        # cables lying side by side (a 5 x 5 median filled it and the walk drifted across).
        d = clean_depth(rng, 3)
        fg = foreground & (d < FAR / 2)
        focal = intrinsics.fx * ray
        width = np.where(d < FAR / 2, config.cable_diameter * focal / np.maximum(d, 1e-3), 0.0)
        return Image(rgb, lab, d, rng, fg, d, width, focal)
    dt = cv2.distanceTransform(foreground.astype(np.uint8), cv2.DIST_L2, 5)
    width = config.width_px_rgb or float(2 * np.median(dt[dt > 0.5 * dt.max()]) if dt.max() > 0 else 5.0)
    return Image(rgb, lab, None, None, foreground, -dt, width, intrinsics.fx)


@dataclass
class Walk:
    points: np.ndarray  # M x 2 (x, y), ordered along the cable
    visible: np.ndarray  # M bool: observed (True) or walked under an occluder (False)
    heights: np.ndarray  # M: depth of the cable's top at each point (NaN without depth)
    score: float
    ends: tuple[str, str] = ("", "")  # why the walk stopped at its first and last point


def _valley(profile, depth_min: float):
    """Index of the deepest interior point of a cross-section that lies ``depth_min`` below the
    nearest points on both its sides — the contact line of two cables side by side — or None.
    One cable's section is convex (nearest in the middle) and has none."""
    n = len(profile)
    if n < 5:
        return None
    best, best_depth = None, -np.inf
    left_min = profile[0]
    right_min = [0.0] * n
    m = profile[-1]
    for i in range(n - 1, -1, -1):
        m = min(m, profile[i])
        right_min[i] = m
    for i in range(1, n - 1):
        left_min = min(left_min, profile[i - 1])
        d = profile[i]
        if d - left_min > depth_min and d - right_min[i + 1] > depth_min and d > best_depth:
            best, best_depth = i, d
    return best


class _Walker:
    def __init__(self, img: Image, cfg: EmbeddedConfig):
        self.img, self.cfg = img, cfg
        self.H, self.W = img.foreground.shape
        v = img.views
        self._fg, self._depth, self._surface, self._valley_depth = (v["foreground"], v["depth"], v["surface"],
                                                                    v["valley_depth"])
        self._L, self._A, self._B = v["L"], v["A"], v["B"]

    def focal_at(self, x: float, y: float) -> float:
        f = self.img.focal
        if isinstance(f, np.ndarray):
            return float(f[min(max(int(y + 0.5), 0), self.H - 1), min(max(int(x + 0.5), 0), self.W - 1)])
        return float(f)

    def width_at(self, x: int, y: int) -> float:
        w = self.img.width_px
        return float(w[y, x]) if isinstance(w, np.ndarray) else float(w)

    def inside(self, x: float, y: float) -> bool:
        return 0 <= x < self.W - 0.5 and 0 <= y < self.H - 0.5

    def recentre(self, q, u, z_ref, colour, tolerance, max_shift=None):
        """The centre line across the direction ``u`` near ``q``, or None.

        The cable's cross-section along the normal is the run of pixels that are foreground, at
        the walk's height (within ``tolerance``) and of its colour; the centre is that run's
        middle (robust to depth noise, unlike the nearest pixel). The run taken is the one
        nearest to ``q``; the shift is clamped to ``max_shift`` pixels so that one step can turn
        the walk only so far. Scalar indexing: for ~13 samples it is ~5x faster than array ops.

        Where ``q`` itself is on the section (nearly every step), the run through it is found by
        scanning outwards from ``q``: any piece of it that survives the splitting and the width
        limit is nearer than every other run, so the rest of the section need not be sampled.
        """
        qx, qy = float(q[0]), float(q[1])
        W, H = self.W, self.H
        fg, depth, surface = self._fg, self._depth, self._surface
        if not (0 <= qx < W - 0.5 and 0 <= qy < H - 0.5):
            return None
        n0, n1 = -float(u[1]), float(u[0])
        # The cable's width in the image from the walk's own depth: the pixel under q may have
        # none (dropped at a depth edge), and a zero width would refuse every cross-section.
        if depth is None or not np.isfinite(z_ref) or z_ref <= 0:
            width = self.width_at(int(qx + 0.5), int(qy + 0.5))
        else:
            width = self.cfg.cable_diameter * self.focal / z_ref
        half = int(max(2.0, 0.9 * width) + 0.999)
        check_colour = colour is not None
        if check_colour:
            c0, c1, c2 = float(colour[0]), float(colour[1]), float(colour[2])
            lim2 = self.cfg.max_colour_delta ** 2
            L, A, B = self._L, self._A, self._B

        def on_cable(o: int) -> bool:
            x, y = int(qx + o * n0 + 0.5), int(qy + o * n1 + 0.5)
            if not (0 <= x < W and 0 <= y < H):
                return False
            if surface is not None:
                if abs(surface[y, x] - z_ref) > tolerance:
                    return False
            elif not fg[y, x]:
                return False
            if check_colour:
                d0, d1, d2 = L[y, x] - c0, A[y, x] - c1, B[y, x] - c2
                return d0 * d0 + d1 * d1 + d2 * d2 <= lim2
            return True

        # Two cables lying side by side at one height make one wide run: split it at its deepest
        # pixel (the valley where they touch). A section still much wider than a cable is another
        # cable crossing at an angle (its section along our normal is w / sin(angle)) or a
        # connector: not the continuation.
        limit = self.cfg.max_section * width + 1

        def pieces(runs):
            if depth is not None:
                split = []
                raw = self._valley_depth
                for a, b in runs:
                    if b - a + 1 <= 1.1 * width:  # one cable's top band: no room for two
                        split.append((a, b))
                        continue
                    # on the unfiltered depth: the median keeps tops, but fills a 1 px valley
                    prof = [raw[int(qy + o * n1 + 0.5), int(qx + o * n0 + 0.5)] for o in range(a, b + 1)]
                    cut = _valley(prof, self.cfg.valley)
                    if cut is None and b - a + 1 > limit and b - a >= 4:
                        cut = max(range(2, b - a - 1), key=lambda i: prof[i])
                    if cut is None:
                        split.append((a, b))
                    else:
                        split += [(a, a + cut - 1), (a + cut + 1, b)]
                runs = split
            return [r for r in runs if r[1] - r[0] + 1 <= limit]

        runs = []
        if on_cable(0):
            a = b = 0
            while a > -half and on_cable(a - 1):
                a -= 1
            while b < half and on_cable(b + 1):
                b += 1
            runs = pieces([(a, b)])
        if not runs:
            start = prev = None
            for o in range(-half, half + 1):
                if on_cable(o):
                    if start is None:
                        start = o
                    prev = o
                elif start is not None:
                    runs.append((start, prev))
                    start = None
            if start is not None:
                runs.append((start, prev))
            runs = pieces(runs)
        if not runs:
            return None
        a, b = min(runs, key=lambda r: 0 if r[0] <= 0 <= r[1] else min(abs(r[0]), abs(r[1])))
        centre = 0.5 * (a + b)
        if depth is not None and self._cut_by_occluder(qx, qy, n0, n1, a, b, z_ref, tolerance):
            # Part of the section is hidden under a nearer cable: its middle is not the cable's.
            # Stay on the walked line as far as the visible part allows.
            centre = float(min(max(0, a), b))
        if depth is not None:
            # the height of the cable is read at the run's middle (its top), even where the
            # step itself may move only part of the way there
            mid = int(round(centre))
            self.last_depth = depth[int(qy + mid * n1 + 0.5), int(qx + mid * n0 + 0.5)]
        if max_shift is not None:
            centre = max(-max_shift, min(max_shift, centre))
        return (qx + centre * n0, qy + centre * n1)

    def _line(self, p, q) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates every ~1 px from p to q (clipped to the image)."""
        n = max(2, int(np.hypot(q[0] - p[0], q[1] - p[1])))
        xs = np.clip(np.round(np.linspace(p[0], q[0], n)).astype(int), 0, self.W - 1)
        ys = np.clip(np.round(np.linspace(p[1], q[1], n)).astype(int), 0, self.H - 1)
        return xs, ys

    def continuous(self, p, q) -> bool:
        """True when the surface from p to q has no depth step larger than ``max_jump`` between
        neighbouring pixels (missing pixels skipped): a cable rising or falling steeply is a
        smooth ramp, the edge of a cable lying across ours is a step."""
        depth = self._depth
        if depth is None:
            return True
        # scalar loop: called on every step, over ~3-5 pixels
        px, py, qx, qy = float(p[0]), float(p[1]), float(q[0]), float(q[1])
        n = max(2, int(((qx - px) ** 2 + (qy - py) ** 2) ** 0.5))
        W1, H1, dx, dy = self.W - 1, self.H - 1, qx - px, qy - py
        missing, max_jump = FAR / 2, self.cfg.max_jump
        prev = None
        for i in range(n):
            t = i / (n - 1)
            x, y = int(px + t * dx + 0.5), int(py + t * dy + 0.5)
            d = depth[0 if y < 0 else (H1 if y > H1 else y), 0 if x < 0 else (W1 if x > W1 else x)]
            if d >= missing:
                continue
            if prev is not None and abs(d - prev) > max_jump:
                return False
            prev = d
        return True

    def connector_between(self, p, q, colour) -> bool:
        """True when the stretch from p to q looks like this cable's own connector: mostly another
        colour than the cable, at about the cable's height (a crossing cable on top is a whole
        diameter nearer). A connector ends the cable: the walk must not jump across it."""
        if self.img.depth is None or colour is None or self.cfg.connector_length <= 0:
            return False
        xs, ys = self._line(p, q)
        d = self.img.depth[ys, xs]
        D = self.cfg.cable_diameter
        other = np.linalg.norm(self.img.lab[ys, xs] - colour, axis=1) > self.cfg.max_colour_delta
        level = (d > self._z - 0.8 * D) & (d < self._z + 0.3 * D)
        return bool((other & level).mean() >= 0.4)

    def _cut_by_occluder(self, qx, qy, n0, n1, a, b, z_ref, tolerance) -> bool:
        """True when the section a..b ends against something nearer than the walk (an occluder)."""
        depth, W, H = self._depth, self.W, self.H
        for o in (a - 1, b + 1):
            x, y = int(qx + o * n0 + 0.5), int(qy + o * n1 + 0.5)
            if 0 <= x < W and 0 <= y < H and depth[y, x] < z_ref - max(tolerance, 0.3 * self.cfg.cable_diameter):
                return True
        return False

    def junction_between(self, p, q) -> bool:
        """Without depth: True when the stretch is foreground throughout — a crossing, where the
        section is too wide to be one cable; the walk goes straight through (least bending)
        without painting it, since which cable is on top cannot be told."""
        xs, ys = self._line(p, q)
        return bool(self.img.foreground[ys, xs].mean() >= 0.9)

    def hidden_between(self, p, q) -> bool:
        """True when something covers the walk between p and q: a quarter of the stretch or more
        is nearer than the walk by half a diameter (or has no depth) — the rest may be the walk's
        own cable on either side of the occluder — and none of it falls away below the walk's
        own surface (which would mean a gap, i.e. the cable ended)."""
        img = self.img
        if img.depth is None:
            return False
        xs, ys = self._line(p, q)
        d = img.depth[ys, xs]
        D = self.cfg.cable_diameter
        covered = (d < self._z - 0.5 * D) | (d >= FAR / 2)
        falls = (d > self._z + 0.8 * D) & (d < FAR / 2)
        return bool(covered.mean() >= 0.25 and not falls.any())

    def walk_one_way(self, p0, u0, z0, colour0, max_steps):
        """Walk from p0 along u0 until the cable ends; returns points, visibility, heights, residuals.

        The height is predicted with the running slope, so a cable that slopes steeply over
        another one is followed; a continuation up to ``short_hole`` steps ahead is taken as
        visible (a noisy or missing pixel), a longer one only if what lies between is hidden.
        """
        img, cfg = self.img, self.cfg
        has_depth = img.depth is not None
        # plain floats: this loop runs some 150 times per walk and numpy scalars cost ~1 us each
        px, py = float(p0[0]), float(p0[1])
        ux, uy = float(u0[0]), float(u0[1])
        z, slope, step = z0, 0.0, cfg.step
        # the running colour as plain floats: updated on every step, numpy would cost ~8 us each
        colour = None if colour0 is None else tuple(float(c) for c in colour0)
        L, A, B = self._L, self._A, self._B
        pts, vis, zs, residuals = [], [], [], []
        self.stop = "max-steps"
        # the focal length at the walk's start serves the whole walk (it varies by ~3 % along a
        # cable) and saves a lookup per cross-section
        self.focal = self.focal_at(px, py)
        max_slope = cfg.max_slope * step / self.focal * (z0 if has_depth else 1.0)
        tol_cap = cfg.dz_cap * cfg.cable_diameter
        k_max = max(cfg.max_gap, step)
        for _ in range(max_steps):
            found, k = None, 1
            while k * step <= k_max:
                qx, qy = px + k * step * ux, py + k * step * uy
                if not self.inside(qx, qy):
                    break
                # the prediction grows less certain with distance, but never so loose that the
                # surface of a cable lying across ours (a diameter nearer) passes for ours
                tol = min(cfg.dz_step * (1 + cfg.dz_growth * (k - 1)), tol_cap) if has_depth else 0.0
                ck = self.recentre((qx, qy), (ux, uy), z + k * slope, colour, tol, cfg.max_shift)
                if ck is not None and (k > cfg.short_hole or self.continuous((px, py), ck)):
                    found = ck
                    break
                k += 1
            if found is None:
                self.stop = "no-continuation"
                break
            hidden = False
            if k > cfg.short_hole:
                self._z = z
                a = (px + step * ux, py + step * uy)
                b = (px + k * step * ux, py + k * step * uy)
                if self.connector_between(a, b, colour):
                    self.stop = "connector"
                    break
                if has_depth and not self.hidden_between(a, b):
                    self.stop = "surface-falls-away"
                    break
                if not has_depth and not self.junction_between(a, b):
                    self.stop = "gap"
                    break
                hidden = True
            cx, cy = found
            dx, dy = cx - px, cy - py
            norm = (dx * dx + dy * dy) ** 0.5
            if norm < 1e-6:
                break
            m = cfg.momentum
            ux, uy = m * ux + (1 - m) * dx / norm, m * uy + (1 - m) * dy / norm
            un = (ux * ux + uy * uy) ** 0.5
            ux, uy = ux / un, uy / un
            if hidden:  # the hidden stretch is walked straight, unpainted
                t = step
                while t < norm - 0.5 * step:
                    pts.append((px + t * dx / norm, py + t * dy / norm))
                    vis.append(False)
                    zs.append(np.nan)
                    t += step
            xi, yi = int(cx + 0.5), int(cy + 0.5)
            if has_depth:
                zc = float(self.last_depth)
                predicted = z + k * slope
                residuals.append(min(1.0, abs(zc - predicted) / cfg.dz_step))
                new_z = 0.5 * predicted + 0.5 * zc
                slope = min(max(0.7 * slope + 0.3 * (new_z - z) / k, -max_slope), max_slope)
                z = new_z
            else:
                residuals.append(0.0)
            if colour is not None:
                colour = (0.9 * colour[0] + 0.1 * L[yi, xi], 0.9 * colour[1] + 0.1 * A[yi, xi],
                          0.9 * colour[2] + 0.1 * B[yi, xi])
            px, py = cx, cy
            pts.append((px, py))
            vis.append(True)
            zs.append(z if has_depth else np.nan)
        return pts, vis, zs, residuals

    def initial_direction(self, p, z):
        """Principal axis of the cable pixels around the prompt at the prompt's height."""
        img = self.img
        xi, yi = int(round(p[0])), int(round(p[1]))
        r = int(max(4, 2 * self.width_at(xi, yi)))
        y0, y1, x0, x1 = max(0, yi - r), min(self.H, yi + r + 1), max(0, xi - r), min(self.W, xi + r + 1)
        sel = img.foreground[y0:y1, x0:x1].copy()
        if img.depth is not None:
            sel &= np.abs(img.depth[y0:y1, x0:x1] - z) < self.cfg.start_tolerance * self.cfg.cable_diameter
        ys, xs = np.nonzero(sel)
        if len(xs) < 3:
            return np.array([1.0, 0.0])
        pts = np.column_stack([xs, ys]).astype(float)
        pts -= pts.mean(0)
        _, _, vt = np.linalg.svd(pts, full_matrices=False)
        return vt[0]


def walk(img: Image, prompt, cfg: EmbeddedConfig) -> Walk | None:
    """Walk the cable under ``prompt`` (x, y) both ways; None when the prompt is not on a cable."""
    w = _Walker(img, cfg)
    x, y = float(prompt[0]), float(prompt[1])
    if not w.inside(x, y):
        return None
    xi, yi = int(round(x)), int(round(y))
    w.focal = w.focal_at(x, y)
    # Snap to the centre line across the cable's direction (a prompt may sit on an edge).
    z = float(img.depth[yi, xi]) if img.depth is not None else 0.0
    u = w.initial_direction((x, y), z)
    c = w.recentre((x, y), u, z, None, np.inf if img.depth is None else cfg.start_tolerance * cfg.cable_diameter)
    if c is None:
        return None
    xi, yi = int(round(c[0])), int(round(c[1]))
    z = float(img.depth[yi, xi]) if img.depth is not None else np.nan
    colour = img.lab[yi, xi].copy()
    max_steps = int(2 * (w.W + w.H) / cfg.step)
    fwd = w.walk_one_way(c, u, z, colour, max_steps)
    stop_fwd = w.stop
    bwd = w.walk_one_way(c, -u, z, colour, max_steps)
    stop_bwd = w.stop
    # The direction at the prompt comes from the pixels around it, which near a crossing or a
    # neighbour belong to other cables too: 51 deg off in a bin, one side's walk turned into another
    # cable at once. The longer side's walk has found the cable's heading: the other side is
    # walked again along its reverse when that differs.
    (long_pts, long_u), short_is_fwd = ((bwd[0], -u), True) if len(bwd[0]) > len(fwd[0]) else ((fwd[0], u), False)
    if len(long_pts) > cfg.heading_steps:
        near = np.asarray(long_pts[1:cfg.heading_steps + 1], float)
        h = np.linalg.svd(near - near.mean(0), full_matrices=False)[2][0]
        h = h if float(h @ (near[-1] - near[0])) >= 0 else -h
        if float(h @ long_u) < np.cos(np.radians(cfg.heading_redo_deg)):
            again = w.walk_one_way(c, -h, z, colour, max_steps)
            if len(again[0]) > len(fwd[0] if short_is_fwd else bwd[0]):
                if short_is_fwd:
                    fwd, stop_fwd = again, w.stop
                else:
                    bwd, stop_bwd = again, w.stop
    pts = bwd[0][::-1] + [tuple(c)] + fwd[0]
    vis = bwd[1][::-1] + [True] + fwd[1]
    zs = bwd[2][::-1] + [z] + fwd[2]
    res = bwd[3] + fwd[3]
    vis_arr = np.array(vis)
    agreement = 1 - 0.5 * (np.mean(res) if res else 1.0)
    if img.depth is not None:
        score = agreement
        for at_start, stop in ((True, stop_bwd), (False, stop_fwd)):
            score *= END_WEIGHT[_end_kind(w, pts, zs, vis_arr, at_start, stop, colour)]
        if cfg.cable_length > 0 and np.isfinite(z) and z > 0:
            # the share of the whole cable that was seen (its length in the image at the walk's
            # range) refines the score by at most LENGTH_WEIGHT
            seen = min(1.0, vis_arr.sum() * cfg.step / (cfg.cable_length * w.focal / z))
            score *= 1 - LENGTH_WEIGHT * (1 - seen)
        score = float(score)
    else:
        score = float(vis_arr.mean() * agreement)
    return Walk(_smooth_runs(np.array(pts), vis_arr, cfg.smooth_steps), vis_arr, np.array(zs, float), score,
                (stop_bwd, stop_fwd))


# What each way a walk can end says about its being the whole cable (the Score paragraph above):
# closed where the cable ends, open where it goes on out of sight, unknown where nothing tells.
# An open end at 0.45 puts a walk under 0.45 (times its agreement): under the default min_score
# 0.5, which keeps walks closed at both ends, and, where its heights agree, over the full run's
# 0.3, whose sparser pile of longer cables has few that pass under nothing (weighted 0.3, 4 of 14
# full-run bins kept no mask select-grasp could use); two open ends stay under 0.2.
END_WEIGHT = {
    "connector": 1.0,  # the cable's own connector: its end
    "falls": 1.0,  # the surface falls away to something lower, where no connector could show
    "falls-no-connector": 0.45,  # ... where the cables carry connectors, the colour could show one and did not
    "hidden": 0.45,  # under something nearer: it goes on beneath
    "edge": 0.45,  # out of the image
    "steep": 0.7,  # the cable itself goes on down, steeper than the walk follows: a piece, but not hidden
    "level": 0.7,  # something at the cable's own height that the walk did not take (a branch, a neighbour)
    "hole": 0.7,  # no depth beyond the end
    "short": 0.3,  # too few points to tell a direction
}
# A given length reorders walks closed at both ends (a whole cable before a stretch between two
# connectors lying on it) and keeps them above the default min_score where their heights agree.
LENGTH_WEIGHT = 0.25


def _end_kind(w: _Walker, pts, zs, visible: np.ndarray, at_start: bool, stop: str, colour) -> str:
    """How one side of a walk ended: a key of END_WEIGHT.

    Looking on from the last seen point along the walk's direction there. The cable's connector:
    another colour at about the cable's height right at the end (the walker stops just short of
    it, its section being wider), or further on where the cable goes on in its own colour past
    the walk's end, sloping down into a connector that hangs lower — another colour taking over
    without a step in the surface (the floor or a lower cable lies a diameter below a cable's top,
    one lying across it is nearer) and going on without one. Otherwise the first surface off the
    cable's height within two widths decides: nearer (hidden), lower (falls; steep where, with
    colour to tell, it is the cable's own surface sloping down without a step), past the image
    (edge); all at its height (level), or no depth (hole). Where the image is uniform (a depth
    image imported without colour) or the cables carry no connectors, a fall is all an end shows.
    """
    img, cfg = w.img, w.cfg
    if stop == "connector":
        return "connector"
    idx = np.flatnonzero(visible)
    if len(idx) < 2:
        return "short"
    if at_start:
        idx = idx[::-1]
    end, inner = idx[-1], idx[max(0, len(idx) - 5)]
    e = np.asarray(pts[end], float)
    u = e - np.asarray(pts[inner], float)
    z = zs[end]
    if np.hypot(*u) < 1e-6 or not np.isfinite(z) or z <= 0:
        return "short"
    u /= np.hypot(*u)
    D = cfg.cable_diameter
    px_per_m = w.focal_at(e[0], e[1]) / z
    reach = int(np.ceil(2 * D * px_per_m)) + 1
    length = cfg.connector_length * px_per_m
    H, W = w.H, w.W
    colour_seen = False
    if colour is not None:
        t = np.arange(1.0, max(3.0, length, reach) + 1)
        q = np.rint(e + t[:, None] * u).astype(int)
        q = q[(q[:, 0] >= 0) & (q[:, 0] < W) & (q[:, 1] >= 0) & (q[:, 1] < H)]
        delta = np.linalg.norm(img.lab[q[:, 1], q[:, 0]] - colour, axis=1)
        colour_seen = bool((delta > 1.0).any())
        if colour_seen and cfg.connector_length > 0:
            other = delta > cfg.max_colour_delta
            d = img.depth[q[:, 1], q[:, 0]]
            if (other & (d >= z - 0.8 * D) & (d <= z + D))[:max(2, int(0.5 * length))].mean() >= 0.5:
                return "connector"
            k = int(np.argmax(other)) if other[:int(length) + 1].any() else None
            if k is not None:
                box = slice(k, k + max(2, int(0.3 * length)))
                seen = d[:box.stop] < FAR / 2
                path = np.concatenate([[z], d[:box.stop][seen]])
                if ((other & (d < FAR / 2))[box].mean() >= 0.7 and np.all(np.abs(np.diff(path)) <= 0.5 * D)
                        and d[:k + 1][seen[:k + 1]].min(initial=z) >= z - 0.5 * D):
                    return "connector"
    seen_depth, before, own = False, z, colour_seen
    for t in range(1, reach + 1):
        x, y = int(round(e[0] + t * u[0])), int(round(e[1] + t * u[1]))
        if not (0 <= x < W and 0 <= y < H):
            return "edge"
        d = img.depth[y, x]
        if d >= FAR / 2:
            continue
        seen_depth = True
        if d < z - 0.5 * D:
            return "hidden"
        own = own and abs(d - before) <= 0.5 * D and np.linalg.norm(img.lab[y, x] - colour) <= cfg.max_colour_delta
        if d > z + 0.5 * D:
            if own:
                return "steep"
            return "falls-no-connector" if colour_seen and cfg.connector_length > 0 else "falls"
        before = d
    return "level" if seen_depth else "hole"


def _smooth_runs(pts: np.ndarray, visible: np.ndarray, half_window: int) -> np.ndarray:
    """Moving average of the centre line over +-``half_window`` steps within each visible run.

    Each step's centre is the middle of a run of whole pixels, good to about +-0.45 px (measured
    against the rendered truth); the mask is only 6-7 px wide, so that jitter alone put a pixel
    column of the neighbour into it. Over +-2 steps (+-6 px) a cable bends by a small fraction
    of a pixel. The window shrinks at a run's ends so that ends stay where they were seen."""
    out = pts.copy()
    if half_window <= 0:
        return out
    n = len(pts)
    k = 0
    while k < n:
        if not visible[k]:
            k += 1
            continue
        e = k
        while e + 1 < n and visible[e + 1]:
            e += 1
        run = pts[k:e + 1]
        c = np.vstack([np.zeros((1, 2)), np.cumsum(run, 0)])
        i = np.arange(len(run))
        h = np.minimum(half_window, np.minimum(i, len(run) - 1 - i))
        out[k:e + 1] = (c[i + h + 1] - c[i - h]) / (2 * h + 1)[:, None]
        k = e + 1
    return out


def walk_mask(img: Image, wk: Walk, cfg: EmbeddedConfig) -> np.ndarray:
    """The visible pixels of the walked cable (see the module docstring, Mask)."""
    import cv2

    H, W = img.foreground.shape
    out = np.zeros((H, W), bool)
    vis = wk.visible
    pts = wk.points
    if not vis.any():
        return out
    width = img.width_px
    has_depth = img.depth is not None
    if has_depth:
        z_path = wk.heights[vis & np.isfinite(wk.heights)]
        reach = 0.5 * cfg.cable_diameter * img.focal_max / max(float(z_path.min()), 1e-3) + 1
    else:
        reach = 0.5 * width + 1
    pad = int(np.ceil(reach)) + 2
    x0, y0 = np.maximum(np.floor(pts.min(0)).astype(int) - pad, 0)
    x1, y1 = np.minimum(np.ceil(pts.max(0)).astype(int) + pad + 1, [W, H])
    # The centre line rasterised, each pixel labelled with the step that drew it (1-based).
    which = np.zeros((y1 - y0, x1 - x0), np.int32)
    pix = (np.round(pts).astype(int) - (x0, y0)).tolist()
    for a in np.flatnonzero(vis[:-1] & vis[1:]).tolist():
        cv2.line(which, pix[a], pix[a + 1], a + 1, 1)
    if not which.any():
        return out
    # Distance to the walked centre line, exactly: the walk's points are sub-pixel and a mask
    # 6-7 px wide must be placed to a fraction of a pixel (one pixel column too many on a side
    # costs 15 % purity), while the distance to the rasterised line is off by up to half a
    # pixel. The nearest line pixel names the step; the distance to that step's segment is
    # measured from the sub-pixel points, and the step's height gives the width there.
    coarse, nearest = cv2.distanceTransformWithLabels((which == 0).astype(np.uint8), cv2.DIST_L2, 5,
                                                      labelType=cv2.DIST_LABEL_PIXEL)
    ly, lx = np.nonzero(which)
    step_of_label = np.zeros(len(ly) + 1, np.int64)
    step_of_label[1:] = which[ly, lx] - 1  # labels number the line's pixels in scan order
    cy, cx = np.nonzero(coarse <= reach)
    k = step_of_label[nearest[cy, cx]]
    # per step once, per pixel by index: the band holds some thousand pixels, the walk ~60 steps
    local = pts - (x0, y0)
    seg = local[1:] - local[:-1]
    seg_len2 = np.maximum(np.sum(seg * seg, 1), 1e-9)
    qx, qy = cx - local[k, 0], cy - local[k, 1]
    abx, aby = seg[k, 0], seg[k, 1]
    t = np.clip((qx * abx + qy * aby) / seg_len2[k], 0.0, 1.0)
    dist = np.hypot(qx - t * abx, qy - t * aby)
    if has_depth:
        z = wk.heights[k]
        half = 0.5 * cfg.cable_diameter * img.focal[cy + y0, cx + x0] / z
    else:
        half = 0.5 * width
    inside = dist <= half - cfg.edge_margin
    crop = np.zeros((y1 - y0, x1 - x0), bool)
    if has_depth:
        # The band of the cable's own surface, on the measured depth: a cable on top (nearer) and
        # the neighbours (farther) stay out. Single pixels outside the band are sensor noise, not
        # another cable, and are kept (an opening of the refused set); a pixel without depth
        # (dropped at the cable's edge) has no evidence against it and stays in.
        D = cfg.cable_diameter
        d = img.raw_depth[cy + y0, cx + x0]
        refused = np.zeros((y1 - y0, x1 - x0), np.uint8)
        refused[cy, cx] = (d < z - 0.3 * D) | (d > z + 0.7 * D)
        refused = cv2.morphologyEx(refused, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        crop[cy, cx] = inside & (refused[cy, cx] == 0)
    else:
        crop[cy, cx] = inside & img.foreground[cy + y0, cx + x0]
    out[y0:y1, x0:x1] = crop
    return out


def connector_masks(img: Image, wk: Walk, cfg: EmbeddedConfig, body: np.ndarray) -> np.ndarray:
    """The connector at each end of the walk, where there is one (depth only).

    Beyond an end, within the connector's footprint (its size from the config, scaled by the
    depth, with room for a walk that stopped a little short of it), the connector is the surface
    of another colour than the cable's that starts at the end at about the cable's height and
    continues without a depth jump: a box face is smooth, while the floor or a lower cable beside
    it lies behind a jump. No fixed height band: a connector resting lower than the cable's end
    (the cable rising off it) is tilted by up to a few centimetres. A cable crossing there has
    the cable's colour and stays out; a candidate smaller than a third of the footprint, or
    centred off the cable's axis, is no connector.
    """
    import cv2

    H, W = img.foreground.shape
    out = np.zeros((H, W), bool)
    if img.depth is None or cfg.connector_length <= 0 or len(wk.points) < 3:
        return out
    vis = np.flatnonzero(wk.visible)
    if len(vis) < 3:
        return out
    D = cfg.cable_diameter
    bx, by, bw, bh = cv2.boundingRect(body.view(np.uint8))
    if bw == 0:
        return out
    # the mean over the body's box, not the image: the body is a few hundred pixels of ~10^5
    box = (slice(by, by + bh), slice(bx, bx + bw))
    cable_colour = np.float32(cv2.mean(img.lab[box], mask=body[box].view(np.uint8))[:3])
    for end, inner in ((vis[0], vis[min(3, len(vis) - 1)]), (vis[-1], vis[max(-4, -len(vis))])):
        # An end reached by a jump across a hidden stretch and a step or two beyond it may be
        # a glimpse of another cable: its direction is unknown, and so is whose connector is there.
        if not wk.visible[min(end, inner):max(end, inner) + 1].all():
            continue
        e = wk.points[end]
        u = e - wk.points[inner]
        if np.hypot(*u) < 1e-6:
            continue
        u /= np.hypot(*u)
        n = np.array([-u[1], u[0]])
        z = wk.heights[end]
        xi, yi = int(round(e[0])), int(round(e[1]))
        if not (0 <= xi < W and 0 <= yi < H) or not np.isfinite(z):
            continue
        px = float(img.focal[yi, xi]) / z
        length, half_w = 1.6 * cfg.connector_length * px, 0.5 * cfg.connector_width * px
        # A connector sits on the axis: where nothing of another colour at the cable's height
        # lies on the axis just beyond the end, there is none (and the footprint costs ~1 ms).
        t = np.arange(1.0, 0.4 * length + 1)[:, None]
        beside = np.array([-2.0, 0.0, 2.0])[None, :]
        ax = np.clip(np.round(e[0] + t * u[0] + beside * n[0]).astype(int), 0, W - 1)
        ay = np.clip(np.round(e[1] + t * u[1] + beside * n[1]).astype(int), 0, H - 1)
        da = img.depth[ay, ax]
        dlab = img.lab[ay, ax] - cable_colour
        if not ((np.einsum("ijk,ijk->ij", dlab, dlab) > cfg.max_colour_delta ** 2)
                & (da >= z - 0.8 * D) & (da <= z + D)).any():
            continue
        r = int(np.ceil(length + half_w)) + 2
        x0, x1, y0, y1 = max(0, xi - r), min(W, xi + r + 1), max(0, yi - r), min(H, yi + r + 1)
        # the footprint's own box (and a pixel around it, the depth-jump test's neighbours) inside
        # that square: a connector lies ahead of the end, not around it
        corners = e + np.array([[a * u[0] + c * n[0], a * u[1] + c * n[1]]
                                for a in (-1.0, length) for c in (-1.25 * half_w, 1.25 * half_w)])
        (cx0, cy0), (cx1, cy1) = np.floor(corners.min(0)).astype(int) - 1, np.ceil(corners.max(0)).astype(int) + 1
        x0, x1, y0, y1 = max(x0, int(cx0)), min(x1, int(cx1) + 1), max(y0, int(cy0)), min(y1, int(cy1) + 1)
        if x1 <= x0 or y1 <= y0:
            continue
        gx, gy = (np.arange(x0, x1) - e[0])[None, :], (np.arange(y0, y1) - e[1])[:, None]
        along, across = gx * u[0] + gy * u[1], gx * n[0] + gy * n[1]
        footprint = (along >= -1) & (along <= length) & (np.abs(across) <= 1.25 * half_w)
        d = img.depth[y0:y1, x0:x1]
        dlab = img.lab[y0:y1, x0:x1] - cable_colour
        other_colour = np.einsum("ijk,ijk->ij", dlab, dlab) > cfg.max_colour_delta ** 2
        smooth = _no_depth_jump(d, cfg.max_jump)
        cand = footprint & other_colour & smooth
        # The connector starts at the end, at about the cable's height: its top is nearer than
        # the cable's by half their difference in height (4.5-6.5 mm here); another connector
        # lying on top of it is nearer by a whole box height.
        seed = cand & (along <= 0.4 * length) & (d >= z - 0.8 * D) & (d <= z + D)
        k, labels = cv2.connectedComponents(cand.astype(np.uint8), connectivity=4)
        hit = np.unique(labels[seed & (labels > 0)])
        if len(hit) == 0:
            continue
        blob = np.zeros(k, bool)
        blob[hit] = True
        blob = blob[labels]
        # the ring of pixels on the connector's side of its outline (a jump, so not in cand)
        ring = cv2.dilate(blob.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool) & ~blob
        near_enough = (d <= d[blob].max() + cfg.max_jump) | ~np.isfinite(img.raw_depth[y0:y1, x0:x1])
        blob |= ring & footprint & other_colour & near_enough
        if blob.sum() < (2 / 3) * (length / 1.6 * 1.3) * half_w:  # a third of the connector's area
            continue
        # a connector sits on the cable's axis; a blob off to one side is a neighbour's
        if abs(across[blob].mean()) > 0.5 * half_w:
            continue
        out[y0:y1, x0:x1] |= blob
    return out


def _no_depth_jump(d: np.ndarray, jump: float) -> np.ndarray:
    """Pixels whose 4 neighbours all lie within ``jump`` of them (and that have depth)."""
    ok = d < FAR / 2
    ok[1:] &= np.abs(d[1:] - d[:-1]) <= jump
    ok[:-1] &= np.abs(d[:-1] - d[1:]) <= jump
    ok[:, 1:] &= np.abs(d[:, 1:] - d[:, :-1]) <= jump
    ok[:, :-1] &= np.abs(d[:, :-1] - d[:, 1:]) <= jump
    return ok


def segment_prompt(img: Image, prompt, cfg: EmbeddedConfig) -> tuple[np.ndarray, float, Walk | None]:
    """Mask and score of the cable under ``prompt``, and the walk that found it."""
    wk = walk(img, prompt, cfg)
    H, W = img.foreground.shape
    if wk is None:
        return np.zeros((H, W), bool), 0.0, None
    body = walk_mask(img, wk, cfg)
    return body | connector_masks(img, wk, cfg, body), wk.score, wk
