"""Collision-free joint paths with OMPL (2.x, nanobind bindings), checked on a PlanningScene.

The state space is the arm's joint box; a state is valid when the scene reports no contact;
motions are checked every ``resolution`` rad of joint-space distance (OMPL's discrete motion
validator takes a fraction of the space's extent, ~13 rad for a 7-joint arm: its default 1 %
stepped 0.13 rad between checks, and a path through a finger's width of the bench passed).
RRTConnect by default; any geometric planner OMPL ships can be named. The solution is simplified
(shortcutting, B-spline smoothing) and its cost is the joint-space path length (rad). OMPL's
sampler takes one seed per process (the first plan's): a command plans reproducibly, plans
later in the same process draw on.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dlo.errors import InputError

_SEEDED = False
PLANNERS = ("RRTConnect", "RRT", "RRTstar", "PRM", "BITstar", "AORRTC", "KPIECE1")
START_SLACK = 0.02  # rad: a start this far beyond a joint limit is searched from the limit


@dataclass
class PathResult:
    path: list[np.ndarray] | None
    planner: str
    solve_s: float
    simplify_s: float
    checks: int
    cost: float = np.inf  # joint-space length, rad
    states: int = 0
    status: str = ""
    extra: dict = field(default_factory=dict)


def path_cost(path) -> float:
    return float(sum(np.linalg.norm(np.asarray(b) - np.asarray(a)) for a, b in zip(path[:-1], path[1:])))


def segment_free(scene, a, b, step: float = 0.01) -> bool:
    """The straight joint segment a -> b, checked every ``step`` rad on the largest joint."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    n = max(1, int(np.ceil(np.abs(b - a).max() / step)))
    return not any(scene.collides(a + (b - a) * k / n) for k in range(1, n + 1))


def plan(scene, q_start, q_goal, *, planner: str = "RRTConnect", time_limit: float = 1.0,
         resolution: float = 0.01, seed: int = 0) -> PathResult:
    import time

    from ompl import base as ob, geometric as og, util as ou

    if planner not in PLANNERS:
        raise InputError(f"unknown planner {planner!r}; one of {', '.join(PLANNERS)}")
    global _SEEDED
    ou.setLogLevel(ou.LogLevel.LOG_WARN)
    if not _SEEDED:  # OMPL takes one seed per process, before its first sample
        ou.RNG.setSeed(int(seed) + 1)
        _SEEDED = True
    n = scene.model.nq
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for i in range(n):
        bounds.setLow(i, float(scene.lower[i]))
        bounds.setHigh(i, float(scene.upper[i]))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    checks0 = scene.stats.checks

    def valid(state) -> bool:
        return not scene.collides([state[i] for i in range(n)])

    ss.setStateValidityChecker(valid)
    ss.getSpaceInformation().setStateValidityCheckingResolution(resolution / space.getMaximumExtent())
    # a simulated (or real) arm settles a hair beyond a joint limit, and OMPL refuses such a start
    # ("invalid bounds": an assembly experiment's run 3, the carrier stranded before clip 2): the
    # search starts inside the bounds, the path from where the arm stands
    q_start = np.asarray(q_start, float)
    inside = np.clip(q_start, scene.lower, scene.upper)
    beyond = float(np.abs(inside - q_start).max())
    if beyond > START_SLACK:
        return PathResult(None, planner, 0.0, 0.0, 0, status=f"the start lies {beyond:.3f} rad beyond a joint limit")
    start, goal = space.allocState(), space.allocState()
    for i in range(n):
        start[i], goal[i] = float(inside[i]), float(q_goal[i])
    ss.setStartAndGoalStates(start, goal)
    ss.setPlanner(getattr(og, planner)(ss.getSpaceInformation()))
    t0 = time.perf_counter()
    status = ss.solve(time_limit)
    t1 = time.perf_counter()
    if not ss.haveExactSolutionPath():
        return PathResult(None, planner, t1 - t0, 0.0, scene.stats.checks - checks0, status=str(status))
    ss.simplifySolution()
    t2 = time.perf_counter()
    p = ss.getSolutionPath()
    path = [np.array([p.getState(k)[i] for i in range(n)]) for k in range(p.getStateCount())]
    path[0] = q_start
    return PathResult(path, planner, t1 - t0, t2 - t1, scene.stats.checks - checks0, path_cost(path),
                      len(path), str(status))


def plan_within(scene, q_start, q_goal, time_limits, *, planner: str = "RRTConnect", resolution: float = 0.01,
                seed: int = 0) -> PathResult:
    """``plan`` with each of ``time_limits`` in turn until one finds a path: a sampling planner
    that found nothing in a short budget often finds a way in a longer one (its samples differ from
    run to run). The result of the last try; ``extra['tries']`` counts them."""
    result = None
    for k, limit in enumerate(time_limits, 1):
        result = plan(scene, q_start, q_goal, planner=planner, time_limit=limit, resolution=resolution, seed=seed)
        result.extra["tries"] = k
        if result.path is not None or "joint limit" in result.status:
            break
    if result is None:
        raise ValueError("plan_within needs at least one time limit")
    return result


def timed(path: list[np.ndarray], max_speed: float) -> np.ndarray:
    """Arrival time of each waypoint, s: each leg takes its largest joint move over ``max_speed``
    (rad/s), as the simulated arm's cosine-profile legs do (dlo/sim/robot.py, ``follow``)."""
    t = [0.0]
    for a, b in zip(path[:-1], path[1:]):
        t.append(t[-1] + float(np.abs(np.asarray(b) - np.asarray(a)).max()) / max_speed)
    return np.array(t)
