"""`dlo experiment handover`: the paper's handover experiment (Sec. IV-B, Fig. 4c) in the simulated cell.

Four configurations (the UR10e's TCP position x where its jaws hold the cable), eight trials each
with L_g from 8 to 15 cm. Every trial is one held cable, seen once by the inclined camera and the
UR's ViTac finger, and handed over twice from that same state:

* **without correction**: the co-grasp planned on the raw visual shape, the first grasp stands;
* **with correction**: planned on the tactile-corrected shape, ViTac re-grasps (up to 3) while the
  measured gap exceeds 0.93 cm.

A handover succeeds when the true gap (the Panda's TCP to the cable's axis, from the simulator)
after its last grasp is below 0.93 cm and the cable is between the jaws; the ViTac's own reading
of the gap is reported beside it. Every executed motion is checked on the simulator's contacts.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from dlo.control.vitac_grasp import HANDOVER_GAP as SUCCESS_GAP, VitacGraspConfig
from dlo.errors import DloError
from dlo.perception.correct import CorrectConfig
from dlo.perception.held import ReconstructConfig
from dlo.planning.cograsp import L_G_RANGE
from dlo.stages.capture import CaptureConfig, capture
from dlo.stages.capture_tactile import TactileCaptureConfig, capture_tactile
from dlo.stages.correct import correct
from dlo.stages.handover import HandoverConfig, handover
from dlo.stages.new_held import NewHeldConfig, new_held
from dlo.stages.plan_handover import PlanHandoverConfig, plan_handover
from dlo.stages.reconstruct import reconstruct

PAPER = {"success_without": 0.065, "success_with": 0.8125, "mean_gap_reduction_cm": 1.54, "trials": 32}


def l_g_values(trials: int) -> tuple[float, ...]:
    """``trials`` offsets L_g spread evenly over the paper's range (one trial: the planner's default)."""
    if trials == 1:
        return (PlanHandoverConfig().l_g,)
    return tuple(round(float(v), 4) for v in np.linspace(*L_G_RANGE, trials))


@dataclasses.dataclass
class HandoverExperimentConfig:
    # (UR TCP position in the handover area, where its jaws hold the cable: fraction of its length)
    configurations: tuple = (((0.80, -0.60, 0.55), 0.70), ((0.80, -0.60, 0.55), 0.80),
                             ((0.85, -0.55, 0.50), 0.70), ((0.85, -0.55, 0.50), 0.80))
    l_gs: tuple = l_g_values(8)
    seed: int = 0


def run(cfg: HandoverExperimentConfig, out: Path | None, progress_bar=lambda done, total, text: None) -> list[str]:
    """``progress_bar(done, total, text)``: called as the trials finish."""

    rows = []
    total = 2 * len(cfg.configurations) * len(cfg.l_gs)
    t_start = time.perf_counter()
    done = 0
    for c, (tcp, grasp_at) in enumerate(cfg.configurations):
        for t, l_g in enumerate(cfg.l_gs):
            seed = cfg.seed + c * len(cfg.l_gs) + t
            base = {"configuration": c, "trial": t, "seed": seed, "l_g": l_g, "tcp": list(tcp), "grasp_at": grasp_at}
            try:
                world = new_held(NewHeldConfig(seed=seed, tcp=tuple(tcp), grasp_at=grasp_at))
                frame = capture(world, "inclined", CaptureConfig(seed=seed)).frame
                tf, _ = capture_tactile(world, "ur10e", TactileCaptureConfig(seed=seed))
                raw = reconstruct(frame, tf, ReconstructConfig()).shape
                shapes = {"without": raw, "with": correct(raw, tf, CorrectConfig())}
            except DloError as e:
                for mode in ("without", "with"):
                    rows.append({**base, "mode": mode, "failure": f"perception: {e}"})
                done += 2
                continue
            for mode, shape in shapes.items():
                progress_bar(done, total, f"configuration {c + 1}, L_g {100 * l_g:.0f} cm, {mode} correction")
                done += 1
                row = {**base, "mode": mode}
                rows.append(row)
                try:
                    plan = plan_handover(world, shape, PlanHandoverConfig(l_g=l_g, seed=seed))
                    handing = HandoverConfig(grasp=VitacGraspConfig(correction=mode == "with"), seed=seed)
                    _, log, truth = handover(world, plan, handing)
                except DloError as e:
                    row["failure"] = str(e)
                    continue
                row.update({
                    "planning_s": plan.planning_s, "plan_cost": plan.cost, "outcome": log.outcome,
                    "grasps": len(log.tries), "vitac_gaps_mm": [None if x.gap is None else 1000 * x.gap for x in log.tries],
                    "true_gaps_mm": [1000 * g for g in truth.gaps], "gap_mm": 1000 * truth.gaps[-1],
                    "end_gap_mm": 1000 * truth.gap, "held_at_end": truth.held,
                    "collisions": [c_["robot"] + "/" + c_["link"] + " - " + c_["other"] + " (" + c_["phase"] + ")"
                                   for c_ in truth.collisions],
                })
                row["success"] = log.outcome not in ("missed",) and row["gap_mm"] < 1000 * SUCCESS_GAP
    progress_bar(total, total, f"done in {time.perf_counter() - t_start:.0f} s")
    summary = summarise(rows)
    lines = report(summary)
    if out is not None:
        from dlo.artifacts import write_bytes_atomic
        from dlo.viz import save_png

        out.mkdir(parents=True, exist_ok=True)
        save_png(out / "fig4c_gaps.png", gap_plot(rows, len(cfg.l_gs)))
        write_bytes_atomic(out / "handover.json", json.dumps({"summary": summary, "paper": PAPER, "config":
                                                              dataclasses.asdict(cfg), "handovers": rows},
                                                             indent=1).encode())
        write_bytes_atomic(out / "handover.md", ("\n".join(lines) + "\n").encode())
        lines.append(f"written: {out}/handover.json, handover.md, fig4c_gaps.png")
    return lines


def summarise(rows: list[dict]) -> dict:
    out: dict = {}
    for mode in ("without", "with"):
        rs = [r for r in rows if r["mode"] == mode]
        executed = [r for r in rs if "gap_mm" in r]
        gaps = [r["gap_mm"] for r in executed]
        out[mode] = {
            "handovers": len(rs), "executed": len(executed),
            "succeeded": sum(bool(r.get("success")) for r in rs),
            "success_rate": sum(bool(r.get("success")) for r in rs) / len(rs) if rs else None,
            "mean_gap_mm": float(np.mean(gaps)) if gaps else None,
            "median_gap_mm": float(np.median(gaps)) if gaps else None,
            "max_gap_mm": float(np.max(gaps)) if gaps else None,
            "regrasps": sum(r["grasps"] - 1 for r in executed),
            "outcomes": {o: sum(r.get("outcome") == o for r in executed) for o in sorted({r["outcome"] for r in executed})},
            "failures": sorted({r["failure"] for r in rs if "failure" in r}),
            "collisions": sum(len(r["collisions"]) for r in executed),
            "colliding_handovers": sum(bool(r["collisions"]) for r in executed),
            "held_at_end": sum(bool(r["held_at_end"]) for r in executed),
            "mean_end_gap_mm": float(np.mean([r["end_gap_mm"] for r in executed])) if executed else None,
            "planning_median_s": float(np.median([r["planning_s"] for r in executed])) if executed else None,
        }
    paired = [(a["gap_mm"], b["gap_mm"]) for a, b in zip([r for r in rows if r["mode"] == "without"],
                                                          [r for r in rows if r["mode"] == "with"])
              if "gap_mm" in a and "gap_mm" in b]
    out["mean_gap_reduction_mm"] = float(np.mean([a - b for a, b in paired])) if paired else None
    out["paired_trials"] = len(paired)
    return out


def report(s: dict) -> list[str]:
    def f(v, fmt="{:.1f}"):
        return "-" if v is None else fmt.format(v)

    w, c = s["without"], s["with"]
    pct = (lambda v: f(None if v is None else 100 * v))
    lines = [
        "| quantity | without correction | with correction | paper (without / with) |",
        "| --- | --- | --- | --- |",
        f"| handovers succeeded (gap < 0.93 cm) | {w['succeeded']} of {w['handovers']} ({pct(w['success_rate'])} %) "
        f"| {c['succeeded']} of {c['handovers']} ({pct(c['success_rate'])} %) | 6.5 % / 81.25 % of 32 |",
        f"| gap after the last grasp, mean / median / max | {f(w['mean_gap_mm'])} / {f(w['median_gap_mm'])} / "
        f"{f(w['max_gap_mm'])} mm | {f(c['mean_gap_mm'])} / {f(c['median_gap_mm'])} / {f(c['max_gap_mm'])} mm "
        "| Fig. 4c |",
        f"| mean gap reduction by the correction | {f(s['mean_gap_reduction_mm'])} mm over {s['paired_trials']} "
        "trials | | 15.4 mm |",
        f"| re-grasps | {w['regrasps']} | {c['regrasps']} | up to 3 per trial |",
        f"| outcomes | {_counts(w['outcomes'])} | {_counts(c['outcomes'])} | |",
        f"| executed motions with a collision (simulator contacts) | {w['colliding_handovers']} | "
        f"{c['colliding_handovers']} | not measured |",
        f"| cable still in the Panda's hand after the UR let go | {w['held_at_end']} of {w['executed']} | "
        f"{c['held_at_end']} of {c['executed']} | not measured |",
        f"| gap after the UR let go, mean | {f(w['mean_end_gap_mm'])} mm | {f(c['mean_end_gap_mm'])} mm "
        "| not measured |",
        f"| planning time, median | {f(w['planning_median_s'], '{:.2f}')} s | {f(c['planning_median_s'], '{:.2f}')} s "
        "| not given |",
    ]
    for mode, m in (("without", w), ("with", c)):
        for reason in m["failures"]:
            lines.append(f"| not executed ({mode} correction): {reason} | | | |")
    return lines


def _counts(d: dict) -> str:
    return ", ".join(f"{k} {v}" for k, v in d.items()) or "-"


def gap_plot(rows: list[dict], per_configuration: int) -> np.ndarray:
    """Fig. 4c: the gap of every trial, crosses without correction, circles with, the 0.93 cm line."""
    import cv2

    W, H, left, right, top, bottom = 960, 420, 70, 20, 30, 60
    img = np.full((H, W, 3), 255, np.uint8)
    trials = sorted({(r["configuration"], r["trial"]) for r in rows})
    top_cm = max([3.0] + [r["gap_mm"] / 10 * 1.1 for r in rows if "gap_mm" in r])

    def xy(i, gap_cm):
        x = left + (i + 0.5) * (W - left - right) / max(len(trials), 1)
        y = H - bottom - min(gap_cm, top_cm) / top_cm * (H - top - bottom)
        return int(round(x)), int(round(y))

    cv2.line(img, (left, H - bottom), (W - right, H - bottom), (0, 0, 0), 1)
    cv2.line(img, (left, top), (left, H - bottom), (0, 0, 0), 1)
    for cm in np.arange(0, top_cm + 1e-9, 0.5):
        _, y = xy(0, cm)
        cv2.line(img, (left - 4, y), (left, y), (0, 0, 0), 1)
        cv2.putText(img, f"{cm:.1f}", (left - 42, y + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    _, y = xy(0, SUCCESS_GAP * 100)
    cv2.line(img, (left, y), (W - right, y), (40, 160, 40), 2)
    for k in range(1, len(trials)):
        if trials[k][0] != trials[k - 1][0]:
            x = (xy(k - 1, 0)[0] + xy(k, 0)[0]) // 2
            cv2.line(img, (x, top), (x, H - bottom), (200, 200, 200), 1)
    index = {key: i for i, key in enumerate(trials)}
    for r in rows:
        if "gap_mm" not in r:
            continue
        x, y = xy(index[(r["configuration"], r["trial"])], r["gap_mm"] / 10)
        if r["mode"] == "without":
            cv2.drawMarker(img, (x, y), (220, 40, 40), cv2.MARKER_TILTED_CROSS, 10, 2)
        else:
            cv2.circle(img, (x, y), 5, (40, 40, 220), 2)
    cv2.putText(img, "gap, cm", (8, top - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    for c in sorted({k[0] for k in trials}):
        xs = [xy(i, 0)[0] for i, k in enumerate(trials) if k[0] == c]
        cv2.putText(img, f"configuration {c + 1}: L_g 8 -> 15 cm", (min(xs) - 8, H - bottom + 20),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    legend = "x without correction   o with correction   green line: 0.93 cm (success below)"
    cv2.putText(img, legend, (left, H - 18), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    return img
