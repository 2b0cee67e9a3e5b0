"""reconstruct: the held cable's shape S~ from the inclined RGB-D camera (paper, Sec. III-B,
Algorithm 2 up to the correction; the method in dlo/perception/held.py, where the mounting stage
uses it too)."""

from __future__ import annotations

from dlo.perception.held import Reconstruction, reconstruct

__all__ = ["Reconstruction", "reconstruct"]
