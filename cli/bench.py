"""`dlo bench sim`: the simulated cell's speed, printed (DESIGN.md: targets live in benchmarks)."""

from __future__ import annotations

import time
from collections.abc import Iterator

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

    from dlo.params import CorrectConfig, ReconstructConfig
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
    from dlo.params import CorrectConfig, ReconstructConfig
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
