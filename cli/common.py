"""What every command does around its stage: configs, provenance, saving, one-line errors."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import typer

from dlo.config import load_config
from dlo.errors import InputError

ConfigOpt = typer.Option(None, "--config", help="TOML file with the stage's config (see `dlo config show`).")
SetOpt = typer.Option([], "--set", help="Override one config key: --set key=value (dotted for tables).")
CellOpt = typer.Option(None, "--cell", help="Run on the real cell: its config (TOML, see "
                       "fixtures/cells/real-example.toml) and a real world (dlo cell world). Default: the simulator.")
WorkspaceOpt = typer.Option(None, "--workspace", help="The frame's workspace, the bin's floor in the image: "
                            "'x,y x,y x,y ...' in pixels.")
WorkspaceWorldOpt = typer.Option(None, "--world", help="Or: a world whose bin is projected through the frame's "
                                 "pose (T_world_camera) as its workspace, with the floor's height.")
NoWorkspaceOpt = typer.Option(False, "--no-workspace", help="Run on the whole image of a frame that has no "
                              "workspace (without it such a frame is refused).")
ExecuteOpt = typer.Option(False, "--execute", help="With --cell: really send the motions. Without it each motion is "
                          "checked and printed, nothing is sent, and the stage stops (exit 3, nothing written) at the "
                          "first reading of the world that depends on one.")


def apply_workspace(frame, workspace: str | None, world: Path | None, run):
    """The frame with the workspace given on the command line (--workspace or --world), if any;
    the world is recorded as an input of ``run``."""
    if workspace is None and world is None:
        return frame
    from dlo.schema import World
    from dlo.stages.frame_import import parse_polygon, with_workspace

    return with_workspace(frame, parse_polygon(workspace) if workspace is not None else None,
                          run.load("world", World, world) if world is not None else None, world)


def require_workspace(frame, path: Path, whole_image: bool) -> None:
    """Refuse a frame that does not know where the bin is, unless the whole image is meant."""
    if not frame.workspace and not whole_image:
        from dlo.stages.frame_import import NO_WORKSPACE

        raise InputError(f"{path} {NO_WORKSPACE}")


def OutOpt(default, *names: str, help: str, kind: str = "artifact"):
    """An output option: the path is checked when the command line is read, before any work (see
    dlo.outputs). ``kind``: "artifact" (OUT.json + OUT.npz), "file" or "folder"."""

    def check(value):
        if value is None:
            return None
        from dlo import outputs

        return outputs.declare(value, kind)

    return typer.Option(default, *names, help=help, callback=check)


def NumOpt(default, *names: str, help: str, **bounds: float):
    """A number option: finite, and within ``bounds`` (ge/gt/le/lt), checked when the command line
    is read."""

    def check(value):
        from dlo.config import check_number

        return check_number(value, names[0], **bounds)

    return typer.Option(default, *names, help=help, callback=check)


def config_for(cls, path: Path | None, overrides: list[str], **explicit: Any):
    """Defaults <- --config file <- --set overrides <- explicit command-line options."""
    sets = list(overrides) + [f"{k}={_toml_literal(v)}" for k, v in explicit.items() if v is not None]
    return load_config(cls, path, sets)


def _toml_literal(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v + '"'
    return repr(v)


def say(message: str) -> None:
    """Progress and summaries go to stderr, so stdout stays clean for pipelines."""
    print(message, file=sys.stderr, flush=True)


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


class ProgressBar:
    """``bar(done, total, text)``: one line on stderr, redrawn in place on a terminal and a line per
    update in a log, with the time since the work began and, once something is done, an estimate
    of the time left (the mean pace so far). A new total, or a count that goes back, starts anew."""

    def __init__(self, stream=None, clock=time.perf_counter):
        self.stream, self.clock = stream, clock
        self.t0 = self.total = None
        self.first = self.last = 0

    def line(self, done: int, total: int, text: str) -> str:
        now = self.clock()
        if self.t0 is None or total != self.total or done < self.last:
            self.t0, self.total, self.first = now, total, done
        self.last = done
        elapsed = now - self.t0
        width = 24
        filled = int(round(width * done / total)) if total else width
        timing = _clock(elapsed)
        if self.first < done < total:
            timing += f", about {_clock(elapsed / (done - self.first) * (total - done))} left"
        return f"[{'#' * filled}{'.' * (width - filled)}] {done}/{total} {text} ({timing})"

    def __call__(self, done: int, total: int, text: str) -> None:
        stream = self.stream or sys.stderr
        line = self.line(done, total, text)
        if stream.isatty():
            print("\r" + line[:120].ljust(120), end="" if done < total else "\n", file=stream, flush=True)
        else:
            print(line, file=stream, flush=True)


