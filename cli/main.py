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
    from dlo.params import SegmentConfig
    from stages.capture import CaptureConfig
    from stages.new_bin import NewBinConfig

    return {"new-bin": NewBinConfig, "capture": CaptureConfig, "segment": SegmentConfig}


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


eval_app = typer.Typer(help="Score stage outputs against ground truth.", no_args_is_help=True)
app.add_typer(eval_app, name="eval")


def _read_image(path: Path):
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InputError(f"{path}: cannot read the image")
    return img


@app.command("segment")
def segment_cmd(
    out: Path = typer.Option(..., "--out", help="Segmentation artifact to write (OUT.json + OUT.npz)."),
    frame: Path = typer.Option(None, "--frame", help="Frame artifact (RGB-D, intrinsics, workspace)."),
    rgb: Path = typer.Option(None, "--rgb", help="Or: a plain RGB image (PNG/JPEG)."),
    depth: Path = typer.Option(None, "--depth", help="With --rgb: depth as .npy (m) or 16-bit PNG."),
    depth_scale: float = typer.Option(0.001, "--depth-scale", help="Metres per PNG depth unit."),
    fx: float = typer.Option(None, "--fx", help="With --rgb: focal length in px (default: 60 deg field of view)."),
    foreground: str = typer.Option("auto", "--foreground", help="RGB only: auto, or mask:PATH."),
    overlay: Path = typer.Option(None, "--overlay", help="Also write a PNG: masks, prompts, ids."),
    backend: str = typer.Option(None, "--backend", help="embedded (default) or sam2."),
    checkpoint: Path = typer.Option(None, "--checkpoint", help="sam2: the SAM2 checkpoint (.pt)."),
    model_config: str = typer.Option(None, "--model-config", help="sam2: its model config, e.g. "
                                     "configs/sam2.1/sam2.1_hiera_t.yaml."),
    config: Path = ConfigOpt,
    set_: list[str] = SetOpt,
) -> None:
    """Segment the cables of the top layer: prompts, one mask per prompt, Algorithm 1."""
    import dataclasses

    import numpy as np

    from dlo import artifacts
    from dlo.geometry import Intrinsics
    from dlo.params import SegmentConfig
    from dlo.schema import Frame
    from stages.segment import segment

    explicit = [f'backend="{backend}"'] if backend else []
    explicit += [f'sam2.checkpoint="{checkpoint}"'] if checkpoint else []
    explicit += [f'sam2.model_config="{model_config}"'] if model_config else []
    cfg = config_for(SegmentConfig, config, list(set_) + explicit)
    t0 = time.perf_counter()
    inputs = {}
    fg = None
    if (frame is None) == (rgb is None):
        raise InputError("give either --frame or --rgb")
    if frame is not None:
        f = artifacts.load(Frame, frame)
        image, dep, intrinsics, workspace = f.rgb, f.depth, f.intrinsics, f.workspace
        inputs["frame"] = frame
    else:
        import cv2

        bgr = _read_image(rgb)
        if bgr.ndim != 3:
            raise InputError(f"{rgb}: not a colour image")
        image = np.ascontiguousarray(cv2.cvtColor(bgr[..., :3], cv2.COLOR_BGR2RGB))
        dep = None
        if depth is not None:
            if depth.suffix == ".npy":
                try:
                    dep = np.load(depth, allow_pickle=False).astype(np.float32)
                except (OSError, ValueError) as e:
                    raise InputError(f"{depth}: cannot read depth ({e})") from None
            else:
                raw = _read_image(depth)
                dep = raw.astype(np.float32) * depth_scale
                dep[raw == 0] = np.nan
        intrinsics = Intrinsics.centred(image.shape[1], image.shape[0], fx)
        workspace = []
        if dep is None and foreground != "auto":
            if not foreground.startswith("mask:"):
                raise InputError(f"--foreground {foreground!r}: expected auto or mask:PATH")
            fg = _read_image(Path(foreground[5:]))
            fg = (fg if fg.ndim == 2 else fg[..., 0]) > 0
    result = segment(image, dep, intrinsics, cfg, workspace, fg)
    if frame is not None:
        result = dataclasses.replace(result, frame_hash=artifacts.content_hash(frame))
    path = artifacts.save(result, out, provenance("segment", cfg, inputs=inputs, t0=t0))
    if overlay is not None:
        from dlo.viz import save_png, segmentation_overlay

        save_png(overlay, segmentation_overlay(image, result.masks, result.prompts, result.top_layer))
    say(f"segment: {len(result.prompts)} prompts -> {len(result.masks)} masks "
        f"({time.perf_counter() - t0:.2f} s) -> {path}" + (f", overlay {overlay}" if overlay else ""))


