"""`dlo experiment tracking`: the paper's tracking experiment (Sec. IV-B) in the simulated cell.

The UR10e holds a softer cable and makes random moves; after each move the inclined camera and
the ViTac finger are read, the shape is reconstructed and corrected, and both are scored against
the true centreline — what the paper could not measure. Each trial is a new cell (a new in-hand
offset, a new calibration error of the inclined camera: one per world, as one cell has one).
"""

from __future__ import annotations

import dataclasses
import json
import re
import time
from pathlib import Path

import numpy as np

from dlo.errors import DloError
from dlo.model.kinematics import top_down_tcp
from dlo.perception.correct import CorrectConfig
from dlo.perception.evaluate import centreline_error
from dlo.perception.held import ReconstructConfig
from dlo.perception.tactile import find_contact
from dlo.stages.capture import CaptureConfig, capture
from dlo.stages.capture_tactile import TactileCaptureConfig, capture_tactile
from dlo.stages.correct import correct
from dlo.stages.move import MoveConfig, move
from dlo.stages.new_held import NewHeldConfig, SOFT_BENDING_STIFFNESS, SOFT_IN_HAND_CENTRE, new_held
from dlo.stages.reconstruct import reconstruct

PAPER = {"mean_correction_cm": 2.34, "time_per_frame_s": 1.9, "trials": 10, "frames": 40}


@dataclasses.dataclass
class TrackingConfig:
    trials: int = 10
    frames: int = 40
    seed: int = 0
    box: tuple[float, float, float] = (0.08, 0.06, 0.05)  # random TCP moves: +- this around the handover pose, m
    yaw: float = 0.5  # +- rad about the world z
    tilt: float = 0.25  # +- rad about the TCP's x and y


def random_pose(rng: np.random.Generator, centre, cfg: TrackingConfig) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    p = np.asarray(centre, float) + rng.uniform(-1, 1, 3) * np.asarray(cfg.box)
    T = top_down_tcp(p, rng.uniform(-cfg.yaw, cfg.yaw))
    T[:3, :3] = T[:3, :3] @ Rotation.from_rotvec([*rng.uniform(-cfg.tilt, cfg.tilt, 2), 0.0]).as_matrix()
    return T


def run(cfg: TrackingConfig, out: Path | None, rec_cfg=None, cor_cfg=None,
        progress_bar=lambda done, total, text: None) -> list[str]:
    """``progress_bar(done, total, text)``: called as the frames are tracked."""

    rec_cfg, cor_cfg = rec_cfg or ReconstructConfig(), cor_cfg or CorrectConfig()
    rows, figures = [], {}
    total = cfg.trials * cfg.frames
    t_start = time.perf_counter()
    for trial in range(cfg.trials):
        seed = cfg.seed + trial
        held_cfg = NewHeldConfig(seed=seed)
        held_cfg = dataclasses.replace(held_cfg, in_hand_centre=SOFT_IN_HAND_CENTRE, cable=dataclasses.replace(
            held_cfg.cable, bending_stiffness=SOFT_BENDING_STIFFNESS, torsion_stiffness=SOFT_BENDING_STIFFNESS))
        world = new_held(held_cfg)
        rng = np.random.default_rng([seed, 17])
        for k in range(cfg.frames):
            done = trial * cfg.frames + k
            progress_bar(done, total, f"trial {trial + 1}, frame {k + 1}")
            row = {"trial": trial, "frame": k}
            try:
                world = move(world, "ur10e", random_pose(rng, held_cfg.tcp, cfg), MoveConfig())
                cap = capture(world, "inclined", CaptureConfig(seed=k))
                tf, tt = capture_tactile(world, "ur10e", TactileCaptureConfig(seed=k))
                t0 = time.perf_counter()
                rec = reconstruct(cap.frame, tf, rec_cfg)
                t1 = time.perf_counter()
                cor = correct(rec.shape, tf, cor_cfg)
                t2 = time.perf_counter()
            except DloError as e:
                row["failure"] = str(e)
                rows.append(row)
                continue
            truth = cap.truth.centreline_of(0)
            before = centreline_error(rec.shape.points, truth)
            after = centreline_error(cor.points, truth)
            contact = find_contact(tf.image, tf.reference, tuple(tf.gripper.vitac.sensing_area), cor_cfg.tactile)
            row.update({
                "correction_mm": 1000 * float(np.linalg.norm(cor.correction)),
                "before_mean_mm": 1000 * before["mean"], "before_max_mm": 1000 * before["max"],
                "after_mean_mm": 1000 * after["mean"], "after_max_mm": 1000 * after["max"],
                "coverage": after["coverage"], "matched_on": cor.matched_on,
                "tactile_centre_error_mm": (None if tt.contact_centre is None else
                                            1000 * float(np.linalg.norm(contact.centre - tt.contact_centre))),
                "grasp_centre_error_mm": (None if tt.axis_point is None else
                                          1000 * float(np.linalg.norm(np.asarray(cor.grasp_centre) - tt.axis_point))),
                "segment_s": rec.timings["prompts"] + rec.timings["segment"],
                "shape_s": rec.timings["shape"], "reconstruct_s": t1 - t0, "correct_s": t2 - t1,
            })
            rows.append(row)
            for name, better in (("large", lambda a, b: a > b), ("small", lambda a, b: a < b)):
                if name not in figures or better(row["correction_mm"], figures[name][0]):
                    figures[name] = (row["correction_mm"], rec.shape.points, cor.points, truth,
                                     cor.grasp_centre, f"trial {trial + 1} frame {k + 1}")
    progress_bar(total, total, f"done in {time.perf_counter() - t_start:.0f} s")
    summary = summarise(rows)
    lines = report(summary)
    if out is not None:
        from dlo.artifacts import write_bytes_atomic
        from dlo.viz import put_label, save_png, shape_views

        out.mkdir(parents=True, exist_ok=True)
        for name, (mm, raw, corrected, truth, p_c, where) in figures.items():
            img = shape_views([(truth, (255, 255, 255), "truth"), (raw, (0, 220, 0), "visual (raw)"),
                               (corrected, (255, 50, 50), "corrected")], [(p_c, (60, 120, 255))])
            put_label(img, f"{where}: correction {mm:.1f} mm", (8, img.shape[0] - 30))
            save_png(out / f"fig4_{name}_correction.png", img)
        write_bytes_atomic(out / "tracking.json", json.dumps({"summary": summary, "paper": PAPER, "config":
                                                              dataclasses.asdict(cfg), "frames": rows},
                                                             indent=1).encode())
        write_bytes_atomic(out / "tracking.md", ("\n".join(lines) + "\n").encode())
        lines.append(f"written: {out}/tracking.json, tracking.md, fig4_large_correction.png, "
                     "fig4_small_correction.png")
    return lines


