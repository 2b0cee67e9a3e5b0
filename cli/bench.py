"""`dlo bench sim`: the simulated cell's speed, printed (DESIGN.md: targets live in benchmarks)."""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np


def bench_sim(sizes: list[int], seed: int, captures: int) -> Iterator[str]:
    from dlo.sim.camera import render
    from dlo.sim.cell import SimCell
    from stages.capture import CaptureConfig, capture
    from stages.new_bin import NewBinConfig, new_bin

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
