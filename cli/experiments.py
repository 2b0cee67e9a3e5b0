"""Experiments and benchmarks that chain stages: they live above the stages (cli -> stages -> dlo)."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np


def segment_on_bins(bins: int, cables: int, seed: int, out: Path | None, segment_config,
                    progress: Callable[[str], None]) -> Iterator[str]:
    """Issue 3's acceptance run: seeded bins of identical orange cables, default sensor noise."""
    from dlo import artifacts
    from dlo.artifacts import Provenance
    from dlo.perception.evaluate import score_against_labels, summary
    from dlo.stages.capture import CaptureConfig, capture
    from dlo.stages.new_bin import NewBinConfig, new_bin
    from dlo.stages.segment import segment_frame

    rows, scenes = [], []
    yield "scene  seed  masks  pure(>=0.9)  mean_iou  top_hit  best_top_iou  segment_s"
    for b in range(bins):
        s = seed + b
        progress(f"bin {b + 1}/{bins} (seed {s}): settling {cables} cables")
        world = new_bin(NewBinConfig(cables=cables, seed=s))
        cap = capture(world, "top", CaptureConfig(seed=s))
        f = cap.frame
        t0 = time.perf_counter()
        seg = segment_frame(f, segment_config)
        dt = time.perf_counter() - t0
        r = score_against_labels(seg.masks, cap.truth.cable_ids, cap.truth.top_layer)
        sm = summary(r)
        rows.extend(r)
        scenes.append({"seed": s, **sm, "segment_s": dt, "masks_detail": r})
        if out is not None:
            prov = Provenance(stage="experiment segment", seed=s)
            artifacts.save(f, out / f"bin{s}" / "top", prov)
            artifacts.save(cap.truth, out / f"bin{s}" / "top.truth", prov)
            artifacts.save(seg, out / f"bin{s}" / "seg", prov)
        yield (f"{b + 1:5d}  {s:4d}  {sm['masks']:5d}  {sm['pure_fraction']:11.0%}  {sm['mean_iou']:8.2f}  "
               f"{str(sm['top_layer_hit']):7s}  {sm['top_layer_best_iou']:12.2f}  {dt:9.3f}")
    total = summary(rows)
    yield (f"all    {len(rows)} kept masks: purity>=0.9 {total['pure_fraction']:.1%} (target 95 %), "
           f"mean IoU {total['mean_iou']:.3f} (target 0.8), scenes with a top-layer mask "
           f"{sum(sc['top_layer_hit'] for sc in scenes)}/{bins}, segment {np.mean([sc['segment_s'] for sc in scenes]):.3f} s/frame")
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        artifacts.write_bytes_atomic(out / "segment_experiment.json",
                                     json.dumps({"summary": total, "scenes": scenes}, indent=1).encode())


def dataset_scenes(folder: Path, limit: int | None) -> Iterator[tuple[Path, np.ndarray, np.ndarray]]:
    """The scenes of a dataset with per-cable masks (NNNNN.jpg + NNNNN_mask_K.png, K = 0, 1, ...;
    NNNNN_mask_all.png is their union and is skipped): image path, RGB and the K x H x W labels."""
    import re

    from dlo.errors import InputError
    from dlo.images import read_grey, read_rgb, size_note

    images = sorted(p for p in folder.glob("*.jpg") if re.fullmatch(r"\d+", p.stem))
    if not images:
        raise InputError(f"{folder}: no NNNNN.jpg images")
    for path in images[:limit] if limit else images:
        rgb = read_rgb(path)
        truth = []
        for m in sorted(folder.glob(f"{path.stem}_mask_*.png")):
            if m.stem.endswith("_all"):
                continue
            t = read_grey(m)
            if t.shape != rgb.shape[:2]:
                raise InputError(f"{m}: not a mask of {path.name}'s size ({size_note(m, t.shape)}, the image "
                                 f"{size_note(path, rgb.shape)})")
            truth.append(t > 127)
        yield path, rgb, np.array(truth, bool).reshape(len(truth), *rgb.shape[:2])


