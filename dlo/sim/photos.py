"""Photo-like images of a few cables on a dark cloth, rendered by pybullet, with per-cable truth.

A development set for RGB-only segmentation (``dlo sim new-photos``; scored by ``dlo eval segment
--dataset``): 1-4 cables of one colour and diameter lie on a plain dark cloth, seen from straight
above, crossing each other and themselves (loops) several times, ends leaving the frame.

* Shapes: each cable is a smooth random planar curve drawn by its curvature along the arc length:
  a slow meander (a sum of sinusoids) plus, per loop, a smooth bump whose integral turns the heading
  through a full turn (a loop that crosses itself). Curves are re-drawn until the image holds
  ``min_crossings`` crossings inside the frame.
* Over and under: cables are stacked in their order, and within a cable its later length lies over
  its earlier length (a loop's second pass goes over the first). Wherever a piece must rest on an
  earlier one its centre rises to touch it, and the cable drapes down from there to the cloth along
  a cosine over ``drape`` diameters either side: a clean crossing, smooth as a stiff cable bends.
* Rendering: one tube mesh per cable (``dlo.sim.cable.tube_mesh``, smooth normals: shading across
  the round body) on a large box, lit by one directional light, through the pinhole model of
  ``dlo.sim.camera`` (an uncalibrated photo's intrinsics, ``Intrinsics.centred``), with
  ER_TINY_RENDERER in DIRECT mode. Per-cable truth is the segmentation buffer (body -> cable).
  The tiny renderer's own shadows do not work at this scale (its depth bias is 0.2 scene units, twenty
  cable diameters) and it has no white highlight; so the shadows are marched over the height field of
  its depth buffer, and a second shot lit along the half vector gives each cable pixel's highlight.
* Photo: the cloth gets its colour (a dark tint at a drawn L*) and texture (grain, blotches)
  afterwards; then shadows, highlights, a brightness gradient and vignette over the whole image, a
  slight blur, sensor noise, and one JPEG encode/decode.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from dlo.config import field
from dlo.errors import InputError
from dlo.geometry import Intrinsics, arc_length, project, resample, transform
from dlo.world import CameraSpec

Range = tuple[float, float]

# Colours of cable insulation as sRGB in [0, 1] (common wiring colours; black is left out: on a
# black cloth it is a task of its own).
CABLE_COLOURS = [
    (0.78, 0.10, 0.08),  # red
    (0.10, 0.30, 0.75),  # blue
    (0.90, 0.78, 0.10),  # yellow
    (0.12, 0.55, 0.22),  # green
    (0.92, 0.45, 0.08),  # orange
    (0.90, 0.90, 0.88),  # white
    (0.55, 0.56, 0.58),  # grey
    (0.35, 0.65, 0.88),  # light blue
    (0.50, 0.22, 0.62),  # violet
]
# Cloth tints (sRGB, any lightness: the photo's L* is drawn separately): grey/black, dark blue, dark
# brown, dark green.
CLOTH_TINTS = [(0.5, 0.5, 0.5), (0.30, 0.36, 0.55), (0.50, 0.38, 0.28), (0.33, 0.42, 0.33)]


@dataclasses.dataclass
class PhotoConfig:
    """Every random choice is drawn uniformly from its range, per image, from the image's seed."""

    size: tuple[int, int] = field((896, 672), "image width, height, px")
    camera_height: float = field(
        0.45, "camera above the cloth, m, looking straight down with a 60 deg horizontal field of view (the "
        "intrinsics ``dlo segment --rgb`` assumes for a photo): at 896 px wide, ~1700 px per m on the cloth", gt=0)
    cables: tuple[int, int] = field((1, 4), "number of cables (inclusive range)")
    diameter_px: Range = field((8.0, 22.0), "cable diameter as it appears on the image, px (one per image)")
    length_px: Range = field((1000.0, 2400.0), "length of each cable, px on the image (the diagonal is 1120)")
    loops: tuple[int, int] = field((0, 2), "loops per cable (inclusive range): full turns that cross themselves")
    loop_radius: Range = field((30.0, 110.0), "radius of a loop (its tightest bend), px; at least 1.6 diameters")
    meander_radius: Range = field((120.0, 400.0), "smallest bend radius of the slow meander, px")
    min_crossings: int = field(2, "crossings inside the frame (a cable's with itself or with another) an image "
                               "must have; its shapes are re-drawn until it does")
    drape: float = field(3.0, "a cable lying over another drapes down to the cloth over this many diameters")
    colours: list[tuple[float, float, float]] = field(
        CABLE_COLOURS, "cable colours, sRGB 0-1: one per image, all its cables alike")
    colour_jitter: float = field(0.06, "relative spread of the colour's brightness from image to image")
    cloth_tints: list[tuple[float, float, float]] = field(CLOTH_TINTS, "cloth hues, sRGB 0-1 (lightness ignored)")
    cloth_lightness: Range = field((5.0, 35.0), "cloth lightness, CIE L* (a dark cloth or table)")
    cloth_texture: Range = field((0.02, 0.07), "relative amplitude of the cloth's grain and blotches")
    light_elevation: Range = field((35.0, 75.0), "light's elevation above the cloth, deg (azimuth: any)")
    ambient: Range = field((0.3, 0.5), "renderer's ambient coefficient: the light the cables' far sides get")
    diffuse: Range = field((0.5, 0.7), "renderer's diffuse coefficient: the direct light")
    sheen: Range = field((0.05, 0.35), "brightness of the insulation's white highlight (0-1)")
    shininess: Range = field((6.0, 25.0), "Phong exponent of the highlight: higher, a narrower streak")
    shadow: Range = field((0.3, 0.6), "a cable's shadow darkens what it falls on by this fraction")
    shadow_softness: Range = field((1.0, 4.0), "width of the shadows' penumbra, px")
    gradient: Range = field((0.05, 0.35), "brightness falls by this fraction across the image, in a random "
                            "direction (uneven light)")
    vignette: Range = field((0.0, 0.25), "brightness falls by this fraction from the centre to the corners")
    blur_sigma: Range = field((0.5, 1.0), "Gaussian blur of the optics, px")
    noise_sigma: Range = field((1.5, 4.0), "sensor noise, grey levels (0-255)")
    jpeg_quality: tuple[int, int] = field((80, 95), "JPEG quality (inclusive range)")


