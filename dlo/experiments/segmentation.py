"""Segmentation measured: seeded simulated bins against the simulator's labels (`dlo experiment
segment`), and folders of photos with per-cable masks (`dlo eval segment --dataset`, `dlo eval labels`)."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from dlo import artifacts
from dlo.artifacts import Provenance
from dlo.errors import DloError, InputError
from dlo.geometry import Intrinsics
from dlo.images import read_grey, read_rgb, size_note
from dlo.perception.evaluate import label_offset, matched_scores, moved_label_iou, score_against_labels, summary
from dlo.stages.capture import CaptureConfig, capture
from dlo.stages.new_bin import NewBinConfig, new_bin
from dlo.stages.segment import segment, segment_frame


def segment_on_bins(bins: int, cables: int, seed: int, out: Path | None, segment_config,
                    progress: Callable[[str], None]) -> Iterator[str]:
    """Issue 3's acceptance run: seeded bins of identical orange cables, default sensor noise."""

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
