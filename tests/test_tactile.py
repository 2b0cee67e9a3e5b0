"""The ViTac grasp centre: on rendered images against the true contact centre, on a photo-like
gel image made without the simulator, and bad images refused."""

import cv2
import numpy as np
import pytest

from dlo.errors import InputError
from dlo.geometry import is_rigid
from dlo.perception.tactile import TactileConfig, find_contact, grasp_centre_in_tcp
from dlo.model import gel
from dlo.sim import tactile
from dlo.world import TactileSpec

SPEC = TactileSpec()
R = 0.0055  # cable radius, m


def cable_axis(centre_xy, angle, depth=R - 0.0002):
    """A straight cable axis in the gel frame: through (x, y) at ``angle`` to the gel's x, its axis
    ``depth`` from the gel's plane (pressing it), returned in the world with the gel at the origin."""
    d = np.array([np.cos(angle), np.sin(angle), 0.0])
    c = np.array([*centre_xy, -depth])
    return c + np.linspace(-0.05, 0.05, 101)[:, None] * d


@pytest.mark.parametrize("centre, angle", [((0.0, 0.0), 0.0), ((0.001, 0.004), 0.3), ((-0.002, -0.006), -0.5),
                                           ((0.0, 0.008), 0.1), ((0.003, -0.003), 1.2)])
def test_centre_on_rendered_images_within_1_mm(centre, angle):
    noise = gel.TactileNoise()
    rng = np.random.default_rng(1)
    height = tactile.imprint(SPEC, np.eye(4), cable_axis(centre, angle), R, noise)
    assert height.any()
    truth = tactile.contact_centre(SPEC, height)
    ref = tactile.render(SPEC, noise, None, rng)
    img = tactile.render(SPEC, noise, height, rng)
    c = find_contact(img, ref, SPEC.sensing_area, TactileConfig())
    assert np.linalg.norm(c.centre - truth) < 0.001
    # the in-hand axis follows the cable's direction (an undirected line)
    assert abs(abs(c.axis @ [np.cos(angle), np.sin(angle)]) - 1) < 0.02


def photo_like_pair(centre_px, angle, seed=0, size=(240, 320)):
    """A gel photo and its reference, made without dlo.sim.tactile: uneven white-ish illumination
    with a colour cast, a grid of dark markers, an imprint as a Gaussian ridge lit from one side
    (specular highlight), markers inside it smeared, lens blur, sensor noise, JPEG artefacts."""
    W, H = size
    rng = np.random.default_rng(seed)
    v, u = np.mgrid[0:H, 0:W].astype(float)
    base = np.stack([170 + 25 * (u / W) - 15 * (v / H), 160 + 10 * np.sin(v / H * 3), 140 + 30 * (v / H)], -1)
    base *= 1 - 0.25 * (((u - W / 2) / W) ** 2 + ((v - H / 2) / H) ** 2)[..., None]
    dots = np.zeros((H, W))
    for y in range(12, H, 24):
        for x in range(12, W, 24):
            cv2.circle(dots, (x, y), 3, 1.0, -1)
    ref = base * (1 - 0.7 * dots[..., None])
    d = np.array([np.cos(angle), np.sin(angle)])
    across = -(u - centre_px[0]) * d[1] + (v - centre_px[1]) * d[0]
    ridge = np.exp(-0.5 * (across / 9.0) ** 2)
    slope = -across / 81.0 * ridge
    lit = base + np.stack([60 * slope, 25 * slope, -40 * slope], -1) + 35 * (ridge ** 8)[..., None]
    smeared = cv2.GaussianBlur(dots, (0, 0), 2.0)
    img = lit * (1 - 0.7 * (dots * (1 - ridge) + smeared * ridge)[..., None])

    def finish(x):
        x = cv2.GaussianBlur(x, (0, 0), 0.8) + rng.normal(0, 2.5, x.shape)
        x = np.clip(x, 0, 255).astype(np.uint8)
        ok, buf = cv2.imencode(".jpg", x, [cv2.IMWRITE_JPEG_QUALITY, 85])
        return cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)

    return finish(img), finish(ref)


@pytest.mark.parametrize("centre_px, angle", [((120, 160), 0.2), ((100, 220), -0.4), ((140, 90), 1.4)])
def test_centre_on_a_photo_like_gel_image(centre_px, angle):
    img, ref = photo_like_pair(centre_px, angle)
    c = find_contact(img, ref, SPEC.sensing_area, TactileConfig())
    W, H = SPEC.resolution
    px = np.array([SPEC.sensing_area[0] / W, SPEC.sensing_area[1] / H])
    # the ridge's centre line through the image: the centroid lies on it (within 1 mm across it)
    d = np.array([np.cos(angle), np.sin(angle)])
    offset = c.centre / px + [(W - 1) / 2, (H - 1) / 2] - centre_px
    across_mm = abs(-offset[0] * d[1] + offset[1] * d[0]) * px.mean() * 1000
    assert across_mm < 1.0
    assert abs(abs(c.axis @ d) - 1) < 0.03


def test_no_contact_is_refused():
    noise = gel.TactileNoise()
    rng = np.random.default_rng(2)
    ref = tactile.render(SPEC, noise, None, rng)
    img = tactile.render(SPEC, noise, None, rng)
    with pytest.raises(InputError, match="no contact"):
        find_contact(img, ref, SPEC.sensing_area, TactileConfig())


def test_images_of_different_size_or_type_are_refused():
    ref = np.zeros((320, 240, 3), np.uint8)
    with pytest.raises(InputError, match="differ in size"):
        find_contact(np.zeros((300, 240, 3), np.uint8), ref, SPEC.sensing_area, TactileConfig())
    with pytest.raises(InputError, match="uint8"):
        find_contact(np.zeros((320, 240), np.uint8), ref, SPEC.sensing_area, TactileConfig())


def test_grasp_centre_lies_midway_between_the_jaws():
    """tcp_p_g: the contact centre on the gel, carried into the TCP frame, moved to x = 0."""
    from dlo.perception.tactile import Contact

    contact = Contact(np.array([0.002, -0.003]), np.array([1.0, 0.0]), 0.1, np.zeros((2, 2), bool), 10.0)
    T_tcp_gel = gel.gel_pose(SPEC, 0.008)
    p = grasp_centre_in_tcp(contact, T_tcp_gel)
    # gel x is the TCP's y (across the finger), gel y the TCP's z (down the finger)
    assert np.allclose(p, [0.0, 0.002, -0.003])
    # the gel is the left finger's inner face at half the opening, facing the cable
    assert np.allclose(T_tcp_gel[:3, 3], [0.004, 0.0, 0.0])
    assert np.allclose(T_tcp_gel[:3, 2], [1.0, 0.0, 0.0]) and is_rigid(T_tcp_gel)