@eval_app.command("segment")
def eval_segment_cmd(
    seg: Path = typer.Option(None, "--seg", help="Segmentation artifact."),
    truth: Path = typer.Option(None, "--truth", help="Frame truth artifact (simulation)."),
    dataset: Path = typer.Option(None, "--dataset", help="Or: a folder of NNNNN.jpg + NNNNN_mask_K.png "
                                 "(segmented RGB-only, Hungarian-matched IoU per cable)."),
    limit: int = typer.Option(None, "--limit", help="With --dataset: only the first LIMIT scenes."),
    out: Path = typer.Option(None, "--out", help="Also write the scores as JSON."),
    config: Path = ConfigOpt,
    set_: list[str] = SetOpt,
) -> None:
    """Score masks: against the simulator's truth (dominant cable, purity, IoU, top layer), or on a dataset."""
    import json

    from dlo import artifacts
    from dlo.perception.evaluate import score_against_labels, summary
    from dlo.schema import FrameTruth, Segmentation

    if dataset is not None:
        from cli.experiments import segment_on_dataset
        from dlo.params import SegmentConfig

        if not dataset.is_dir():
            raise InputError(f"{dataset}: no such folder")
        lines = []
        for line in segment_on_dataset(dataset, config_for(SegmentConfig, config, set_), limit, say):
            print(line, flush=True)
            lines.append(line)
        if out is not None:
            artifacts.write_bytes_atomic(out, json.dumps({"table": lines}, indent=1).encode())
        return
    if seg is None or truth is None:
        raise InputError("give --seg and --truth, or --dataset")
    s = artifacts.load(Segmentation, seg)
    t = artifacts.load(FrameTruth, truth)
    if t.cable_ids.shape != (s.height, s.width):
        raise InputError(f"{truth}: truth is {t.cable_ids.shape[1]}x{t.cable_ids.shape[0]}, "
                         f"the segmentation {s.width}x{s.height}")
    rows = score_against_labels(s.masks, t.cable_ids, t.top_layer)
    summ = summary(rows)
    print("mask  cable  purity   iou  top_layer")
    for r in rows:
        print(f"{r['mask']:4d}  {r['cable']:5d}  {r['purity']:6.2f}  {r['iou']:4.2f}  {r['top_layer']}")
    print(f"masks {summ['masks']}, purity>=0.9 {summ['pure_fraction']:.0%}, mean IoU {summ['mean_iou']:.2f}, "
          f"top-layer cable hit {summ['top_layer_hit']}")
    if out is not None:
        artifacts.write_bytes_atomic(out, json.dumps({"masks": rows, "summary": summ}, indent=1).encode())


experiment_app = typer.Typer(help="The paper's experiments, in simulation (long: minutes).", no_args_is_help=True)
app.add_typer(experiment_app, name="experiment")


@experiment_app.command("segment")
def experiment_segment(
    bins: int = typer.Option(10, "--bins"),
    cables: int = typer.Option(31, "--cables"),
    seed: int = typer.Option(100, "--seed", help="Seed of the first bin; bin i uses seed + i."),
    out: Path = typer.Option(None, "--out", help="Folder for the frames, truths, segmentations and the JSON."),
    config: Path = ConfigOpt,
    set_: list[str] = SetOpt,
) -> None:
    """Segment seeded bins of identical cables and score every kept mask against the truth."""
    from cli.experiments import segment_on_bins
    from dlo.params import SegmentConfig

    if bins < 1 or cables < 1:
        raise InputError("--bins and --cables must be at least 1")
    cfg = config_for(SegmentConfig, config, set_)
    for line in segment_on_bins(bins, cables, seed, out, cfg, say):
        print(line, flush=True)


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


@bench_app.command("segment")
def bench_segment_cmd(
    repeats: int = typer.Option(3, "--repeats"),
    sam2: bool = typer.Option(True, "--sam2/--no-sam2", help="Also time SAM2 (random weights: same compute)."),
) -> None:
    """Segmentation time per frame for each backend, by image size, prompt count and cable count."""
    from cli.experiments import bench_segment

    scenes = Path(__file__).resolve().parents[1] / "fixtures" / "scenes"
    if sam2:
        try:
            import sam2 as _  # noqa: F401
        except ImportError:
            say("bench segment: sam2 extra not installed, timing the embedded backend only")
            sam2 = False
    for line in bench_segment(scenes, repeats, sam2):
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
