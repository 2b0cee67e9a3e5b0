"""Is the cable in the clip, as a camera above the board sees it: the robots' seat check by sight.

A push can leave the pushing hand at its push height, the cable in its jaws, while over the clip
itself the cable stayed on the lips (a stiff cable bridging from the hand) or went down beside the
clip: what the hands feel beside a clip cannot tell. From above, the clip's entrance shows it. In
the clip's frame (x across the slot, y along the cable, z up from the board) the surface seen
through the entrance (``slot_width`` wide, the clip's length long) lies

- over the lips' top where the cable rests on the lips (its axis ~4 mm over them, its top ~9 mm),
- under the lips where it is in the pocket (its top at the lips' underside, 1-4 mm under their top),
- on the base plate, ``slot_depth`` under the lips' top, where no cable is in the clip.

The median height of what is seen there decides, halfway between those levels: over the lips'
top by a quarter of the cable's diameter is on the lips, under it by more than the slot's depth
less half a diameter is empty. What lies higher than two diameters over the lips is a hand or an
arm in the line of sight and is left out; too few pixels left (the clip hidden, or outside the
view) is unseen, and decides nothing. Measured on the default clip and the 11 mm bin cable from the
board camera (tests/test_seat_view.py): 8 mm over the lips' top laid on them, 3.5 mm under it
pushed in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dlo.geometry import invert, pixel_points
from dlo.schema import Frame
from dlo.world import ClipSpec

IN_SLOT, ON_LIPS, EMPTY, UNSEEN = "in the slot", "on the lips", "empty", "unseen"


@dataclass(frozen=True)
class ClipView:
    state: str  # IN_SLOT, ON_LIPS, EMPTY or UNSEEN
    height: float | None  # the median height seen in the entrance, m over the lips' top
    pixels: int

    def describe(self) -> str:
        if self.height is None:
            return f"{self.state} ({self.pixels} px in the entrance)"
        return f"{self.state} ({1000 * self.height:+.1f} mm from the lips' top, {self.pixels} px)"


def view_clip(frame: Frame, clip: ClipSpec, diameter: float, *, margin: float = 0.001,
              min_pixels: int = 10) -> ClipView:
    """What ``frame`` (its pose levelled and shifted onto the fixtures where it can be: the mount's
    ``sighted``) sees in ``clip``'s entrance, narrowed by ``margin`` on each side so that the lips'
    edges stay out, for a cable of ``diameter``."""
    points = pixel_points(frame.depth, frame.intrinsics, np.asarray(frame.T_world_camera, float)).reshape(-1, 3)
    points = points[np.isfinite(points).all(axis=1)]
    T_clip_world = invert(np.asarray(clip.T_world_clip, float))
    local = points @ T_clip_world[:3, :3].T + T_clip_world[:3, 3]
    inside = (np.abs(local[:, 0]) <= clip.slot_width / 2 - margin) & (np.abs(local[:, 1]) <= clip.length / 2)
    z = local[inside, 2] - (clip.base_height + clip.slot_depth)
    z = z[z < 2 * diameter]  # higher than a cable on the lips: a hand or an arm in the line of sight
    if len(z) < min_pixels:
        return ClipView(UNSEEN, None, int(len(z)))
    height = float(np.median(z))
    if height > diameter / 4:
        state = ON_LIPS
    elif height < -(clip.slot_depth - diameter / 2):
        state = EMPTY
    else:
        state = IN_SLOT
    return ClipView(state, height, int(len(z)))