def summarise(rows: list[dict]) -> dict:
    ok = [r for r in rows if "failure" not in r]
    failures: dict[str, int] = {}
    for r in rows:
        if "failure" in r:
            reason = re.sub(r"\(\d+ mm[^)]*\)", "(..)", r["failure"])  # one line per cause, not per distance
            failures[reason] = failures.get(reason, 0) + 1

    def stat(key, fn=np.mean):
        vals = [r[key] for r in ok if r.get(key) is not None]
        return float(fn(vals)) if vals else None

    return {
        "frames": len(rows), "scored": len(ok), "failures": failures,
        "mean_correction_mm": stat("correction_mm"),
        "before_mean_mm": stat("before_mean_mm"), "before_max_mm": stat("before_max_mm", np.max),
        "after_mean_mm": stat("after_mean_mm"), "after_max_mm": stat("after_max_mm", np.max),
        "improved_fraction": float(np.mean([r["after_mean_mm"] < r["before_mean_mm"] for r in ok])) if ok else None,
        "after_mean_p95_mm": stat("after_mean_mm", lambda v: np.percentile(v, 95)),
        "coverage_mean": stat("coverage"),
        "matched_on_interpolated": float(np.mean([r["matched_on"] == "interpolated" for r in ok])) if ok else None,
        "tactile_centre_error_mean_mm": stat("tactile_centre_error_mm"),
        "tactile_centre_error_max_mm": stat("tactile_centre_error_mm", np.max),
        "grasp_centre_error_mean_mm": stat("grasp_centre_error_mm"),
        "segment_median_s": stat("segment_s", np.median),
        "shape_plus_correct_median_s": (float(np.median([r["shape_s"] + r["correct_s"] for r in ok])) if ok else None),
        "total_median_s": (float(np.median([r["reconstruct_s"] + r["correct_s"] for r in ok])) if ok else None),
    }


def report(s: dict) -> list[str]:
    def f(v, fmt="{:.1f}"):
        return "-" if v is None else fmt.format(v)

    lines = [
        "| quantity | this run (simulation) | paper |",
        "| --- | --- | --- |",
        f"| frames scored | {s['scored']} of {s['frames']} | 400 (10 trials x 40) |",
        f"| mean correction | {f(s['mean_correction_mm'])} mm | 23.4 mm |",
        f"| centreline error before correction, mean / max | {f(s['before_mean_mm'])} / {f(s['before_max_mm'])} mm "
        "| not measured |",
        f"| centreline error after correction, mean / max | {f(s['after_mean_mm'])} / {f(s['after_max_mm'])} mm "
        "| not measured |",
        f"| frames improved by the correction | {f(100 * s['improved_fraction'] if s['improved_fraction'] is not None else None, '{:.1f}')} % "
        "| not measured |",
        f"| tactile centre error, mean / max | {f(s['tactile_centre_error_mean_mm'], '{:.2f}')} / "
        f"{f(s['tactile_centre_error_max_mm'], '{:.2f}')} mm | not measured |",
        f"| time per frame: segmentation / shape + correction / all | {f(1000 * s['segment_median_s'] if s['segment_median_s'] is not None else None, '{:.0f}')} / "
        f"{f(1000 * s['shape_plus_correct_median_s'] if s['shape_plus_correct_median_s'] is not None else None, '{:.0f}')} / "
        f"{f(1000 * s['total_median_s'] if s['total_median_s'] is not None else None, '{:.0f}')} ms (median) | 1.9 s |",
    ]
    for reason, n in s["failures"].items():
        lines.append(f"| failed frames: {reason} | {n} | |")
    return lines
