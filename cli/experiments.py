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
    from stages.capture import CaptureConfig, capture
    from stages.new_bin import NewBinConfig, new_bin
    from stages.segment import segment

    rows, scenes = [], []
    yield "scene  seed  masks  pure(>=0.9)  mean_iou  top_hit  best_top_iou  segment_s"
    for b in range(bins):
        s = seed + b
        progress(f"bin {b + 1}/{bins} (seed {s}): settling {cables} cables")
        world = new_bin(NewBinConfig(cables=cables, seed=s))
        cap = capture(world, "top", CaptureConfig(seed=s))
        f = cap.frame
        t0 = time.perf_counter()
        seg = segment(f.rgb, f.depth, f.intrinsics, segment_config, f.workspace)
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
        (out / "segment_experiment.json").write_text(json.dumps({"summary": total, "scenes": scenes}, indent=1))


def segment_on_dataset(folder: Path, segment_config, limit: int | None,
                       progress: Callable[[str], None]) -> Iterator[str]:
    """RGB-only segmentation of a dataset with per-cable masks (NNNNN.jpg + NNNNN_mask_K.png),
    scored by Hungarian-matched IoU per true cable."""
    import re

    import cv2

    from dlo.errors import DloError, InputError
    from dlo.geometry import Intrinsics
    from dlo.perception.evaluate import hungarian_iou
    from stages.segment import segment

    images = sorted(p for p in folder.glob("*.jpg") if re.fullmatch(r"\d+", p.stem))
    if not images:
        raise InputError(f"{folder}: no NNNNN.jpg images")
    images = images[:limit] if limit else images
    per_cable, times = [], []
    yield "scene   cables  masks  matched_iou(mean)  segment_s"
    for k, path in enumerate(images):
        bgr = cv2.imread(str(path))
        if bgr is None:
            raise InputError(f"{path}: cannot read the image")
        rgb = np.ascontiguousarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
        truth = []
        for m in sorted(folder.glob(f"{path.stem}_mask_*.png")):
            if m.stem.endswith("_all"):
                continue
            t = cv2.imread(str(m), cv2.IMREAD_GRAYSCALE)
            truth.append(t > 127)
        t0 = time.perf_counter()
        try:
            seg = segment(rgb, None, Intrinsics.centred(rgb.shape[1], rgb.shape[0]), segment_config)
            masks = seg.masks
        except DloError as e:  # a scene the segmenter cannot handle scores zero, and says why
            progress(f"{path.name}: {e}")
            masks = np.zeros((0, *rgb.shape[:2]), bool)
        times.append(time.perf_counter() - t0)
        ious, mean = hungarian_iou(masks, np.array(truth))
        per_cable.extend(ious.tolist())
        yield f"{path.stem}  {len(truth):6d}  {len(masks):5d}  {mean:17.2f}  {times[-1]:9.3f}"
    yield (f"all     {len(images)} scenes, {len(per_cable)} cables: mean matched IoU per cable "
           f"{np.mean(per_cable):.3f}, {np.mean(times):.3f} s/frame")


def bench_segment(scenes_dir: Path, repeats: int, with_sam2: bool) -> Iterator[str]:
    """Time per frame of each backend: 640 x 480 and the top camera's native 1280 x 960, N = 20;
    growth with N and with the number of cables (the fixture bins)."""
    import dataclasses

    import cv2

    from dlo import artifacts
    from dlo.params import SegmentConfig
    from dlo.perception.sam2_backend import Sam2Config
    from dlo.schema import Frame
    from stages.segment import segment

    def timed(frame_rgb, depth, intrinsics, cfg, workspace):
        best = np.inf
        for _ in range(repeats):
            t0 = time.perf_counter()
            segment(frame_rgb, depth, intrinsics, cfg, workspace)
            best = min(best, time.perf_counter() - t0)
        return best

    frames = {name: artifacts.load(Frame, scenes_dir / name / "top") for name in ("small", "medium", "paper")}
    paper = frames["paper"]
    native_rgb = cv2.resize(paper.rgb, (1280, 960), interpolation=cv2.INTER_LINEAR)
    native_depth = cv2.resize(paper.depth, (1280, 960), interpolation=cv2.INTER_NEAREST)
    native_ws = (np.asarray(paper.workspace) * 2).tolist()
    K = paper.intrinsics
    native_k = dataclasses.replace(K, width=2 * K.width, height=2 * K.height, fx=2 * K.fx, fy=2 * K.fy,
                                   cx=2 * K.cx + 0.5, cy=2 * K.cy + 0.5)
    backends = [("embedded", SegmentConfig())]
    if with_sam2:
        backends.append(("sam2 (cpu, hiera-tiny)", SegmentConfig(
            backend="sam2", sam2=Sam2Config(random_weights=True, device="cpu"))))
    yield "backend                 case                          s/frame (best of %d)" % repeats
    for name, cfg in backends:
        rows = [("640x480, N=20, 31 cables", paper.rgb, paper.depth, K, paper.workspace, cfg),
                ("1280x960, N=20, 31 cables", native_rgb, native_depth, native_k, native_ws, cfg)]
        for n in (10, 40):
            rows.append((f"640x480, N={n}, 31 cables", paper.rgb, paper.depth, K, paper.workspace,
                         dataclasses.replace(cfg, n_prompts=n)))
        for scene, cables in (("small", 6), ("medium", 12)):
            f = frames[scene]
            rows.append((f"640x480, N=20, {cables} cables", f.rgb, f.depth, f.intrinsics, f.workspace, cfg))
        for label, rgb, depth, intrinsics, ws, c in rows:
            yield f"{name:22s}  {label:28s}  {timed(rgb, depth, intrinsics, c, ws):8.3f}"
