"""The embedded segmenter on synthetic depth: cables of one colour that cross, and that touch side
by side — the cases its design is for (dlo/perception/embedded.py)."""

import numpy as np
import pytest

from dlo.geometry import Intrinsics
from dlo.perception import embedded as E

F = 500.0  # px
FLOOR = 1.0  # m
D = 0.011
R = D / 2
ORANGE = (230, 110, 20)
BLUE = (40, 70, 140)


def render(cables, size=(240, 320)):
    """Depth and labels of straight horizontal cylinders seen from above.

    cables: (point (x, y) px on the axis, direction angle rad, axis height above the floor m)."""
    H, W = size
    v, u = np.mgrid[0:H, 0:W].astype(float)
    depth = np.full((H, W), FLOOR)
    labels = np.full((H, W), -1)
    for k, ((x0, y0), angle, height) in enumerate(cables):
        z_axis = FLOOR - height
        n = np.array([-np.sin(angle), np.cos(angle)])
        s = ((u - x0) * n[0] + (v - y0) * n[1]) * z_axis / F  # lateral distance from the axis, m
        on = np.abs(s) < R
        d = np.where(on, z_axis - np.sqrt(np.clip(R * R - s * s, 0, None)), np.inf)
        nearer = d < depth
        depth[nearer] = d[nearer]
        labels[nearer] = k
    rgb = np.zeros((H, W, 3), np.uint8)
    rgb[:] = BLUE
    rgb[labels >= 0] = ORANGE
    return rgb, depth.astype(np.float32), labels


def segment_at(rgb, depth, prompt):
    cfg = E.EmbeddedConfig(cable_diameter=D, connector_length=0.0)
    img = E.prepare(rgb, depth, Intrinsics.centred(depth.shape[1], depth.shape[0], F), np.isfinite(depth), cfg)
    mask, score, walk = E.segment_prompt(img, prompt, cfg)
    return mask, walk


def test_a_cable_is_followed_under_the_one_that_crosses_it():
    # cable 0 on the floor along x; cable 1 lies across it at 60 deg, one diameter higher
    rgb, depth, labels = render([((160, 120), 0.0, R), ((160, 120), np.radians(60), R + D)])
    mask, walk = segment_at(rgb, depth, (40, 120))
    truth = labels == 0
    assert (mask & truth).sum() / mask.sum() >= 0.95  # purity
    assert (mask & truth).sum() / (mask | truth).sum() >= 0.85  # both sides of the crossing
    assert (~walk.visible).any(), "the hidden stretch under the crossing cable was walked"



def test_a_wrong_direction_at_the_prompt_still_walks_both_ways(monkeypatch):
    # A bug: the direction at the prompt, from the pixels around it, was 60 deg off beside a
    # crossing in a bin (other cables' pixels at its height); one side's walk turned off the cable
    # at once and the mask covered 45 % of it. The longer side's heading now re-walks the other.
    rgb, depth, labels = render([((160, 120), 0.0, R), ((160, 120), np.radians(60), R + D)])
    # Here: 45 deg off, 20 px before the crossing (before the fix: IoU 0.46, one side walked).
    off = np.array([np.cos(np.radians(45)), np.sin(np.radians(45))])
    monkeypatch.setattr(E._Walker, "initial_direction", lambda self, p, z: off)
    mask, walk = segment_at(rgb, depth, (140, 120))
    truth = labels == 0
    assert (mask & truth).sum() / mask.sum() >= 0.95
    assert (mask & truth).sum() / (mask | truth).sum() >= 0.9
    xs = walk.points[:, 0]
    assert xs.min() < 20 and xs.max() > 300, "both ends of the cable reached"

