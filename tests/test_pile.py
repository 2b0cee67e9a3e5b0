"""Pile statistics from centrelines: crossings, cables under cables, stacks, connectors against
another cable, on hand-made piles whose answer is known, and on the fixture bins."""

import numpy as np

from dlo import artifacts
from dlo.model.pile import pile_of, pile_statistics
from dlo.schema import World
from tests.conftest import SCENES

D = 0.011


def line(p0, p1, n=20):
    return np.linspace(p0, p1, n)


def test_two_cables_crossing_once():
    floor = line([-0.2, 0, D / 2], [0.2, 0, D / 2])
    over = line([0, -0.2, 1.5 * D], [0, 0.2, 1.5 * D])
    s = pile_statistics([floor, over], D)
    assert s.crossings == 1 and s.under == [1, 0] and s.max_stack == 2
    assert 0 < s.stacked_share < 0.1  # only where they cross
    assert abs(s.height - D) < 1e-9


def test_side_by_side_is_no_crossing_and_a_weave_puts_each_under_the_other():
    a = line([-0.2, 0, D / 2], [0.2, 0, D / 2])
    beside = line([-0.2, 1.1 * D, D / 2], [0.2, 1.1 * D, D / 2])
    assert pile_statistics([a, beside], D).crossings == 0
    # b crosses a three times, over, under, over: each lies under the other somewhere
    xs = np.linspace(-0.2, 0.2, 200)
    b = np.stack([xs, 0.05 * np.sin(xs / 0.2 * 2.5 * np.pi), D / 2 + D * np.cos(xs / 0.2 * 2.5 * np.pi)], axis=1)
    s = pile_statistics([a, b], D)
    assert s.crossings >= 3 and s.under == [1, 1]


def test_three_stacked_and_a_connector_against_another_cable():
    bottom = line([-0.2, 0, D / 2], [0.2, 0, D / 2])
    middle = line([-0.2, 0.001, 1.5 * D], [0.2, 0.001, 1.5 * D])
    top = line([0, -0.2, 2.5 * D], [0, 0.2, 2.5 * D])
    s = pile_statistics([bottom, middle, top], D)
    # the top crosses both; lying along each other, the lower two do not cross
    assert s.max_stack == 3 and s.crossings == 2 and s.under == [1, 1, 0]
    # a cable ending next to another: its connector (3.2 cm long) lies against it
    end_near = line([0.3, 0.25, D / 2], [0.025, 0.0, D / 2])
    s = pile_statistics([bottom, end_near], D, connector_size=(0.032, 0.024, 0.020))
    assert s.connectors_against == 1


def test_the_fixture_bins_are_piles():
    small = pile_of(artifacts.load(World, SCENES / "small" / "world.json"))
    paper = pile_of(artifacts.load(World, SCENES / "paper" / "world.json"))
    assert small.cables == 6 and paper.cables == 31
    # more cables, more crossings and deeper stacks; most of a 31-cable bin lies on or under another
    assert paper.crossings > 5 * small.crossings and paper.max_stack > small.max_stack
    assert paper.stacked_share > 0.5 and "crossings" in paper.line()
