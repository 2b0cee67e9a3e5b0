"""Snap-fit clips in the simulated cell: one static pybullet body each, built from the boxes of
dlo/model/clips.py (where the seat check lives too).

In pybullet a clip is one static body. Its plastic gives: the clip's contacts are compliant
(``lip_stiffness``), so a cable pressed onto the lips' rounded edges (Bullet rounds every box by
its 1 mm collision margin) squeezes through the entrance once pushed hard enough, and the lips
above it hold it in the pocket. A first model had sprung jaws on prismatic joints (the clip as a
multibody with moving links); with those in the cell every held cable settled differently — the
solver couples all multibody constraints — and the handover experiment fell from 32 to 20 of 32
successes, so the clip's give is in its contact instead. Measured by tests/test_clips.py (one clip
alone, two pads either side pushing the cable's axis 9 mm under the lips): the 9.5 mm cable seats
under 8 N and not under 6 N, the 11 mm bin cable under 20 N, not 16 N. The lips give a seated cable
back about as easily as they took it (the contact is symmetric): at half that stiffness (3 N to
seat the 9.5 mm cable) a seated cable sprang back out as the mounting hand beside the clip opened
(an assembly experiment: 3 of 20 runs lost a clip that way).
"""

from __future__ import annotations

import numpy as np

from dlo.geometry import matrix_to_quat
from dlo.model.clips import clip_boxes
from dlo.world import ClipSpec

CLIP_COLOUR = (0.15, 0.15, 0.15, 1.0)


def build(p, clip: ClipSpec, **kw) -> int:
    """Create the clip as a static pybullet body; ``kw``: the physics client. Returns its id."""
    T = np.asarray(clip.T_world_clip, float)
    boxes = clip_boxes(clip)
    half = [list(b.half_extents) for b in boxes]
    at = [b.T_clip_box[:3, 3].tolist() for b in boxes]
    col = p.createCollisionShapeArray([p.GEOM_BOX] * len(boxes), halfExtents=half, collisionFramePositions=at, **kw)
    vis = p.createVisualShapeArray([p.GEOM_BOX] * len(boxes), halfExtents=half, visualFramePositions=at,
                                   rgbaColors=[CLIP_COLOUR] * len(boxes), **kw)
    body = p.createMultiBody(0, col, vis, T[:3, 3].tolist(), matrix_to_quat(T[:3, :3]).tolist(), **kw)
    p.changeDynamics(body, -1, lateralFriction=clip.friction, contactStiffness=clip.lip_stiffness,
                     contactDamping=clip.lip_damping, **kw)
    return body