def test_the_crossing_cable_is_not_taken_over_by_the_one_below():
    rgb, depth, labels = render([((160, 120), 0.0, R), ((160, 120), np.radians(60), R + D)])
    mask, _ = segment_at(rgb, depth, (160 + 70 * np.cos(np.radians(60)), 120 + 70 * np.sin(np.radians(60))))
    truth = labels == 1
    assert (mask & truth).sum() / mask.sum() >= 0.95
    # the mask stops edge_margin (0.4 px) inside both edges: 7 % of this 11 px cable's width
    assert (mask & truth).sum() / (mask | truth).sum() >= 0.8


@pytest.mark.parametrize("which", [0, 1])
def test_two_cables_touching_side_by_side_stay_apart(which):
    gap = 2 * R * F / (FLOOR - R)  # axes one diameter apart, in pixels: they touch
    rgb, depth, labels = render([((160, 120), 0.05, R), ((160, 120 + gap), 0.05, R)])
    mask, _ = segment_at(rgb, depth, (60, 120 + which * gap + np.tan(0.05) * -100))
    truth = labels == which
    assert (mask & truth).sum() / mask.sum() >= 0.95
    assert (mask & truth).sum() / (mask | truth).sum() >= 0.8


@pytest.mark.parametrize("same_colour", [False, True])
def test_rgb_only_walks_straight_through_a_crossing(same_colour):
    import cv2

    from dlo.perception.prompts import foreground_auto

    red, blue = (200, 40, 30), (30, 60, 200)
    img = np.full((240, 320, 3), 235, np.uint8)
    cv2.line(img, (10, 120), (310, 120), red, 8)
    diagonal = np.zeros((240, 320), np.uint8)
    cv2.line(diagonal, (60, 10), (260, 230), 1, 8)
    img[diagonal > 0] = red if same_colour else blue
    horizontal = np.all(img == red, axis=2) & (diagonal == 0)
    cfg = E.EmbeddedConfig()
    prepared = E.prepare(img, None, Intrinsics.centred(img.shape[1], img.shape[0], 277.0), foreground_auto(img), cfg)
    for prompt, truth in (((40, 120), horizontal), ((80, 32), diagonal > 0)):
        mask, _, _ = E.segment_prompt(prepared, prompt, cfg)
        assert (mask & truth).sum() / mask.sum() >= 0.95
        assert (mask & truth).sum() / (mask | truth).sum() >= 0.7  # both arms of the cross


def _finite_cable(box_over_right_end: bool):
    """One cable on the floor, 200 px long with free ends; optionally a box across its right end,
    nearer and wider than max_gap, under which it goes on out of the image."""
    rgb, depth, _ = render([((160, 120), 0.0, R)])
    u = np.arange(depth.shape[1])
    off = (u < 60) | (u > 260)
    depth[:, off] = FLOOR
    rgb[:, off] = BLUE
    if box_over_right_end:
        depth[90:150, 200:] = FLOOR - 3 * D
    return rgb, depth


def _score(rgb, depth, **cfg):
    cfg = E.EmbeddedConfig(cable_diameter=D, **cfg)
    img = E.prepare(rgb, depth, Intrinsics.centred(depth.shape[1], depth.shape[0], F), np.isfinite(depth), cfg)
    return E.walk(img, (120, 120), cfg).score


def test_a_whole_cable_outscores_a_piece_of_it_without_its_length():
    whole, piece = (_score(*_finite_cable(box), connector_length=0.0) for box in (False, True))
    assert whole >= 0.8  # both ends free: the cable ends there
    assert piece < 0.45  # hidden under the box at one end: a piece, whatever its length
    # a length, where given, refines the score and lowers it by at most a quarter
    longer = _score(*_finite_cable(False), connector_length=0.0, cable_length=5.0)
    assert 0.75 * whole <= longer < whole


def test_where_cables_carry_connectors_a_free_end_without_one_is_open_unless_colour_cannot_show_it():
    rgb, depth = _finite_cable(False)
    assert _score(rgb, depth, connector_length=0.032) < 0.2  # it dives into the pile or bends away there
    grey = np.full_like(rgb, 128)  # a depth image imported without colour: falling away is all an end shows
    assert _score(grey, depth, connector_length=0.032) >= 0.8
