"""Overlays a person reads: labels legible on any background."""

import numpy as np

from dlo.viz import put_label


def test_a_label_and_its_outline_line_up():
    # OpenCV 5 draws thick text wider than thin text: a thick dark copy under the thin label ran
    # past its end, and every overlay's text read doubled ("o_gz -551 degg")
    img = np.full((40, 400, 3), 128, np.uint8)
    put_label(img, "o_gz -55.1 deg, 12 alternatives", (5, 25))
    bright = np.argwhere(img[..., 0] > 200)
    dark = np.argwhere(img[..., 0] < 50)
    assert len(bright) > 100 and len(dark) > 100
    # the outline hugs the text: it reaches at most 2 px beyond it on every side
    assert dark[:, 1].min() >= bright[:, 1].min() - 2 and dark[:, 1].max() <= bright[:, 1].max() + 2
    assert dark[:, 0].min() >= bright[:, 0].min() - 2 and dark[:, 0].max() <= bright[:, 0].max() + 2