def segment_on_dataset(folder: Path, segment_config, limit: int | None, progress: Callable[[str], None],
                       record: dict | None = None, true_foreground: bool = False) -> Iterator[str]:
    """RGB-only segmentation of a dataset with per-cable masks (``dataset_scenes``), scored per
    true cable with its mask matched by the Hungarian method on IoU (``matched_scores``): IoU,
    DICE and boundary F-score at 2 px (0 for a cable without a mask), and per scene the IoU of
    the masks' union with the cables' union (foreground). The set's figures: per-cable means over
    all its cables, the foreground IoU's mean over its scenes. ``record``, where given, receives
    them as ``summary`` and ``scenes`` (per scene: the per-cable lists and the scene's means)."""
    from dlo.errors import DloError
    from dlo.geometry import Intrinsics
    from dlo.perception.evaluate import matched_scores
    from dlo.stages.segment import segment

    cables = {"iou": [], "dice": [], "boundary_f": []}
    rows, times = [], []
    yield "scene   cables  masks  matched_iou  dice  fg_iou  boundary_f(2px)  segment_s"
    for path, rgb, truth in dataset_scenes(folder, limit):
        t0 = time.perf_counter()
        try:
            seg = segment(rgb, None, Intrinsics.centred(rgb.shape[1], rgb.shape[0]), segment_config,
                          foreground=truth.any(0) if true_foreground else None)
            masks = seg.masks
        except DloError as e:  # a scene the segmenter cannot handle scores zero, and says why
            progress(f"{path.name}: {e}")
            masks = np.zeros((0, *rgb.shape[:2]), bool)
        times.append(time.perf_counter() - t0)
        sc = matched_scores(masks, truth, tolerance=2.0)
        for k in cables:
            cables[k].extend(sc[k].tolist())
        means = {k: float(sc[k].mean()) if len(truth) else 0.0 for k in cables}
        rows.append({"scene": path.name, "cables": len(truth), "masks": len(masks), **means,
                     "foreground_iou": sc["foreground_iou"], "segment_s": times[-1],
                     "per_cable": {"mask": sc["mask"].tolist(), **{k: sc[k].tolist() for k in cables}}})
        yield (f"{path.stem}  {len(truth):6d}  {len(masks):5d}  {means['iou']:11.3f}  {means['dice']:4.3f}  "
               f"{sc['foreground_iou']:6.3f}  {means['boundary_f']:15.3f}  {times[-1]:9.3f}")
    total = {"set": folder.name, "scenes": len(rows), "cables": len(cables["iou"]),
             **{f"mean_{k}": float(np.mean(v)) if v else 0.0 for k, v in cables.items()},
             "mean_foreground_iou": float(np.mean([r["foreground_iou"] for r in rows])) if rows else 0.0,
             "boundary_tolerance_px": 2.0, "segment_s": float(np.mean(times)) if times else 0.0}
    if record is not None:
        record.update(summary=total, scenes=rows)
    yield (f"all     {folder.name}: {total['scenes']} scenes, {total['cables']} cables: mean matched IoU per cable "
           f"{total['mean_iou']:.3f}, DICE {total['mean_dice']:.3f}, foreground IoU "
           f"{total['mean_foreground_iou']:.3f}, boundary F (2 px) {total['mean_boundary_f']:.3f}, "
           f"{total['segment_s']:.3f} s/frame")