@dataclasses.dataclass
class Photo:
    jpeg: bytes  # the encoded image; ``rgb`` is what it decodes to
    rgb: np.ndarray  # uint8 H x W x 3
    masks: np.ndarray  # bool K x H x W: each cable's visible pixels
    centrelines: list[np.ndarray]  # per cable N x 2 px (x, y); runs outside the image where the cable does


def render_photo(seed: int, config: PhotoConfig) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """-> (rgb uint8 H x W x 3, masks bool K x H x W, centrelines: per cable N x 2 px)."""
    photo = make_photo(seed, config)
    return photo.rgb, photo.masks, photo.centrelines


def make_photo(seed: int, config: PhotoConfig) -> Photo:
    _check(config)
    rng = np.random.default_rng(seed)
    W, H = config.size
    intr = Intrinsics.centred(W, H)
    looking_down = transform(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, config.camera_height])
    cam = CameraSpec("photo", "photo", intr, looking_down.tolist(), near=0.5 * config.camera_height,
                     far=2.0 * config.camera_height)
    m_per_px = config.camera_height / intr.fx  # on the cloth
    diameter = rng.uniform(*config.diameter_px)
    paths_px = _layout(rng, config, diameter)
    radius = diameter * m_per_px / 2
    paths = [np.column_stack([(q[:, 0] - intr.cx) * m_per_px, -(q[:, 1] - intr.cy) * m_per_px]) for q in paths_px]
    heights = _heights(paths, radius, config.drape)
    centres = [np.column_stack([q, z]) for q, z in zip(paths, heights)]

    colour = np.asarray(config.colours[rng.integers(len(config.colours))], float)
    colour = np.clip(colour * (1 + config.colour_jitter * rng.standard_normal()), 0, 1)
    light = Light(rng.uniform(0, 2 * np.pi), np.radians(rng.uniform(*config.light_elevation)))
    rgb, cable, height, n_dot_h = _render(cam, centres, radius, colour, light, rng.uniform(*config.ambient),
                                          rng.uniform(*config.diffuse))
    masks = np.stack([cable == k for k in range(len(centres))])
    rgb = _finish(rgb, cable, height, n_dot_h, light, rng, config, m_per_px)
    jpeg, rgb = _jpeg(rgb, int(rng.integers(config.jpeg_quality[0], config.jpeg_quality[1] + 1)))
    centrelines = [project(intr.matrix(), looking_down, c)[0] for c in centres]
    return Photo(jpeg, rgb, masks, centrelines)


