"""The robots' seat check by sight (dlo/perception/clipview.py): from the board camera, a cable
resting on a clip's lips, one pushed into its pocket and a clip with no cable are told apart."""

import dataclasses

import numpy as np

from dlo.perception.clipview import EMPTY, IN_SLOT, ON_LIPS, UNSEEN, view_clip
from dlo.schema import CableSpec
from dlo.sim.cell import SimCell
from tests.test_clips import ABOVE_11, cell_world, laid_over_one_clip, push


def test_a_cable_on_the_lips_and_one_pushed_in_look_different_from_above():
    spec = CableSpec()
    with laid_over_one_clip(spec) as (cell, clip):
        on = view_clip(cell.frame("board", seed=3), clip, spec.diameter)
        push(cell, clip, ABOVE_11, spec.radius)
        cell.step(240)
        seated = view_clip(cell.frame("board", seed=4), clip, spec.diameter)
    assert on.state == ON_LIPS, on.describe()
    assert seated.state == IN_SLOT, seated.describe()
    assert on.height - seated.height > spec.diameter / 2  # ~11 mm apart, not a hair


def test_a_clip_with_no_cable_is_empty_and_a_hidden_one_unseen():
    with SimCell(cell_world([], only=1)) as cell:
        clip = cell.world.clips[0]
        frame = cell.frame("board", seed=5)
        empty = view_clip(frame, clip, CableSpec().diameter)
        hidden = dataclasses.replace(frame, depth=np.full_like(frame.depth, np.nan))  # a hand over it
        unseen = view_clip(hidden, clip, CableSpec().diameter)
    assert empty.state == EMPTY, empty.describe()
    assert unseen.state == UNSEEN and unseen.height is None