def labels_on_dataset(folder: Path, limit: int | None) -> Iterator[str]:
    """How far a dataset's labels lie from the cables they label, measured on its bright cables
    (``label_offset``), and what a segmentation exact to the image would score against them."""
    from dlo.perception.evaluate import label_offset, moved_label_iou

    offsets, ceiling, cables = [], [], 0
    yield "scene   cable  dx(px)  dy(px)  iou_label_moved_onto_image"
    for path, rgb, truth in dataset_scenes(folder, limit):
        for k, label in enumerate(truth):
            cables += 1
            off = label_offset(rgb, label)
            if off is None:
                continue
            offsets.append(off)
            ceiling.append(moved_label_iou(label, off))
            yield f"{path.stem}  {k:5d}  {off[0]:6.2f}  {off[1]:6.2f}  {ceiling[-1]:26.3f}"
    if not offsets:
        yield f"all     {cables} cables, none bright enough to measure"
        return
    o = np.array(offsets)
    yield (f"all     {len(o)} of {cables} cables bright enough to measure: moving a label onto its cable takes "
           f"dx {np.median(o[:, 0]):.2f}, dy {np.median(o[:, 1]):.2f} px "
           f"(medians; |d| {np.median(np.hypot(*o.T)):.2f}); "
           f"a mask exact to the image would score a mean IoU of {np.mean(ceiling):.3f} against these labels")


def bench_segment(scenes_dir: Path, repeats: int, with_sam2: bool) -> Iterator[str]:
    """Time per frame of each backend: 640 x 480 and the top camera's native 1280 x 960, N = 20;
    growth with N and with the number of cables (the fixture bins)."""
    import dataclasses

    import cv2

    from dlo import artifacts
    from dlo.params import SegmentConfig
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
    from dlo.params import SegmentConfig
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

    root = Path(__file__).resolve().parents[1]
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
        k = "dlo" if k in ("dlo", "stages", "cli") else k if k in ("numpy", "cv2", "scipy", "skimage") else "other"
        share[k] = share.get(k, 0.0) + v
    parts = [f"{k} {v:.2f}" for k, v in share.items() if v >= 0.005]
    return (f"import: {wall:.2f} s from process start to the segmenter's modules imported, best of {repeats} "
            f"fresh processes ({', '.join(parts)} s)")


def select_grasp_on_bins(bins: int, cables: int, seed: int, frames: Path | None, out: Path | None,
                         grasp_config, progress: Callable[[str], None]) -> Iterator[str]:
    """Issue 4's acceptance run: segment + select-grasp on seeded bins, scored against the truth."""
    from dlo import artifacts
    from dlo.errors import ActionError
    from dlo.params import SegmentConfig
    from dlo.perception.evaluate import score_grasp
    from dlo.schema import Frame, FrameTruth
    from dlo.stages.capture import CaptureConfig, capture
    from dlo.stages.new_bin import NewBinConfig, new_bin
    from dlo.stages.segment import segment_frame
    from dlo.stages.select_grasp import select_grasp

    rows = []
    yield "bin  seed  mask  cable  top  on_cable  p_g_mm  shape_mean_mm  shape_max_mm  o_gz_err_deg  grasp_ms"
    for b in range(bins):
        s = seed + b
        saved = None if frames is None else frames / f"bin{s}"
        if saved is not None and (saved / "top.json").exists():
            f, truth = artifacts.load(Frame, saved / "top"), artifacts.load(FrameTruth, saved / "top.truth")
        else:
            progress(f"bin {b + 1}/{bins} (seed {s}): settling {cables} cables")
            cap = capture(new_bin(NewBinConfig(cables=cables, seed=s)), "top", CaptureConfig(seed=s))
            f, truth = cap.frame, cap.truth
        seg = segment_frame(f, SegmentConfig())
        t0 = time.perf_counter()
        try:
            g = select_grasp(seg, f, grasp_config)
        except ActionError as e:
            rows.append({"seed": s, "error": str(e)})
            yield f"{b + 1:3d}  {s:4d}  no grasp: {e}"
            continue
        dt = time.perf_counter() - t0
        r = {"seed": s, "mask": g.chosen.mask, "grasp_s": dt, **score_grasp(g, truth)}
        rows.append(r)
        yield (f"{b + 1:3d}  {s:4d}  {g.chosen.mask:4d}  {r['cable']:5d}  {str(r['top_layer'])[0]:>3s}  "
               f"{str(r['on_cable']):>8s}  {r['grasp_distance_mm']:6.1f}  {r['shape_error_mean_mm']:13.1f}  "
               f"{r['shape_error_max_mm']:12.1f}  {r['yaw_error_deg']:12.1f}  {1000 * dt:8.1f}")
    scored = [r for r in rows if "error" not in r]
    good = [r for r in scored if r["on_cable"] and r["top_layer"]]
    summary = {"bins": bins, "grasps": len(scored), "on_intended_top_layer_cable": len(good),
               "no_grasp": len(rows) - len(scored)}
    for key in ("shape_error_mean_mm", "shape_error_max_mm", "yaw_error_deg", "grasp_s"):
        v = np.array([r[key] for r in scored]) if scored else np.zeros(1)
        summary[key] = {"median": float(np.median(v)), "p95": float(np.percentile(v, 95))}
    yield (f"all  {len(good)}/{bins} grasps on the intended cable and in the top layer ({len(good) / bins:.0%}, "
           f"target 98 %); shape error mean {summary['shape_error_mean_mm']['median']:.1f} mm median / "
           f"{summary['shape_error_mean_mm']['p95']:.1f} p95, max {summary['shape_error_max_mm']['median']:.1f} / "
           f"{summary['shape_error_max_mm']['p95']:.1f}; o_gz error {summary['yaw_error_deg']['median']:.1f} deg "
           f"median / {summary['yaw_error_deg']['p95']:.1f} p95; {1000 * summary['grasp_s']['median']:.0f} ms per grasp")
    if out is not None:
        artifacts.write_bytes_atomic(out, json.dumps({"summary": summary, "bins": rows}, indent=1).encode())


