"""The in-hand grasp centre from a ViTac image and its no-contact reference (paper, Sec. III-B).

From the images alone, so the same code serves simulated and real GelSight Mini frames:

1. difference image: the per-pixel colour distance |I - I_ref| (summed over the channels), blurred
   by a small Gaussian against pixel noise;
2. noise level: the median of the blurred difference over the image is the level of the noise
   (most of the gel is out of contact); a contact is where the difference exceeds
   ``threshold_sigmas`` times that level and a ``relative`` share of the strongest response;
3. contact blob: the shading of an imprint is strongest on its slopes and vanishes on its crest,
   so a cable's imprint is two parallel bands: the largest band and the bands within
   ``join`` of it are taken together and their convex hull is the contact region; a region below
   ``min_area`` of the image is no contact;
4. centre and axis: the region's centroid and its principal axis (second moments), converted
   from pixels to metres in the gel frame with the sensing area's size.

The grasp centre in the TCP frame: the gel frame's point (x, y, 0) carried by ``T_tcp_gel``,
then moved to the middle between the jaws (x = 0 in the TCP frame): with parallel jaws closed on
a cable the axis lies midway, and the other finger's contact is the mirror image (DESIGN.md: the
correction uses the midpoint of the two finger contact points).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dlo.config import field
from dlo.errors import InputError


@dataclass
class TactileConfig:
    blur_sigma: float = field(1.5, "Gaussian blur of the difference image, px")
    threshold_sigmas: float = field(5.0, "a contact pixel differs by this many times the noise level")
    relative: float = field(0.15, "... and by this share of the strongest difference")
    join: float = field(0.25, "bands whose centroids lie within this share of the image diagonal join the contact")
    min_area: float = field(0.01, "smallest contact region, share of the image")


@dataclass
class Contact:
    centre: np.ndarray  # gel frame x, y, m
    axis: np.ndarray  # unit 2D direction of the imprint (the in-hand cable axis), gel frame
    area: float  # share of the image
    region: np.ndarray  # H x W bool
    contrast: float  # strongest difference over the noise level


def gel_pitch(sensing_area, width: int, height: int) -> np.ndarray:
    """Metres per pixel of a tactile image, along its columns and rows."""
    return np.array([sensing_area[0] / width, sensing_area[1] / height])


def gel_xy(px: np.ndarray, sensing_area, width: int, height: int) -> np.ndarray:
    """Pixel coordinates (... x 2, x y) -> gel-frame x y, m (origin at the image centre). The one
    convention the simulated sensor, this estimator and the overlays share."""
    return (np.asarray(px, float) - [(width - 1) / 2, (height - 1) / 2]) * gel_pitch(sensing_area, width, height)


def gel_px(xy: np.ndarray, sensing_area, width: int, height: int) -> np.ndarray:
    """Gel-frame x y, m -> pixel coordinates (the inverse of ``gel_xy``)."""
    return np.asarray(xy, float) / gel_pitch(sensing_area, width, height) + [(width - 1) / 2, (height - 1) / 2]


def find_contact(image: np.ndarray, reference: np.ndarray, sensing_area: tuple[float, float],
                 config: TactileConfig) -> Contact:
    import cv2

    for name, img in (("tactile image", image), ("reference image", reference)):
        if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
            raise InputError(f"{name} must be H x W x 3 uint8, got {img.shape} {img.dtype}")
    if image.shape != reference.shape:
        raise InputError(f"tactile image {image.shape[1]}x{image.shape[0]} and its reference "
                         f"{reference.shape[1]}x{reference.shape[0]} differ in size")
    H, W = image.shape[:2]
    diff = np.abs(image.astype(np.float32) - reference.astype(np.float32)).sum(-1)
    blur = cv2.GaussianBlur(diff, (0, 0), config.blur_sigma)
    level = max(float(np.median(blur)), 1e-3)
    peak = float(blur.max())
    threshold = max(config.threshold_sigmas * level, config.relative * peak)
    on = (blur > threshold).astype(np.uint8)
    n, labels, stats, centroids = cv2.connectedComponentsWithStats(on, connectivity=8)
    if n <= 1 or peak < config.threshold_sigmas * level:
        raise InputError(f"the tactile image shows no contact (strongest difference {peak / level:.1f}x the noise)")
    areas = stats[1:, cv2.CC_STAT_AREA]
    biggest = 1 + int(np.argmax(areas))
    reach = config.join * np.hypot(W, H)
    near = [k for k in range(1, n) if areas[k - 1] >= 0.1 * areas[biggest - 1]
            and np.hypot(*(centroids[k] - centroids[biggest])) <= reach]
    pts = np.column_stack(np.nonzero(np.isin(labels, near)))[:, ::-1].astype(np.int32)  # x y
    hull = cv2.convexHull(pts)
    region = np.zeros((H, W), np.uint8)
    cv2.fillConvexPoly(region, hull, 1)
    region = region.astype(bool)
    area = float(region.mean())
    if area < config.min_area:
        raise InputError(f"the tactile image shows no contact (the largest imprint covers {100 * area:.2f} % "
                         f"of the gel, less than {100 * config.min_area:.1f} %)")
    ys, xs = np.nonzero(region)
    gx, gy = gel_xy(np.column_stack([xs, ys]), sensing_area, W, H).T
    centre = np.array([gx.mean(), gy.mean()])
    cov = np.cov(np.stack([gx - centre[0], gy - centre[1]]))
    evals, evecs = np.linalg.eigh(cov)
    axis = evecs[:, -1]
    if axis[0] < 0:  # a direction, not an arrow: point it along +x
        axis = -axis
    return Contact(centre, axis, area, region, peak / level)


def grasp_centre_in_tcp(contact: Contact, T_tcp_gel: np.ndarray) -> np.ndarray:
    """``tcp_p_g``: the grasped cable's axis point in the TCP frame, midway between the jaws."""
    p = np.asarray(T_tcp_gel, float) @ np.array([contact.centre[0], contact.centre[1], 0.0, 1.0])
    p = p[:3].copy()
    p[0] = 0.0
    return p


def axis_in_tcp(contact: Contact, T_tcp_gel: np.ndarray) -> np.ndarray:
    """The in-hand cable axis (unit vector) in the TCP frame."""
    return np.asarray(T_tcp_gel, float)[:3, :2] @ contact.axis
