"""The envelope every stage command shares, written once: the clock, the inputs loaded and
recorded by content hash, the checks that inputs belong together, the same provenance on every
artifact the run writes (only the wall time grows), the overlay when asked for, and the report
line that names what was written.

    run = StageRun("select-grasp", cfg, report=say)
    seg = run.load("seg", Segmentation, seg_path)
    frame = run.load("frame", Frame, frame_path)
    run.same(seg.frame_hash, "frame", f"{seg_path} was made from another frame than {frame_path}")
    grasp = select_grasp(seg, frame, cfg)
    path = run.save(grasp, out)
    run.overlay(overlay_path, lambda p: save_png(p, ...))
    run.report(f"select-grasp: mask {grasp.chosen.mask}")   # "... -> OUT.json, overlay PNG"

Everything a command writes goes through the output transaction of dlo.outputs (the command's
caller opens it), so a run that fails after its first save leaves nothing behind."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from dlo import artifacts
from dlo.errors import InputError


class StageRun:
    """One run of a stage. ``stage``: its name in the provenance; ``config``: its config, or the
    settings of a command without one as a dict (the provenance's seed is the config's ``seed``
    where it has one); ``report``: where the report line goes (the commands' stderr)."""

    def __init__(self, stage: str, config: Any, report: Callable[[str], None]):
        self.stage, self.config, self._say = stage, config, report
        self.t0 = time.perf_counter()
        self.inputs: dict[str, Path] = {}
        self.recorded: dict[str, str] = {}
        self._hashes: dict[str, str] = {}
        self._first: Path | None = None
        self._overlay: Path | None = None

    # -- inputs -------------------------------------------------------------------------------

    def load(self, name: str, cls: type, path: Path, provenance: bool = False):
        """The artifact at ``path``, recorded as input ``name``; with ``provenance`` the
        (artifact, provenance) pair that artifacts.load_with_provenance gives."""
        if provenance:
            saved = artifacts.load_with_provenance(cls, path)
        else:
            saved = artifacts.load(cls, path)
        self.inputs[name] = Path(path)
        return saved

    def hash(self, name: str) -> str:
        """The content hash of input ``name`` (computed once)."""
        if name not in self._hashes:
            self._hashes[name] = artifacts.content_hash(self.inputs[name])
        return self._hashes[name]

    def record(self, name: str, digest: str | None) -> None:
        """A hash recorded in the provenance as it is (None: nothing): an input that is not an
        artifact (an image file, a bag), or what the inputs came from (the world a frame was
        captured in)."""
        if digest:
            self.recorded[name] = digest

    def same(self, recorded: str | None, name: str, message: str) -> None:
        """Refuse (bad input) when an artifact says it was made from another ``name`` than the
        one given: ``recorded`` is the hash it recorded (None: it recorded none)."""
        if recorded is not None and recorded != self.hash(name):
            raise InputError(message)

    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    # -- outputs ------------------------------------------------------------------------------

    def provenance(self) -> artifacts.Provenance:
        """What every artifact of this run records (the wall time is taken at each call; the
        inputs' hashes once, by ``hash``)."""
        hashes = {name: self.hash(name) for name in self.inputs} | self.recorded
        return artifacts.provenance(self.stage, self.config, seed=getattr(self.config, "seed", None), t0=self.t0,
                                    hashes=hashes)

    def save(self, artifact, path: Path) -> Path:
        """Save ``artifact`` at ``path`` with this run's provenance; the first artifact saved is
        the one the report line names."""
        saved = artifacts.save(artifact, path, self.provenance())
        if self._first is None:
            self._first = saved
        return saved

    def overlay(self, path: Path | None, draw: Callable[[Path], None]) -> None:
        """Draw the overlay into ``path`` when one was asked for."""
        if path is not None:
            draw(path)
            self._overlay = path

    def report(self, line: str, written: Path | str | None = None, overlay_word: str = "overlay",
               then: str = "") -> None:
        """The run's report line, followed by what it wrote (``written``, else the first
        artifact saved), the overlay, and ``then``."""
        target = written if written is not None else self._first
        self._say(line + (f" -> {target}" if target is not None else "")
                  + (f", {overlay_word} {self._overlay}" if self._overlay is not None else "") + then)