def bench_select_grasp(scenes_dir: Path, repeats: int) -> Iterator[str]:
    """select-grasp's own time per frame on the fixture bins (best of ``repeats``)."""
    from dlo import artifacts
    from dlo.params import SegmentConfig, SelectGraspConfig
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


def select_grasp_on_depth_images(folder: Path, out: Path, import_options: dict, segment_config, grasp_config,
                                 read_depth: Callable, progress: Callable[[str], None]) -> Iterator[str]:
    """Every depth image of a folder: import -> segment -> select-grasp, with the overlays side by
    side (segmentation | grasp) in OUT/NAME.png for a person to judge, and with no labels to score
    against, one automatic check per grasp (``grasp_on_top``): the seen surface at p_g lies within
    one cable diameter of the highest surface within a jaw length of p_g. The jaw length is the
    gripper's finger length (GripperSpec.finger_length, the 2F-85's 45 mm): as far as the fingers
    reach down past the target, whatever stands higher within it is what they would meet first.
    The rows and the counts also go to OUT/depth_folder.json."""
    from dlo import artifacts
    from dlo.artifacts import Provenance
    from dlo.errors import DloError, InputError
    from dlo.perception.grasp import finger_rectangles
    from dlo.viz import background, grasp_overlay, save_png, segmentation_overlay
    from dlo.stages.frame_import import frame_from_images
    from dlo.stages.segment import segment_frame
    from dlo.stages.select_grasp import select_grasp

    images = sorted((p for p in folder.iterdir() if p.suffix.lower() in (".png", ".npy")),
                    key=lambda p: (len(p.stem), p.stem))
    if not images:
        raise InputError(f"{folder}: no .png or .npy depth images")
    out.mkdir(parents=True, exist_ok=True)
    h = import_options["camera_height"]
    jaw = grasp_config.gripper.finger_length
    yield ("image         size      masks  chosen  visible_m  p_g (x y z) m            o_gz_deg  seg_s  grasp_s"
           "  below_top_mm  top")
    done = passed = 0
    rows = []
    for path in images:
        dep = read_depth(path, import_options["depth_scale"], import_options["depth_encoding"], h)
        H, W = dep.shape
        try:
            f = frame_from_images(None, dep, import_options["fx"], h)
        except InputError as e:
            rows.append({"image": path.name, "grasp": False, "error": str(e)})
            yield f"{path.name:12s}  {W}x{H}  failed: {e}"
            continue
        t0 = time.perf_counter()
        try:
            seg = segment_frame(f, segment_config)
            t1 = time.perf_counter()
            g = select_grasp(seg, f, grasp_config)
            t2 = time.perf_counter()
        except DloError as e:
            rows.append({"image": path.name, "grasp": False, "error": str(e)})
            yield f"{path.name:12s}  {W}x{H}  failed: {e}"
            continue
        done += 1
        below = grasp_on_top(f, np.asarray(g.chosen.position, float), jaw, grasp_config.cable_diameter)
        # 8-bit images give heights in whole millimetres: a tie at one diameter passes, however it rounds
        ok = below is not None and below <= grasp_config.cable_diameter + 1e-9
        passed += ok
        gs = grasp_config.gripper
        rects = finger_rectangles(np.asarray(g.chosen.position), g.chosen.yaw, grasp_config.jaw_opening,
                                  gs.finger_width, gs.finger_thickness)
        bg = background(f.rgb, f.depth)
        save_png(out / f"{path.stem}.png", np.hstack([
            segmentation_overlay(bg, seg.masks, seg.prompts, seg.top_layer),
            grasp_overlay(bg, f.intrinsics, f.T_world_camera, g, rects)]))
        prov = Provenance(stage="experiment depth-folder", config={"import": import_options})
        artifacts.save(g, out / f"{path.stem}.grasp", prov)
        p = g.chosen.position
        rows.append({"image": path.name, "grasp": True, "masks": len(seg.masks), "chosen": g.chosen.mask,
                     "visible_m": g.length, "p_g": [float(x) for x in p], "o_gz_deg": float(np.degrees(g.chosen.yaw)),
                     "below_top_m": below, "on_top": bool(ok), "segment_s": t1 - t0, "grasp_s": t2 - t1})
        below_mm = "  no depth" if below is None else f"{1000 * below:12.1f}"
        yield (f"{path.name:12s}  {W}x{H}  {len(seg.masks):5d}  {g.chosen.mask:6d}  {g.length:9.2f}  "
               f"({p[0]:6.3f} {p[1]:6.3f} {p[2]:5.3f})    {np.degrees(g.chosen.yaw):8.1f}  {t1 - t0:5.2f}  {t2 - t1:7.3f}"
               f"  {below_mm}  {'yes' if ok else 'NO'}")
    summary = {"images": len(images), "grasps": done, "on_top": passed, "jaw_length_m": jaw,
               "cable_diameter_m": grasp_config.cable_diameter}
    artifacts.write_bytes_atomic(out / "depth_folder.json",
                                 json.dumps({"summary": summary, "rows": rows}, indent=1).encode())
    yield (f"all  {done}/{len(images)} images with a grasp, {passed}/{len(images)} on top (the surface at p_g "
           f"within {1000 * grasp_config.cable_diameter:.0f} mm of the highest within {1000 * jaw:.0f} mm); "
           f"overlays in {out}")


