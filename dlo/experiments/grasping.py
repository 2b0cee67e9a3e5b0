"""Grasp selection measured: on seeded simulated bins against the truth (`dlo experiment select-grasp`),
and on a folder of recorded depth images with an automatic on-top check (`dlo experiment depth-folder`)."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from dlo import artifacts
from dlo.artifacts import Provenance
from dlo.errors import ActionError, DloError, InputError
from dlo.geometry import pixel_points
from dlo.perception.evaluate import score_grasp
from dlo.perception.grasp import finger_rectangles
from dlo.perception.segmenter import SegmentConfig
from dlo.schema import Frame, FrameTruth
from dlo.stages.capture import CaptureConfig, capture
from dlo.stages.frame_import import frame_from_images
from dlo.stages.new_bin import NewBinConfig, new_bin
from dlo.stages.segment import segment_frame
from dlo.stages.select_grasp import select_grasp
from dlo.viz import background, grasp_overlay, save_png, segmentation_overlay


def select_grasp_on_bins(bins: int, cables: int, seed: int, frames: Path | None, out: Path | None,
                         grasp_config, progress: Callable[[str], None]) -> Iterator[str]:
    """Issue 4's acceptance run: segment + select-grasp on seeded bins, scored against the truth."""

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


def select_grasp_on_depth_images(folder: Path, out: Path, import_options: dict, segment_config, grasp_config,
                                 read_depth: Callable, progress: Callable[[str], None]) -> Iterator[str]:
    """Every depth image of a folder: import -> segment -> select-grasp, with the overlays side by
    side (segmentation | grasp) in OUT/NAME.png for a person to judge, and with no labels to score
    against, one automatic check per grasp (``grasp_on_top``): the seen surface at p_g lies within
    one cable diameter of the highest surface within a jaw length of p_g. The jaw length is the
    gripper's finger length (GripperSpec.finger_length, the 2F-85's 45 mm): as far as the fingers
    reach down past the target, whatever stands higher within it is what they would meet first.
    The rows and the counts also go to OUT/depth_folder.json."""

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

    pts = pixel_points(frame.depth, frame.intrinsics, np.asarray(frame.T_world_camera, float))
    dxy = np.hypot(pts[..., 0] - position[0], pts[..., 1] - position[1])
    seen = np.isfinite(pts[..., 2])
    at, around = pts[..., 2][seen & (dxy <= diameter / 2)], pts[..., 2][seen & (dxy <= radius)]
    if not len(at):
        return None
    return float(max(0.0, np.percentile(around, 99) - at.max()))
