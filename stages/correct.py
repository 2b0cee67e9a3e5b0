"""correct: the visual estimate S~ moved onto the grasp that touch and proprioception measure
(paper, Sec. III-B, Algorithm 2 and Eq. 2; the method in dlo/perception/correct.py, where the
mounting stage uses it too)."""

from __future__ import annotations

from dlo.perception.correct import CorrectConfig, correct

__all__ = ["CorrectConfig", "correct"]
