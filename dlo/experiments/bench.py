"""`dlo bench`: the speed of the simulated cell and of the stages, printed, never asserted
(targets live in benchmarks, not in tests). Each bench imports what it times inside itself:
``bench_segment_photos`` measures what a fresh `dlo segment` imports, which imports at module
top would hide."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np


def bench_sim(sizes: list[int], seed: int, captures: int) -> Iterator[str]:
    from dlo.sim.camera import render
    from dlo.sim.cell import SimCell
    from dlo.stages.capture import CaptureConfig, capture
    from dlo.stages.new_bin import NewBinConfig, new_bin

    yield "cables  settle_wall_s  sim_s  steps  steps_per_s  stretch  capture_s(mean/max)  render_s  settled_steps_per_s"
    for n in sizes:
        t0 = time.perf_counter()
        world = new_bin(NewBinConfig(cables=n, seed=seed))
        wall = time.perf_counter() - t0
        s = world.settle
        cap = []
        for k in range(captures):
            t = time.perf_counter()
            capture(world, "top", CaptureConfig(seed=k))
            cap.append(time.perf_counter() - t)
        with SimCell(world, physics=False) as cell:
            cam = world.camera("top")
            t = time.perf_counter()
            for _ in range(captures):
                render(cell.client, cam)
            rend = (time.perf_counter() - t) / captures
        with SimCell(world) as cell:
            t = time.perf_counter()
            cell.step(240)
            step_rate = 240 / (time.perf_counter() - t)
        yield (
            f"{n:6d}  {wall:13.1f}  {s['sim_time']:5.1f}  {s['steps']:5d}  {s['steps'] / wall:11.0f}  "
            f"{s['max_stretch']:7.1%}  {np.mean(cap):9.3f}/{np.max(cap):.3f}  {rend:8.3f}  {step_rate:8.0f}/s"
        )


def bench_reconstruct(worlds: int, repeats: int) -> Iterator[str]:
    """reconstruct + correct per frame on held cells, one thread (OpenCV's pool off), split into
    the segmentation (region, prompts, masks) and the rest (points, DBSCAN, chain, bridge), and
    correct (tactile contact, matching). Targets (issue 6): rest + correct <= 50 ms, all <= 150 ms."""
    import cv2

    from dlo.perception.correct import CorrectConfig

    from dlo.perception.held import ReconstructConfig
    from dlo.stages.capture import CaptureConfig, capture
    from dlo.stages.capture_tactile import TactileCaptureConfig, capture_tactile
    from dlo.stages.correct import correct
    from dlo.stages.new_held import NewHeldConfig, new_held
    from dlo.stages.reconstruct import reconstruct

    cv2.setNumThreads(1)
    rec_cfg, cor_cfg = ReconstructConfig(), CorrectConfig()
    rows = []
    for seed in range(worlds):
        world = new_held(NewHeldConfig(seed=seed))
        frame = capture(world, "inclined", CaptureConfig()).frame
        tf, _ = capture_tactile(world, "ur10e", TactileCaptureConfig())
        reconstruct(frame, tf, rec_cfg)  # warm: imports, caches
        for _ in range(repeats):
            rec = reconstruct(frame, tf, rec_cfg)
            t = time.perf_counter()
            correct(rec.shape, tf, cor_cfg)
            c = time.perf_counter() - t
            rows.append((rec.timings["prompts"] + rec.timings["segment"], rec.timings["shape"], c))
    a = np.array(rows) * 1000
    yield f"frames {len(a)} ({worlds} held cells x {repeats}), ms per frame, median / max:"
    yield f"  segmentation (region, prompts, masks)   {np.median(a[:, 0]):6.1f} / {a[:, 0].max():6.1f}"
    yield f"  shape (points, DBSCAN, chain, bridge)    {np.median(a[:, 1]):6.1f} / {a[:, 1].max():6.1f}"
    yield f"  correct (contact, match)                 {np.median(a[:, 2]):6.1f} / {a[:, 2].max():6.1f}"
    rest, total = a[:, 1] + a[:, 2], a.sum(1)
    yield f"  reconstruct + correct without segmentation {np.median(rest):6.1f} / {rest.max():6.1f}  (target 50)"
    yield f"  reconstruct + correct with it              {np.median(total):6.1f} / {total.max():6.1f}  (target 150)"


def bench_plan_handover(worlds: int, offsets: list[float], planner: str) -> Iterator[str]:
    """Planning time per handover (scene, IK, OMPL, selection) on held cells, the shape corrected
    from a captured frame; one line per plan and the median. Target (issue 7): median <= 1 s."""
    from dlo.errors import DloError
    from dlo.perception.correct import CorrectConfig
    from dlo.perception.held import ReconstructConfig
    from dlo.stages.capture import CaptureConfig, capture
    from dlo.stages.capture_tactile import TactileCaptureConfig, capture_tactile
    from dlo.stages.correct import correct
    from dlo.stages.new_held import NewHeldConfig, new_held
    from dlo.stages.plan_handover import PlanHandoverConfig, plan_handover
    from dlo.stages.reconstruct import reconstruct

    yield "cell  L_g_cm  planning_s  reachable  plans  collision_checks  planner     cost_rad"
    times = []
    for seed in range(worlds):
        world = new_held(NewHeldConfig(seed=seed))
        tf, _ = capture_tactile(world, "ur10e", TactileCaptureConfig())
        frame = capture(world, "inclined", CaptureConfig()).frame
        shape = correct(reconstruct(frame, tf, ReconstructConfig()).shape, tf, CorrectConfig())
        for l_g in offsets:
            t = time.perf_counter()
            try:
                p = plan_handover(world, shape, PlanHandoverConfig(l_g=l_g, planner=planner, seed=seed))
            except DloError as e:
                times.append(time.perf_counter() - t)
                yield f"{seed:4d}  {100 * l_g:6.0f}  {times[-1]:10.2f}  failed: {e}"
                continue
            times.append(time.perf_counter() - t)
            ok = sum(c.ik == "ok" for c in p.candidates)
            yield (f"{seed:4d}  {100 * l_g:6.0f}  {times[-1]:10.2f}  {ok:4d}/{len(p.candidates):<4d}  "
                   f"{p.stats['plans']:5.0f}  {p.stats['collision_checks']:16.0f}  {p.planner:10s}  {p.cost:8.2f}")
    yield f"median planning time {np.median(times):.2f} s, max {np.max(times):.2f} s over {len(times)} handovers"


def bench_segment(scenes_dir: Path, repeats: int, with_sam2: bool) -> Iterator[str]:
    """Time per frame of each backend: 640 x 480 and the top camera's native 1280 x 960, N = 20;
    growth with N and with the number of cables (the fixture bins)."""
    import dataclasses

    import cv2

    from dlo import artifacts
    from dlo.perception.segmenter import SegmentConfig
    from dlo.perception.sam2_backend import Sam2Config
    from dlo.schema import Frame
    from dlo.stages.segment import segment_frame

    def timed(frame, cfg):
        best = np.inf
        for _ in range(repeats):
            t0 = time.perf_counter()
            segment_frame(frame, cfg)
            best = min(best, time.perf_counter() - t0)
        return best

    frames = {name: artifacts.load(Frame, scenes_dir / name / "top") for name in ("small", "medium", "paper")}
    paper = frames["paper"]
    K = paper.intrinsics
    # the same frame at the top camera's native size: what `dlo segment --frame` runs, floor cut-off included
    native = dataclasses.replace(
        paper, rgb=cv2.resize(paper.rgb, (1280, 960), interpolation=cv2.INTER_LINEAR),
        depth=cv2.resize(paper.depth, (1280, 960), interpolation=cv2.INTER_NEAREST),
        workspace=(np.asarray(paper.workspace) * 2).tolist(),
        intrinsics=dataclasses.replace(K, width=2 * K.width, height=2 * K.height, fx=2 * K.fx, fy=2 * K.fy,
                                       cx=2 * K.cx + 0.5, cy=2 * K.cy + 0.5))
    backends = [("embedded", SegmentConfig())]
    if with_sam2:
        backends.append(("sam2 (cpu, hiera-tiny)", SegmentConfig(
            backend="sam2", sam2=Sam2Config(random_weights=True, device="cpu"))))
    yield "backend                 case                          s/frame (best of %d)" % repeats
    for name, cfg in backends:
        rows = [("640x480, N=20, 31 cables", paper, cfg), ("1280x960, N=20, 31 cables", native, cfg)]
        for n in (10, 40):
            rows.append((f"640x480, N={n}, 31 cables", paper, dataclasses.replace(cfg, n_prompts=n)))
        for scene, cables in (("small", 6), ("medium", 12)):
            rows.append((f"640x480, N=20, {cables} cables", frames[scene], cfg))
        for label, frame, c in rows:
            yield f"{name:22s}  {label:28s}  {timed(frame, c):8.3f}"


def bench_segment_photos(folder: Path, count: int, repeats: int) -> Iterator[str]:
    """The process's import time (``segment_import_time``), then the time per real photo of
    ``segment`` (RGB only, foreground auto, the default N = 20), the cable graph
    (``embedded.graph=true``) and the walk it replaces (``false``) side by side: ``count`` photos
    spread over ``folder``, each at 896 x 672 (resized) and at 640 x 480, best of ``repeats`` per
    photo and implementation, the two alternating so that a machine's drift falls on both."""
    import sys

    before = set(sys.modules)
    import dataclasses

    import cv2

    from dlo.errors import DloError
    from dlo.geometry import Intrinsics
    from dlo.images import read_rgb
    from dlo.perception.segmenter import SegmentConfig
    from dlo.stages.segment import segment

    base = SegmentConfig()
    impls = [(name, dataclasses.replace(base, embedded=dataclasses.replace(base.embedded, graph=g)))
             for name, g in (("graph", True), ("walk", False))]

    def once(rgb, cfg) -> float:
        t0 = time.perf_counter()
        try:
            segment(rgb, None, Intrinsics.centred(rgb.shape[1], rgb.shape[0]), cfg)
        except DloError:
            return np.nan  # a photo one implementation cannot segment: no figure, the other's stands
        return time.perf_counter() - t0

    # what a segment call imports, found by making one (on a drawn photo: the same with or
    # without the dataset), and its first call's caches no one's time
    warm = np.full((480, 640, 3), 30, np.uint8)
    x = np.linspace(20, 620, 80)
    for y in (240 + 120 * np.sin(x / 90), 60 + 0.6 * x):
        cv2.polylines(warm, [np.column_stack([x, y]).astype(np.int32)], False, (220, 190, 60), 8)
    for _, cfg in impls:
        once(warm, cfg)
    yield segment_import_time([m for m in sys.modules if m not in before])
    photos = sorted(p for p in folder.glob("*.jpg") if "_" not in p.stem) if folder.is_dir() else []
    if not photos:
        yield f"photos: no NNNNN.jpg in {folder}: the real-image timing is skipped"
        return
    photos = [photos[int(i)] for i in np.unique(np.linspace(0, len(photos) - 1, min(count, len(photos))).round())]
    images = [read_rgb(p) for p in photos]
    yield (f"photos: {len(photos)} of {folder.name}, segment RGB only (--foreground auto), N = {base.n_prompts}, "
           f"s per image, best of {repeats}; graph: embedded.graph=true, walk: embedded.graph=false")
    yield "size     image       graph     walk"
    for W, H in ((896, 672), (640, 480)):
        best = np.full((len(photos), len(impls)), np.inf)
        for i, (path, rgb) in enumerate(zip(photos, images)):
            if rgb.shape[:2] != (H, W):
                rgb = cv2.resize(rgb, (W, H), interpolation=cv2.INTER_AREA if rgb.shape[1] > W else cv2.INTER_LINEAR)
            for _ in range(repeats):
                for k, (_, cfg) in enumerate(impls):
                    best[i, k] = np.fmin(best[i, k], once(rgb, cfg))
            yield f"{W}x{H}  {path.name:10s}  " + "  ".join(_secs(b) for b in best[i])
        yield f"{W}x{H}  {'mean':10s}  " + "  ".join(_secs(b[np.isfinite(b)].mean() if np.isfinite(b).any() else np.nan)
                                                     for b in best.T)


def _secs(t: float) -> str:
    return "  fails" if not np.isfinite(t) else f"{t:7.4f}"


_IMPORT_PROBE = """
import importlib, json, sys, time
t0 = time.perf_counter()
groups = {}
for name in sys.argv[1:]:
    t = time.perf_counter()
    try:
        importlib.import_module(name)
    except Exception:
        pass
    top = name.split(".")[0]
    groups[top] = groups.get(top, 0.0) + time.perf_counter() - t
print(json.dumps({"imports": time.perf_counter() - t0, "groups": groups}))
"""


def segment_import_time(modules: list[str], repeats: int = 3) -> str:
    """The time from a fresh process's start until ``modules`` (what a segment call imports, in
    the order it imported them) are imported, best of ``repeats``, with each package's share:
    what every `dlo segment` pays before its first pixel. A package's share includes what it
    imports that nothing before it did (skimage's includes the scipy it pulls in)."""
    import json
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[2]
    # numpy and cv2 first: the CLI had them before any segment call, and each costs its own
    names = ["numpy", "cv2"] + [m for m in modules if m not in ("numpy", "cv2") and not m.startswith("_")]
    best = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        r = subprocess.run([sys.executable, "-c", _IMPORT_PROBE, *names], capture_output=True, text=True, cwd=root)
        wall = time.perf_counter() - t0
        if r.returncode != 0:
            return f"import: could not be measured ({r.stderr.strip().splitlines()[-1:]})"
        if best is None or wall < best[0]:
            best = (wall, json.loads(r.stdout))
    wall, got = best
    share = dict.fromkeys(("interpreter", "numpy", "cv2", "scipy", "skimage", "dlo", "other"), 0.0)
    share["interpreter"] = wall - got["imports"]
    for k, v in got["groups"].items():
        k = k if k in ("dlo", "numpy", "cv2", "scipy", "skimage") else "other"
        share[k] = share.get(k, 0.0) + v
    parts = [f"{k} {v:.2f}" for k, v in share.items() if v >= 0.005]
    return (f"import: {wall:.2f} s from process start to the segmenter's modules imported, best of {repeats} "
            f"fresh processes ({', '.join(parts)} s)")


def bench_select_grasp(scenes_dir: Path, repeats: int) -> Iterator[str]:
    """select-grasp's own time per frame on the fixture bins (best of ``repeats``)."""
    from dlo import artifacts
    from dlo.perception.grasp import SelectGraspConfig
    from dlo.perception.segmenter import SegmentConfig
    from dlo.schema import Frame
    from dlo.stages.segment import segment_frame
    from dlo.stages.select_grasp import select_grasp

    yield "scene    cables  masks  select-grasp s/frame (best of %d)" % repeats
    for name, cables in (("small", 6), ("medium", 12), ("paper", 31)):
        f = artifacts.load(Frame, scenes_dir / name / "top")
        seg = segment_frame(f, SegmentConfig())
        best = np.inf
        for _ in range(repeats):
            t0 = time.perf_counter()
            select_grasp(seg, f, SelectGraspConfig())
            best = min(best, time.perf_counter() - t0)
        yield f"{name:8s} {cables:6d}  {len(seg.masks):5d}  {best:8.3f}"