def grasp_on_top(frame, position: np.ndarray, radius: float, diameter: float) -> float | None:
    """How far (m) the top of what lies at a grasp position is below the highest seen surface
    within ``radius`` of it in the world's XY plane; None where nothing is seen at the position.

    The top at the position is the highest seen surface within one cable radius of it (the
    skeleton may lie a pixel or two off the cable's top, or over a depth hole); the highest
    surface around it is the 99th percentile of the heights there, so that a stray pixel does
    not decide. A check on sight alone: a grasp under a cable crossing the position reads that
    cable's top (select-grasp's own tests refuse such grasps)."""
    from dlo.geometry import pixel_points

    pts = pixel_points(frame.depth, frame.intrinsics, np.asarray(frame.T_world_camera, float))
    dxy = np.hypot(pts[..., 0] - position[0], pts[..., 1] - position[1])
    seen = np.isfinite(pts[..., 2])
    at, around = pts[..., 2][seen & (dxy <= diameter / 2)], pts[..., 2][seen & (dxy <= radius)]
    if not len(at):
        return None
    return float(max(0.0, np.percentile(around, 99) - at.max()))


PAPER_TABLE_I = [  # bin, DLOs, successful picks, errors, entanglements detected, success rate % (Table I)
    (1, 31, 27, 4, 7, 87.1), (2, 31, 28, 3, 6, 90.3), (3, 31, 28, 3, 4, 90.3), (4, 31, 28, 3, 5, 90.3),
    (5, 31, 28, 3, 7, 90.3),
]