@dataclasses.dataclass
class DatasetReport:
    images: int
    cables: int
    crossings: int
    seconds_per_image: float


def write_dataset(out: Path, count: int, seed: int, config: PhotoConfig,
                  progress: Callable[[int, int, str], None] | None = None) -> DatasetReport:
    """``count`` photos (image k from seed ``seed + k``) into the new or empty folder ``out``, in the
    layout of the real datasets (``dlo eval segment --dataset``): ``NNNNN.jpg``, ``NNNNN_mask_K.png``
    per cable, ``NNNNN_mask_all.png``, and ``NNNNN.txt`` with one row per cable, ``n x0 y0 ... x(n-1)
    y(n-1)``: its centreline as n points, px (outside the image where the cable leaves it). Everything
    is written into a hidden sibling folder that is renamed to ``out`` at the end: a failure leaves
    nothing."""
    if count < 1:
        raise InputError(f"--count must be at least 1, got {count}")
    _check(config)
    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise InputError(f"{out}: exists and is not an empty folder")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    except OSError as e:
        raise InputError(f"{out}: cannot write there ({e.strerror})") from None
    try:
        os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes 0700; the dataset is an ordinary folder
        cables = crossed = 0
        t0 = time.perf_counter()
        for k in range(count):
            photo = make_photo(seed + k, config)
            stem = tmp / f"{k:05d}"
            stem.with_suffix(".jpg").write_bytes(photo.jpeg)
            for c, mask in enumerate(photo.masks):
                _write_png(Path(f"{stem}_mask_{c}.png"), mask)
            _write_png(Path(f"{stem}_mask_all.png"), photo.masks.any(0))
            stem.with_suffix(".txt").write_text("".join(_centreline_row(q) for q in photo.centrelines))
            cables += len(photo.masks)
            crossed += len(crossings(photo.centrelines, config.size))
            if progress is not None:
                progress(k + 1, count, f"{stem.name}.jpg: {len(photo.masks)} cables")
        if out.exists():
            out.rmdir()
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return DatasetReport(count, cables, crossed, (time.perf_counter() - t0) / count)


def _write_png(path: Path, mask: np.ndarray) -> None:
    import cv2

    ok, buf = cv2.imencode(".png", mask.astype(np.uint8) * 255)
    if not ok:
        raise RuntimeError(f"{path}: PNG encoding failed")
    path.write_bytes(buf.tobytes())


