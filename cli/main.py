"""Entry point of the `dlo` command. Heavy imports happen inside the commands."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import typer

from cli.common import ConfigOpt, SetOpt, config_for, provenance, say
from dlo.errors import DloError, InputError

app = typer.Typer(
    help="dlo: robotic assembly of cables — each stage a command over JSON/NPZ artifacts.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
sim_app = typer.Typer(help="The simulated cell.", no_args_is_help=True)
artifact_app = typer.Typer(help="Inspect artifacts.", no_args_is_help=True)
config_app = typer.Typer(help="Stage configs.", no_args_is_help=True)
bench_app = typer.Typer(help="Benchmarks (timings are printed, not asserted).", no_args_is_help=True)
app.add_typer(sim_app, name="sim")
app.add_typer(artifact_app, name="artifact")
app.add_typer(config_app, name="config")
app.add_typer(bench_app, name="bench")


def _stage_configs() -> dict[str, type]:
    from stages.capture import CaptureConfig
    from stages.new_bin import NewBinConfig

    return {"new-bin": NewBinConfig, "capture": CaptureConfig}


@sim_app.command("new-bin")
def sim_new_bin(
    out: Path = typer.Option(..., "--out", help="Output folder; the world is written to OUT/world.json + .npz."),
    cables: int = typer.Option(None, "--cables", help="Number of cables (default 31, the paper's bin)."),
    seed: int = typer.Option(None, "--seed", help="Seed of every random choice."),
    config: Path = ConfigOpt,
    set_: list[str] = SetOpt,
) -> None:
    """Fill a small-load carrier with cables dropped from random poses, and settle it."""
    from dlo import artifacts
    from stages.new_bin import NewBinConfig, new_bin

    cfg = config_for(NewBinConfig, config, set_, cables=cables, seed=seed)
    if cfg.cables < 1:
        raise InputError(f"--cables must be at least 1, got {cfg.cables}")
    t0 = time.perf_counter()
    world = new_bin(cfg, progress=say)
    path = artifacts.save(world, out / "world", provenance("sim new-bin", cfg, seed=cfg.seed, t0=t0))
    s = world.settle
    say(
        f"new-bin: {cfg.cables} cables settled in {s['sim_time']:.1f} s simulated "
        f"({time.perf_counter() - t0:.1f} s wall), max joint stretch {s['max_stretch']:.1%} -> {path}"
    )


@app.command("capture")
def capture_cmd(
    world: Path = typer.Option(..., "--world", help="World artifact."),
    camera: str = typer.Option("top", "--camera", help="Camera name in the world (top, inclined)."),
    out: Path = typer.Option(..., "--out", help="Frame artifact to write (OUT.json + OUT.npz)."),
    truth: Path = typer.Option(None, "--truth", help="Also write the ground truth artifact here (sim only)."),
    overlay: Path = typer.Option(None, "--overlay", help="Also write a PNG of the truth over the image."),
    seed: int = typer.Option(None, "--seed", help="Seed of the sensor noise."),
    config: Path = ConfigOpt,
    set_: list[str] = SetOpt,
) -> None:
    """Capture one RGB-D frame from a camera of the cell."""
    import dataclasses

    from dlo import artifacts
    from dlo.schema import World
    from stages.capture import CaptureConfig, capture

    cfg = config_for(CaptureConfig, config, set_, seed=seed)
    t0 = time.perf_counter()
    w = artifacts.load(World, world)
    w.camera(camera)
    if w.backend != "sim":
        raise InputError(f"{world}: backend {w.backend!r}; only the simulated cell captures here")
    result = capture(w, camera, cfg, world_hash=artifacts.content_hash(world))
    prov = provenance("capture", cfg, inputs={"world": world}, seed=cfg.seed, t0=t0)
    frame_path = artifacts.save(result.frame, out, prov)
    if truth is not None:
        truth_artifact = dataclasses.replace(result.truth, frame_hash=artifacts.content_hash(frame_path))
        artifacts.save(truth_artifact, truth, dataclasses.replace(prov, inputs={**prov.inputs}))
    if overlay is not None:
        from dlo.viz import save_png, truth_overlay

        t = result.truth
        save_png(overlay, truth_overlay(result.frame.rgb, result.frame.depth, t.cable_ids, result.truth_pixels,
                                        t.top_layer))
    say(f"capture: {camera} {result.frame.intrinsics.width}x{result.frame.intrinsics.height}, "
        f"top layer {result.truth.top_layer} -> {frame_path}" + (f", overlay {overlay}" if overlay else ""))


@artifact_app.command("hash")
def artifact_hash(paths: list[Path] = typer.Argument(..., help="Artifacts (.json, .npz or stem).")) -> None:
    """Content hash of each artifact: equal for two runs of the same command, whenever they ran."""
    from dlo import artifacts

    for p in paths:
        print(f"{artifacts.content_hash(p)}  {p}")


@artifact_app.command("show")
def artifact_show(path: Path = typer.Argument(..., help="Artifact (.json, .npz or stem).")) -> None:
    """Schema, provenance and arrays of an artifact."""
    import json

    from dlo import artifacts

    doc, json_path = artifacts.read_document(path)
    print(f"{json_path}: {doc['schema']}")
    print(json.dumps({"provenance": doc.get("provenance"), "arrays": doc.get("arrays")}, indent=1))


@config_app.command("show")
def config_show(stage: str = typer.Argument(..., help="Stage name, e.g. new-bin, capture.")) -> None:
    """Print a stage's default config as commented TOML (a starting point for --config)."""
    from dlo.config import to_toml

    configs = _stage_configs()
    if stage not in configs:
        raise InputError(f"unknown stage {stage!r}; stages with configs: {', '.join(configs)}")
    print(to_toml(configs[stage]()), end="")


@bench_app.command("sim")
def bench_sim(
    cables: str = typer.Option("6,12,31", "--cables", help="Comma-separated bin sizes."),
    seed: int = typer.Option(7, "--seed"),
    captures: int = typer.Option(5, "--captures", help="Frames captured per bin for the timing."),
) -> None:
    """Settle time and physics steps per second per bin size, and capture time per frame."""
    from cli.bench import bench_sim as run

    try:
        sizes = [int(x) for x in cables.split(",") if x.strip()]
    except ValueError:
        raise InputError(f"--cables {cables!r}: expected comma-separated integers") from None
    for line in run(sizes, seed, captures):
        print(line, flush=True)


def main() -> None:
    try:
        app()  # usage errors are typer's: one message, exit code 2
    except DloError as e:
        say(f"dlo: error: {e}")
        sys.exit(e.exit_code)
    except Exception as e:  # a bug: one line, the traceback on request
        if os.environ.get("DLO_DEBUG"):
            raise
        say(f"dlo: internal error: {type(e).__name__}: {e} (set DLO_DEBUG=1 for the traceback)")
        sys.exit(1)


if __name__ == "__main__":
    main()