def _classify(log, truth) -> str:
    """A pick's result as the paper counts it (Sec. IV-A), from the robot's log and the truth."""
    if log.outcome == "nothing-grasped":
        return "missed"  # jaws closed on nothing
    if log.outcome == "blocked":
        return "arm blocked"
    if log.outcome == "dropped" or not truth.placed:
        return "dropped"
    if len(truth.placed) > 1:
        return "several cables"
    return "success"


def _avoiding(grasp, missed: list, radius: float = 0.02):
    """The grasp, or its best alternative at least ``radius`` from every position where a pick
    already closed on nothing; None when none is left."""
    import dataclasses

    for pose in [grasp.chosen] + list(grasp.alternatives):
        if all(np.linalg.norm(np.asarray(pose.position) - m) >= radius for m in missed):
            if pose is grasp.chosen:
                return grasp
            from dlo.stages.select_grasp import grasp_frame

            return dataclasses.replace(grasp, chosen=pose, T_world_grasp=grasp_frame(
                np.asarray(pose.position), pose.yaw).round(12).tolist())
    return None


def bin_picking(bins: int, cables: int, seed: int, out: Path | None, pick_config, progress: Callable[[str], None],
                bar: Callable[[int, int, str], None], jobs: int = 1) -> Iterator[str]:
    """The paper's bin-picking experiment (Sec. IV-A, Table I) on seeded simulated bins: capture,
    segment, select-grasp, pick and place, until the bin is empty or no grasp pose is found twice
    in a row. Each pick is saved (world before, grasp, log, truth) and can be re-run alone.
    Bins are independent (bin b is seeded seed + b): with ``jobs`` > 1 they run side by side in
    processes, with the same table; the progress bar is then a line per finished bin."""
    rows, picks = [], []
    if jobs > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(jobs) as pool:
            futures = [pool.submit(_one_bin, b, bins, seed + b, cables, out, pick_config, _quiet, _quiet)
                       for b in range(bins)]
            for f in futures:
                row, bin_picks = f.result()
                rows.append(row)
                picks += bin_picks
                yield _bin_line(row)
    else:
        for b in range(bins):
            row, bin_picks = _one_bin(b, bins, seed + b, cables, out, pick_config, progress, bar)
            rows.append(row)
            picks += bin_picks
            yield _bin_line(row)
    yield from _bin_picking_summary(rows, picks, out)


def _quiet(*_args) -> None:
    """No progress from a bin running in another process (its row is printed when it ends)."""


def _bin_line(r: dict) -> str:
    return (f"{r['bin']:3d}  {r['dlos']:6d}  {r['successful_picks']:10d}  {r['errors']:6d}  "
            f"{r['entanglements_detected']:13d}  {100 * r['success_rate']:7.1f}   "
            f"({', '.join(f'{n} {k}' for k, n in sorted(r['results'].items()))}; {r['left_in_bin']} left; "
            + (f"{r['lost']} lost out of the bin; " if r["lost"] else "") + f"{r['wall_s']:.0f} s)")