def _centreline_row(points: np.ndarray) -> str:
    """One cable's row of the datasets' ``.txt``: point count, then x y per point, whole px every ~4 px."""
    q = np.rint(resample(points, 4.0)).astype(int)
    q = q[np.r_[True, np.any(q[1:] != q[:-1], axis=1)]]
    return " ".join(map(str, [len(q), *q.ravel()])) + "\n"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _check(config: PhotoConfig) -> None:
    W, H = config.size
    if W < 16 or H < 16:
        raise InputError(f"size {config.size}: at least 16 x 16 px")
    for name in ("cables", "diameter_px", "length_px", "loops", "loop_radius", "meander_radius", "cloth_lightness",
                 "cloth_texture", "light_elevation", "ambient", "diffuse", "sheen", "shininess", "shadow",
                 "shadow_softness", "gradient", "vignette", "blur_sigma", "noise_sigma", "jpeg_quality"):
        lo, hi = getattr(config, name)
        if not 0 <= lo <= hi:
            raise InputError(f"{name} {[lo, hi]}: expected 0 <= low <= high")
    if config.cables[0] < 1:
        raise InputError(f"cables {list(config.cables)}: at least one cable")
    if config.diameter_px[0] <= 0 or config.loop_radius[0] <= 0 or config.meander_radius[0] <= 0:
        raise InputError("diameter_px, loop_radius and meander_radius must be positive")
    if not config.colours or not config.cloth_tints:
        raise InputError("colours and cloth_tints need at least one entry each")
    if not 1 <= config.jpeg_quality[0] <= config.jpeg_quality[1] <= 100:
        raise InputError(f"jpeg_quality {list(config.jpeg_quality)}: within 1-100")
    if config.camera_height <= 0 or config.drape <= 0 or config.min_crossings < 0 or config.colour_jitter < 0:
        raise InputError("camera_height and drape must be positive, min_crossings and colour_jitter not negative")


# -- shapes ---------------------------------------------------------------------------------------

MAX_LAYOUTS = 200
MIN_INSIDE = 0.5  # of each cable's length, inside the frame
REST_GAP = 2.5  # drapes: how far back along itself a cable can rest on itself (a loop's first pass)
# diameters: a loop's second pass must come round beyond REST_GAP to rest on its first (the radius is
# raised for long drapes), and no tighter loop would make the two lie within a diameter before that
LOOP_RADIUS_MIN = 1.6


def _layout(rng: np.random.Generator, config: PhotoConfig, diameter: float) -> list[np.ndarray]:
    """The cables' centrelines on the image (px), re-drawn until each lies at least half inside the
    frame and enough of them cross there; if no draw does, the one with the most crossings."""
    W, H = config.size
    n = int(rng.integers(config.cables[0], config.cables[1] + 1))
    best, best_count = None, -1
    for _ in range(MAX_LAYOUTS):
        paths = [_cable_path(rng, config, diameter) for _ in range(n)]
        inside = [np.mean((q[:, 0] >= 0) & (q[:, 0] < W) & (q[:, 1] >= 0) & (q[:, 1] < H)) for q in paths]
        count = len(crossings(paths, config.size)) if min(inside) >= MIN_INSIDE else -1
        if count >= config.min_crossings:
            return paths
        if count > best_count or best is None:
            best, best_count = paths, count
    return best