def _one_bin(b: int, bins: int, s: int, cables: int, out: Path | None, pick_config, progress,
             bar) -> tuple[dict, list[dict]]:
    """Bin b (seed s) picked until empty: its Table I row and the record of every pick."""
    import dataclasses

    from dlo import artifacts
    from dlo.artifacts import Provenance
    from dlo.errors import ActionError, DloError
    from dlo.params import SegmentConfig, SelectGraspConfig
    from dlo.stages.capture import CaptureConfig, capture
    from dlo.stages.new_bin import NewBinConfig, new_bin
    from dlo.stages.pick import pick
    from dlo.stages.segment import segment_frame
    from dlo.stages.select_grasp import select_grasp

    picks = []
    progress(f"bin {b + 1}/{bins} (seed {s}): settling {cables} cables")
    t_bin = time.perf_counter()
    world = new_bin(NewBinConfig(cables=cables, seed=s))
    attempts = successes = detected = no_grasp = 0
    missed: list[np.ndarray] = []
    counts: dict[str, int] = {}
    attempt = 0
    while _in_bin(world) and attempt < 2 * cables:
        attempt += 1
        prov = Provenance(stage="experiment bin-picking", seed=s)
        world_doc = artifacts.save(world, out / f"bin{s}" / f"pick{attempt:02d}.world", prov) if out else None
        cap = capture(world, "top", CaptureConfig(seed=s * 1000 + attempt),
                      artifacts.content_hash(world_doc) if world_doc else None)
        f = cap.frame
        grasp = None
        try:
            seg = segment_frame(f, SegmentConfig())
            if len(seg.masks):
                grasp = select_grasp(seg, f, SelectGraspConfig())
        except DloError:  # no prompt, no mask or no grasp pose in this look: the protocol looks again
            grasp = None
        if grasp is None:
            no_grasp += 1
            if no_grasp >= pick_config.max_grasp_attempts:
                attempts += 1
                counts["no grasp pose"] = counts.get("no grasp pose", 0) + 1
                break
            continue
        no_grasp = 0
        # where a pick closed on nothing or the arm was blocked, the next one takes the best
        # alternative elsewhere
        grasp = _avoiding(grasp, missed)
        if grasp is None:
            attempts += 1
            counts["no grasp pose"] = counts.get("no grasp pose", 0) + 1
            break
        world_hash = artifacts.content_hash(world_doc) if world_doc else "unsaved"
        grasp = dataclasses.replace(grasp, world_hash=world_hash if world_doc else None)
        cfg = dataclasses.replace(pick_config, end="place", seed=s * 1000 + attempt)
        try:
            new_world, log, truth = pick(world, grasp, cfg, world_hash)
        except ActionError as e:
            attempts += 1
            counts["unreachable"] = counts.get("unreachable", 0) + 1
            progress(f"bin {b + 1} pick {attempt}: {e}")
            world = dataclasses.replace(world)  # unchanged
            continue
        attempts += 1
        result = _classify(log, truth)
        if result in ("missed", "arm blocked"):
            missed.append(np.asarray(grasp.chosen.position))
        counts[result] = counts.get(result, 0) + 1
        successes += result == "success"
        loads = [t.load for t in log.transitions if t.load is not None]
        first_detected = bool(loads) and loads[0] > log.threshold
        detected += first_detected
        truly = bool(truth.raised) and len(truth.raised[0]) > 1
        picks.append({"seed": s, "attempt": attempt, "outcome": log.outcome, "result": result,
                      "placed": truth.placed, "raised_first": truth.raised[0] if truth.raised else [],
                      "loads": loads, "detected": first_detected, "entangled": truly,
                      "disentangle_attempts": log.disentangle_attempts, "sim_steps": log.sim_steps})
        if out:
            artifacts.save(grasp, out / f"bin{s}" / f"pick{attempt:02d}.grasp", prov)
            artifacts.save(log, out / f"bin{s}" / f"pick{attempt:02d}.log", prov)
            artifacts.save(truth, out / f"bin{s}" / f"pick{attempt:02d}.truth", prov)
        world = new_world
        bar(len(world.removed), cables, f"bin {b + 1}/{bins}: pick {attempt} {result}"
            + (f" ({len(truth.placed)} cables)" if len(truth.placed) > 1 else ""))
    rate = successes / attempts if attempts else 0.0
    left = len(_in_bin(world))
    row = {"bin": b + 1, "seed": s, "dlos": cables, "successful_picks": successes,
           "errors": attempts - successes, "entanglements_detected": detected, "success_rate": rate,
           "attempts": attempts, "left_in_bin": left,
           # out of the bin after a pick had ended (slid over the wall, thrown out), never placed
           "lost": cables - len(world.removed) - left, "results": counts,
           "wall_s": round(time.perf_counter() - t_bin, 1)}
    return row, picks


def _in_bin(world) -> list[int]:
    """The cables still in the bin: not placed on the table, not out of the bin."""
    from dlo.model.cable import world_centrelines
    from dlo.sim.truth import out_of_bin

    out = set(out_of_bin(world.bin, world_centrelines(world))) | set(world.removed)
    return [i for i in range(len(world.cables)) if i not in out]


def _bin_picking_summary(rows: list[dict], picks: list[dict], out: Path | None) -> Iterator[str]:
    from dlo import artifacts

    attempts = sum(r["attempts"] for r in rows)
    successes = sum(r["successful_picks"] for r in rows)
    tp = sum(p["detected"] and p["entangled"] for p in picks)
    fp = sum(p["detected"] and not p["entangled"] for p in picks)
    fn = sum(not p["detected"] and p["entangled"] for p in picks)
    summary = {
        "attempts": attempts, "successful_picks": successes, "success_rate": successes / attempts if attempts else 0.0,
        "entanglements_detected": sum(r["entanglements_detected"] for r in rows),
        "entanglements_true": sum(p["entangled"] for p in picks),
        "detection_precision": tp / (tp + fp) if tp + fp else None,
        "detection_recall": tp / (tp + fn) if tp + fn else None,
        "results": {k: sum(r["results"].get(k, 0) for r in rows) for k in sorted({k for r in rows for k in r["results"]})},
    }
    paper = sum(x[2] for x in PAPER_TABLE_I) / sum(x[1] for x in PAPER_TABLE_I)
    yield (f"all  {successes}/{attempts} successful picks ({100 * summary['success_rate']:.1f} %, paper "
           f"{100 * paper:.1f} %, target 90 %); entanglements detected {summary['entanglements_detected']} "
           f"(paper 29), truly entangled {summary['entanglements_true']}, detection precision "
           f"{_pct(summary['detection_precision'])} recall {_pct(summary['detection_recall'])}; "
           f"results {summary['results']}")
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        artifacts.write_bytes_atomic(out / "table1.json", json.dumps(
            {"summary": summary, "bins": rows, "picks": picks, "paper": PAPER_TABLE_I}, indent=1).encode())
        md = ["| Bin | Number of DLOs | Successful picks | Errors | Entanglements detected | Success rate [%] | paper |",
              "| --- | --- | --- | --- | --- | --- | --- |"]
        for r, p in zip(rows, PAPER_TABLE_I + [None] * len(rows)):
            md.append(f"| {r['bin']} | {r['dlos']} | {r['successful_picks']} | {r['errors']} | "
                      f"{r['entanglements_detected']} | {100 * r['success_rate']:.1f} | "
                      + (f"{p[2]} / {p[3]} / {p[4]} / {p[5]}" if p else "") + " |")
        artifacts.write_bytes_atomic(out / "table1.md", ("\n".join(md) + "\n").encode())


def _pct(x) -> str:
    return "n/a" if x is None else f"{100 * x:.0f} %"