def _cable_path(rng: np.random.Generator, config: PhotoConfig, diameter: float) -> np.ndarray:
    """One cable's centreline, px: its heading integrated from a smooth random curvature."""
    W, H = config.size
    ds = min(2.0, diameter / 4)
    length = rng.uniform(*config.length_px)
    s = np.arange(0.0, length + ds, ds)
    kappa = np.zeros_like(s)
    k_max = 1 / rng.uniform(*config.meander_radius)
    for _ in range(3):  # the meander: its amplitudes sum to at most k_max
        wavelength = rng.uniform(300, 1200)
        kappa += rng.uniform(-1, 1) * k_max / 3 * np.sin(2 * np.pi * s / wavelength + rng.uniform(0, 2 * np.pi))
    taken: list[tuple[float, float]] = []
    for _ in range(int(rng.integers(config.loops[0], config.loops[1] + 1))):
        wobble = rng.uniform(0, 0.35)  # a loop that is no circle: its curvature varies along it by this
        tightest = max(LOOP_RADIUS_MIN, (REST_GAP * config.drape + 2) / (2 * np.pi)) * diameter
        r = max(rng.uniform(*config.loop_radius), tightest * (1 + wobble))
        # a little more than a full turn, so that the loop crosses itself: at a curvature of about 1/r
        # along a flat top, reached and left along cosine ramps of length r
        turn = 2 * np.pi + rng.uniform(0.1, 0.6)
        half = (turn * r - r) / 2 + r
        for _ in range(20):  # loops on top of each other would coil: each gets its own stretch
            centre = rng.uniform(0.1, 0.9) * length
            if all(abs(centre - c) > half + h + r for c, h in taken):
                break
        else:
            continue
        taken.append((centre, half))
        ramp = np.clip((half - np.abs(s - centre)) / r, 0, 1)
        phase = rng.uniform(0, 2 * np.pi)
        bend = 0.5 * (1 - np.cos(np.pi * ramp)) * (1 + wobble * np.sin(2 * np.pi * s / (turn * r) + phase))
        kappa += rng.choice([-1, 1]) * turn * bend / (bend.sum() * ds)
    heading = rng.uniform(0, 2 * np.pi) + np.concatenate([[0.0], np.cumsum((kappa[1:] + kappa[:-1]) / 2 * ds)])
    xy = np.concatenate([[[0.0, 0.0]], np.cumsum(np.column_stack([np.cos(heading), np.sin(heading)])[:-1] * ds, 0)])
    # the cable's middle somewhere in the image's central part: its ends may leave the frame
    middle = xy[len(xy) // 2]
    return xy - middle + rng.uniform([0.25 * W, 0.25 * H], [0.75 * W, 0.75 * H])


def crossings(paths: list[np.ndarray], size: tuple[int, int]) -> list[tuple[int, int, np.ndarray]]:
    """Where centrelines (N x 2 px) cross inside the image: (cable a, cable b, point), a <= b (a == b: a
    cable crossing itself). Exact segment intersections of the polylines resampled at 3 px."""
    W, H = size
    lines = [resample(np.asarray(q, float), 3.0) for q in paths]
    out = []
    for a in range(len(lines)):
        for b in range(a, len(lines)):
            for point in _segment_intersections(lines[a], lines[b], same=a == b):
                if 0 <= point[0] <= W - 1 and 0 <= point[1] <= H - 1:
                    out.append((a, b, point))
    return out


def _segment_intersections(p: np.ndarray, q: np.ndarray, same: bool) -> list[np.ndarray]:
    from scipy.spatial import cKDTree

    mid_p, mid_q = (p[1:] + p[:-1]) / 2, (q[1:] + q[:-1]) / 2
    reach = max(np.linalg.norm(np.diff(p, axis=0), axis=1).max(), np.linalg.norm(np.diff(q, axis=0), axis=1).max())
    pairs = cKDTree(mid_p).query_ball_tree(cKDTree(mid_q), reach)
    i = np.repeat(np.arange(len(pairs)), [len(x) for x in pairs])
    j = np.concatenate([np.asarray(x, int) for x in pairs]) if len(i) else np.zeros(0, int)
    if same:  # each pair once, neighbours (which share a vertex) never
        keep = j > i + 1
        i, j = i[keep], j[keep]
    a, b, c, d = p[i], p[i + 1], q[j], q[j + 1]
    r, t = b - a, d - c
    denom = r[:, 0] * t[:, 1] - r[:, 1] * t[:, 0]
    ac = c - a
    with np.errstate(divide="ignore", invalid="ignore"):
        u = (ac[:, 0] * t[:, 1] - ac[:, 1] * t[:, 0]) / denom
        v = (ac[:, 0] * r[:, 1] - ac[:, 1] * r[:, 0]) / denom
    hit = (np.abs(denom) > 1e-12) & (u >= 0) & (u < 1) & (v >= 0) & (v < 1)
    return list(a[hit] + u[hit, None] * r[hit])


def _heights(paths: list[np.ndarray], radius: float, drape: float) -> list[np.ndarray]:
    """Height of each centreline point (m) over the cloth: on it (``radius``) where nothing lies
    beneath, else touching whatever lies beneath, with a cosine drape either side.

    A point rests on the points of earlier cables, and on its own cable's points more than
    ``REST_GAP`` drapes back along it, that lie within a diameter of it. Since a drape (with its
    smoothing) reaches less far than that, the heights depend on strictly earlier points only, and the
    iteration (each pass settles one more layer) ends."""
    from scipy.spatial import cKDTree

    points = np.concatenate(paths)
    cable = np.concatenate([np.full(len(q), k) for k, q in enumerate(paths)])
    s = np.concatenate([arc_length(q) for q in paths])
    d = 2 * radius
    i, j = cKDTree(points).query_pairs(d, output_type="ndarray").T  # i < j: j is the later point
    later = (cable[i] < cable[j]) | (s[j] - s[i] > REST_GAP * drape * d)
    i, j = i[later], j[later]
    rise = np.sqrt(np.maximum(d * d - np.sum((points[i] - points[j]) ** 2, axis=1), 0.0))
    starts = np.cumsum([0] + [len(q) for q in paths])
    spacing = [np.mean(np.diff(arc_length(q))) for q in paths]
    z = np.full(len(points), radius)
    for _ in range(64):
        need = np.full(len(points), radius)
        np.maximum.at(need, j, z[i] + rise)
        new = np.concatenate([_drape(need[a:b], radius, drape * d / ds) for a, b, ds in
                              zip(starts[:-1], starts[1:], spacing)])
        if np.array_equal(new, z):
            break
        z = new
    return [z[a:b] for a, b in zip(starts[:-1], starts[1:])]


def _drape(need: np.ndarray, floor: float, reach: float) -> np.ndarray:
    """A smooth profile over ``need`` (heights a cable must reach at its points) that falls from each
    to ``floor`` along a cosine over ``reach`` points either side. Between two supports closer than
    the reach the cable bridges rather than dips (a stiff cable does), and the highest of the cosines,
    which kinks where one takes over from another (a step in the shading), is smoothed; what the
    smoothing took off the tops is draped back on."""
    from scipy.ndimage import gaussian_filter1d, grey_closing

    lift = need - floor
    top = grey_closing(_highest_cosine(lift, reach), size=max(1, int(reach)), mode="nearest")
    smooth = gaussian_filter1d(top, reach / 6, mode="nearest")
    return floor + smooth + _highest_cosine(np.maximum(lift - smooth, 0.0), reach)


def _highest_cosine(lift: np.ndarray, reach: float) -> np.ndarray:
    out = lift.copy()
    for o in range(1, int(np.ceil(reach))):
        w = 0.5 * (1 + np.cos(np.pi * o / reach))
        np.maximum(out[o:], lift[:-o] * w, out=out[o:])
        np.maximum(out[:-o], lift[o:] * w, out=out[:-o])
    return out


# -- rendering ------------------------------------------------------------------------------------


@dataclasses.dataclass
class Light:
    azimuth: float  # towards the light, on the image: 0 along +x (right), pi/2 along +y (down), rad
    elevation: float  # above the cloth, rad

    def world(self) -> list[float]:
        """Unit vector towards the light in the world (the camera's image y is the world's -y)."""
        c = np.cos(self.elevation)
        return [c * np.cos(self.azimuth), -c * np.sin(self.azimuth), np.sin(self.elevation)]


def _render(cam: CameraSpec, centres: list[np.ndarray], radius: float, colour: np.ndarray, light: Light,
            ambient: float, diffuse: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """-> (rgb float H x W x 3 in 0-1, cable index per pixel (-1: cloth), height over the cloth per pixel in
    m, the cosine between each cable pixel's normal and the light's half vector (its highlight))."""
    from dlo.geometry import invert
    from dlo.sim.cable import tube_mesh
    from dlo.sim.camera import GL_FROM_OPTICAL, projection_matrix
    from dlo.sim.quiet import c_stdout_silenced

    with c_stdout_silenced():
        import pybullet as p

        client = p.connect(p.DIRECT)
    kw = {"physicsClientId": client}
    W, H = cam.intrinsics.width, cam.intrinsics.height
    T = np.asarray(cam.T_world_camera)
    view = invert(T @ GL_FROM_OPTICAL).T.flatten().tolist()
    proj = projection_matrix(cam).T.flatten().tolist()
    try:
        extent = 4 * T[2, 3]  # the cloth reaches beyond the image whatever the cables' heights
        box = p.createVisualShape(p.GEOM_BOX, halfExtents=[extent, extent, 0.01], rgbaColor=[0.5, 0.5, 0.5, 1],
                                  **kw)
        p.createMultiBody(0, -1, box, [0, 0, -0.01], **kw)
        body_cable = {}
        for k, c in enumerate(centres):
            verts, normals, tris = tube_mesh(c, radius, ring=16, spacing=radius / 2)
            vis = p.createVisualShape(p.GEOM_MESH, vertices=verts.tolist(), normals=normals.tolist(),
                                      indices=tris.ravel().tolist(), rgbaColor=[*colour, 1.0], **kw)
            body_cable[p.createMultiBody(0, -1, vis, [0, 0, 0], **kw)] = k

        def shot(direction, ambient_coeff, diffuse_coeff):
            return p.getCameraImage(W, H, viewMatrix=view, projectionMatrix=proj, renderer=p.ER_TINY_RENDERER,
                                    shadow=0, lightDirection=direction, lightAmbientCoeff=ambient_coeff,
                                    lightDiffuseCoeff=diffuse_coeff, lightSpecularCoeff=0.0, **kw)[2:]

        rgba, zbuf, seg = shot(light.world(), ambient, diffuse)
        # The tiny renderer's highlight only scales the diffuse colour (no white sheen): a second shot of
        # white cables lit along the half vector between light and camera gives n.h at every pixel.
        for body in body_cable:
            p.changeVisualShape(body, -1, rgbaColor=[1, 1, 1, 1], **kw)
        to_camera = np.array(light.world()) + [0.0, 0.0, 1.0]
        half_rgba = shot((to_camera / np.linalg.norm(to_camera)).tolist(), 0.0, 1.0)[0]
    finally:
        p.disconnect(client)
    rgb = np.asarray(rgba, np.uint8).reshape(H, W, 4)[..., :3].astype(np.float32) / 255
    n_dot_h = np.asarray(half_rgba, np.uint8).reshape(H, W, 4)[..., 0].astype(np.float32) / 255
    seg = np.asarray(seg, np.int64).reshape(H, W)
    cable = np.full(H * W, -1)
    flat = seg.ravel()
    for body, k in body_cable.items():
        cable[flat == body] = k
    n, f = cam.near, cam.far
    depth = f * n / (f - (f - n) * np.asarray(zbuf, np.float64).reshape(H, W))
    height = np.clip(T[2, 3] - depth, 0.0, None)
    return rgb, cable.reshape(H, W), height.astype(np.float32), n_dot_h


def _shadow(height: np.ndarray, light: Light, softness: float) -> np.ndarray:
    """How much of the light each pixel's surface misses (0-1), from the height field (px units): a
    pixel is shadowed where, marching towards the light, the surface rises above the ray to it. Marched
    at half size, softened by ``softness`` px (the light is not a point) and scaled back."""
    import cv2

    H, W = height.shape
    h = cv2.resize(height, (max(1, W // 2), max(1, H // 2)), interpolation=cv2.INTER_AREA) / 2
    rise = np.tan(light.elevation)
    dx, dy = np.cos(light.azimuth), np.sin(light.azimuth)
    shade = np.zeros_like(h)
    rows, cols = h.shape
    for t in range(1, int(np.ceil(h.max() / rise)) + 2):
        ox, oy = int(round(t * dx)), int(round(t * dy))
        if abs(ox) >= cols or abs(oy) >= rows:
            break
        ahead = np.zeros_like(h)  # the surface t px towards the light
        ahead[max(0, -oy):rows - max(0, oy), max(0, -ox):cols - max(0, ox)] = \
            h[max(0, oy):rows + min(0, oy), max(0, ox):cols + min(0, ox)]
        np.maximum(shade, np.clip(ahead - h - t * rise, 0.0, 1.0), out=shade)
    shade = cv2.GaussianBlur(shade, (0, 0), max(softness / 2, 0.3))
    return cv2.resize(shade, (W, H), interpolation=cv2.INTER_LINEAR)


def _finish(rgb: np.ndarray, cable: np.ndarray, height: np.ndarray, n_dot_h: np.ndarray, light: Light,
            rng: np.random.Generator, config: PhotoConfig, m_per_px: float) -> np.ndarray:
    """The render as a photo of it: the cloth, shadows and highlights, uneven light, blur, noise (uint8)."""
    import cv2

    H, W = cable.shape
    on_cloth = cable < 0
    shade = 1 - rng.uniform(*config.shadow) * _shadow(height / m_per_px, light, rng.uniform(*config.shadow_softness))
    tint = np.asarray(config.cloth_tints[rng.integers(len(config.cloth_tints))], float)
    cloth = _with_lightness(tint, rng.uniform(*config.cloth_lightness)).astype(np.float32)
    amp = rng.uniform(*config.cloth_texture)
    grain = cv2.GaussianBlur(rng.standard_normal((H, W)).astype(np.float32), (0, 0), 0.7)
    coarse = rng.standard_normal((max(2, H // 24), max(2, W // 24))).astype(np.float32)
    blotch = cv2.resize(cv2.GaussianBlur(coarse, (0, 0), 1.0), (W, H), interpolation=cv2.INTER_CUBIC)
    texture = 1 + amp * (grain / (grain.std() + 1e-6) + 0.6 * blotch / (blotch.std() + 1e-6))
    sheen = rng.uniform(*config.sheen) * n_dot_h ** rng.uniform(*config.shininess)
    out = np.where(on_cloth[..., None], cloth * texture[..., None], rgb + sheen[..., None]) * shade[..., None]
    y, x = np.mgrid[0:H, 0:W].astype(np.float32)
    u, v = (x - W / 2) / (W / 2), (y - H / 2) / (H / 2)
    a = rng.uniform(0, 2 * np.pi)
    ramp = 1 - rng.uniform(*config.gradient) * (0.5 + (np.cos(a) * u + np.sin(a) * v) / (2 * np.sqrt(2)))
    vignette = 1 - rng.uniform(*config.vignette) * (u * u + v * v) / 2
    out = cv2.GaussianBlur((out * (ramp * vignette)[..., None]).astype(np.float32), (0, 0),
                           rng.uniform(*config.blur_sigma))
    out = out * 255 + rng.standard_normal(out.shape).astype(np.float32) * rng.uniform(*config.noise_sigma)
    return np.clip(out.round(), 0, 255).astype(np.uint8)


def _with_lightness(rgb: np.ndarray, lightness: float) -> np.ndarray:
    """The sRGB colour of the same chromaticity as ``rgb`` at CIE lightness L* ``lightness``."""
    lin = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    Y = lin @ [0.2126, 0.7152, 0.0722]
    f = (lightness + 16) / 116
    Y_target = f ** 3 if f > 6 / 29 else 3 * (6 / 29) ** 2 * (f - 4 / 29)
    lin = np.clip(lin * Y_target / max(Y, 1e-9), 0, 1)
    return np.where(lin <= 0.0031308, 12.92 * lin, 1.055 * lin ** (1 / 2.4) - 0.055)


def _jpeg(rgb: np.ndarray, quality: int) -> tuple[bytes, np.ndarray]:
    import cv2

    ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(rgb[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    return buf.tobytes(), np.ascontiguousarray(cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1])
