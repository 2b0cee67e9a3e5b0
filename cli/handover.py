"""Commands of the handover area: a held cable, its ViTac frame, reconstruct, correct, and their
scores. Registered on the `dlo` app by cli/main.py."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import typer

from dlo.backend import open_cell
from dlo.cli.common import CellOpt, ConfigOpt, ExecuteOpt, NumOpt, OutOpt, SetOpt, config_for, say
from dlo.errors import InputError


def sim_new_held(
    out: Path = OutOpt(..., "--out", kind="folder",
                       help="Output folder; the world is written to OUT/world.json + .npz."),
    seed: int = NumOpt(None, "--seed", ge=0, help="Seed of the in-hand offset."),
    config: Path = ConfigOpt,
    set_: list[str] = SetOpt,
) -> None:
    """A cell in which one robot holds one cable, settled: the UR10e in the handover area (ViTac finger on),
    or a Panda (--set robot=panda_a) as a handover leaves it."""
    from dlo.stages.new_held import NewHeldConfig, new_held
    from dlo.stages.runner import StageRun

    cfg = config_for(NewHeldConfig, config, set_, seed=seed)
    run = StageRun("sim new-held", cfg, report=say)
    world = new_held(cfg, progress=say)
    run.save(world, out / "world")
    run.report(f"new-held: a {cfg.cable.length:.2f} m cable held at {cfg.grasp_at:.2f} of its length, jaws at "
               f"{1000 * world.gripper_opening[cfg.robot]:.1f} mm ({run.elapsed():.1f} s)")


def move_cmd(
    world: Path = typer.Option(..., "--world", help="World artifact (the simulated cell, or a real one with --cell)."),
    to: tuple[float, float, float] = typer.Option(..., "--to", help="TCP position x y z, world, m."),
    yaw: float = NumOpt(0.0, "--yaw", help="Rotation of the top-down TCP about the world z, rad."),
    out: Path = OutOpt(..., "--out", help="The new world to write (OUT.json + OUT.npz)."),
    robot: str = typer.Option("ur10e", "--robot"),
    cell: Path = CellOpt,
    execute: bool = ExecuteOpt,
    config: Path = ConfigOpt,
    set_: list[str] = SetOpt,
) -> None:
    """Move the UR10e's TCP (top-down) to a pose, carrying what it holds (exit 1: out of reach)."""
    from dlo.model.kinematics import top_down_tcp
    from dlo.schema import World
    from dlo.stages.move import MoveConfig, move
    from dlo.stages.runner import StageRun

    cfg = config_for(MoveConfig, config, set_)
    run = StageRun("move", cfg, report=say)
    w = run.load("world", World, world)
    new = move(w, robot, top_down_tcp(list(to), yaw), cfg, cell=open_cell(cell, w, world, execute, say))
    run.save(new, out)
    run.report(f"move: {robot} to ({to[0]:.3f}, {to[1]:.3f}, {to[2]:.3f}) m ({run.elapsed():.1f} s)")


def capture_tactile_cmd(
    world: Path = typer.Option(..., "--world", help="World artifact (the simulated cell, or a real one with --cell)."),
    out: Path = OutOpt(..., "--out", help="Tactile frame to write (OUT.json + OUT.npz)."),
    robot: str = typer.Option("ur10e", "--robot", help="The robot whose ViTac finger to read."),
    truth: Path = OutOpt(None, "--truth", help="Also write the ground truth (true contact centre, TCP)."),
    overlay: Path = OutOpt(None, "--overlay", kind="file", help="Also write a PNG: image, reference, contact."),
    seed: int = NumOpt(None, "--seed", ge=0, help="Seed of the image and joint-reading noise."),
    cell: Path = CellOpt,
    config: Path = ConfigOpt,
    set_: list[str] = SetOpt,
) -> None:
    """Read a ViTac finger: tactile image, its no-contact reference, the TCP pose from the joints."""
    import dataclasses

    from dlo import artifacts
    from dlo.schema import World
    from dlo.stages.capture_tactile import TactileCaptureConfig, capture_tactile
    from dlo.stages.runner import StageRun
    from dlo.viz import save_tactile_overlay

    cfg = config_for(TactileCaptureConfig, config, set_, seed=seed)
    run = StageRun("capture-tactile", cfg, report=say)
    w = run.load("world", World, world)
    real = open_cell(cell, w, world, False, say)  # reading a finger moves nothing
    if real is not None and truth is not None:
        raise InputError("--truth: a real ViTac frame has no ground truth")
    frame, tr = capture_tactile(w, robot, cfg, world_hash=run.hash("world"), cell=real)
    path = run.save(frame, out)
    if real is None and truth is not None:
        run.save(dataclasses.replace(tr, frame_hash=artifacts.content_hash(path)), truth)
    run.overlay(overlay, lambda p: save_tactile_overlay(p, frame))
    if real is not None:
        where = "from the real cell"
    elif tr.contact_centre is None:
        where = "no contact"
    else:
        where = f"contact centre ({1000 * tr.contact_centre[0]:.1f}, {1000 * tr.contact_centre[1]:.1f}) mm on the gel"
    run.report(f"capture-tactile: {robot}, jaws {1000 * frame.opening:.1f} mm, {where}")


def reconstruct_cmd(
    frame: Path = typer.Option(..., "--frame", help="Frame of the inclined camera (RGB-D)."),
    tactile: Path = typer.Option(..., "--tactile", help="Tactile frame of the holding gripper: its TCP pose "
                                 "(proprioception) and geometry tell where to look."),
    out: Path = OutOpt(..., "--out", help="Held-shape artifact to write (OUT.json + OUT.npz)."),
    overlay: Path = OutOpt(None, "--overlay", kind="file", help="Also write a PNG: mask, prompts, S~ (observed green, "
                                 "bridged red)."),
    config: Path = ConfigOpt,
    set_: list[str] = SetOpt,
) -> None:
    """The held cable's shape S~ from the inclined view: segment, lift, DBSCAN, order, bridge."""
    from dlo.perception.held import ReconstructConfig
    from dlo.schema import Frame, TactileFrame
    from dlo.stages.reconstruct import reconstruct
    from dlo.stages.runner import StageRun
    from dlo.viz import held_shape_overlay, save_png

    cfg = config_for(ReconstructConfig, config, set_)
    run = StageRun("reconstruct", cfg, report=say)
    f = run.load("frame", Frame, frame)
    tf = run.load("tactile", TactileFrame, tactile)
    if f.world_hash and tf.world_hash and f.world_hash != tf.world_hash:
        raise InputError(f"{frame} and {tactile} were taken in different worlds")
    run.record("world", f.world_hash or tf.world_hash)
    result = reconstruct(f, tf, cfg, frame_hash=run.hash("frame"))
    run.save(result.shape, out)
    run.overlay(overlay, lambda p: save_png(p, held_shape_overlay(f.rgb, f.intrinsics, f.T_world_camera, result.shape,
                                                                  result.prompts, result.region)))
    s = result.shape
    run.report(f"reconstruct: {s.clusters} clusters, {len(s.points)} points ({int(s.observed.sum())} observed, "
               f"{int((~s.observed).sum())} bridged), {1000 * result.timings['total']:.0f} ms")


def correct_cmd(
    shape: Path = typer.Option(..., "--shape", help="Held shape from reconstruct."),
    tactile: Path = typer.Option(..., "--tactile", help="Tactile frame taken with it."),
    out: Path = OutOpt(..., "--out", help="Corrected held shape to write (OUT.json + OUT.npz)."),
    overlay: Path = OutOpt(None, "--overlay", kind="file", help="Also write PNGs: S~ (green) and S (red) in two views; "
                                 "OVERLAY with -tactile before its suffix: the contact."),
    config: Path = ConfigOpt,
    set_: list[str] = SetOpt,
) -> None:
    """Algorithm 2's correction: S~ translated so that its grasp point meets the tactile one."""
    import numpy as np

    from dlo.perception.correct import CorrectConfig
    from dlo.schema import HeldShape, TactileFrame
    from dlo.stages.correct import correct
    from dlo.stages.runner import StageRun
    from dlo.viz import save_correction_overlay, save_tactile_overlay

    cfg = config_for(CorrectConfig, config, set_)
    run = StageRun("correct", cfg, report=say)
    saved = run.load("shape", HeldShape, shape, provenance=True)
    s = saved.artifact
    tf = run.load("tactile", TactileFrame, tactile)
    world = saved.provenance.inputs.get("world")
    if world and tf.world_hash and tf.world_hash != world:
        raise InputError(f"{tactile} was taken in another world than the one {shape} was seen in")
    if tf.robot != s.robot:
        raise InputError(f"{tactile} is the {tf.robot}'s, but the {s.robot} holds the cable of {shape}")
    result = correct(s, tf, cfg, tactile_hash=run.hash("tactile"))
    run.save(result, out)

    def draw(path):
        save_correction_overlay(path, s, result)
        save_tactile_overlay(path.with_name(path.stem + "-tactile" + path.suffix), tf, cfg.tactile)

    run.overlay(overlay, draw)
    if not result.corrected:
        run.report("correct: no imprint on the gel: the visual shape stands, uncorrected")
        return
    run.report(f"correct: moved by {1000 * float(np.linalg.norm(result.correction)):.1f} mm (p~_c on the "
               f"{result.matched_on} part)")


def eval_held_shape_cmd(
    shape: Path = typer.Option(..., "--shape", help="Held shape (reconstruct's or correct's)."),
    truth: Path = typer.Option(..., "--truth", help="Truth of the inclined frame it was made from."),
    out: Path = OutOpt(None, "--out", kind="file", help="Also write the scores as JSON."),
) -> None:
    """Score a held shape: distance of its points to the true centreline (mean, p95, max) and coverage."""
    import json

    from dlo import artifacts
    from dlo.perception.evaluate import score_held_shape
    from dlo.schema import FrameTruth, HeldShape

    s = artifacts.load(HeldShape, shape)
    t = artifacts.load(FrameTruth, truth)
    if s.frame_hash is not None and t.frame_hash and t.frame_hash != s.frame_hash:
        raise InputError(f"{truth} is the truth of another frame than the shape's")
    r = score_held_shape(s, t)
    cable = r["cable"]
    print(f"{'corrected' if s.corrected else 'visual'} shape of cable {cable}: error mean {r['error_mean_mm']:.1f} / "
          f"p95 {r['error_p95_mm']:.1f} / max {r['error_max_mm']:.1f} mm; it covers {100 * r['coverage']:.0f} % of "
          "the cable's whole true centreline (points within 1 cm)")
    if out is not None:
        artifacts.write_bytes_atomic(out, json.dumps(r, indent=1).encode())


def plan_handover_cmd(
    world: Path = typer.Option(..., "--world", help="World artifact: the cell, its robots where they stand."),
    shape: Path = typer.Option(..., "--shape", help="The held cable's (corrected) shape."),
    out: Path = OutOpt(..., "--out", help="Handover plan to write (OUT.json + OUT.npz)."),
    overlay: Path = OutOpt(None, "--overlay", kind="file", help="Also write a PNG: the TCP's path to the co-grasp over "
                                 "the cable, two views."),
    l_g: float = NumOpt(None, "--l-g", help="Offset of the co-grasp along the cable, m (0.08-0.15)."),
    planner: str = typer.Option(None, "--planner", help="OMPL planner (default RRTConnect)."),
    time_limit: float = NumOpt(None, "--time-limit", gt=0, help="Planner time per candidate, s."),
    config: Path = ConfigOpt,
    set_: list[str] = SetOpt,
) -> None:
    """The mounting Panda's co-grasp on the held cable (Eq. 3) and a collision-free trajectory there."""
    import math

    from dlo.schema import HeldShape, World
    from dlo.stages.plan_handover import PlanHandoverConfig, plan_handover
    from dlo.stages.runner import StageRun
    from dlo.viz import save_plan_overlay

    cfg = config_for(PlanHandoverConfig, config, set_, l_g=l_g, planner=planner, time_limit=time_limit)
    run = StageRun("plan-handover", cfg, report=say)
    w = run.load("world", World, world)
    s = run.load("shape", HeldShape, shape)
    if w.backend == "sim" and w.gripper_command.get(s.robot) != 0.0:
        raise InputError(f"in {world} the {s.robot} holds no cable, but {shape} is a shape it holds "
                         "(a world after pick --end hold and move?)")
    plan = plan_handover(w, s, cfg, shape_hash=run.hash("shape"), world_hash=run.hash("world"))
    run.save(plan, out)
    run.overlay(overlay, lambda p: save_plan_overlay(p, w, s, plan))
    c = plan.candidates[plan.chosen]
    feasible = sum(x.ik == "ok" for x in plan.candidates)
    run.report(f"plan-handover: {plan.robot} co-grasp {100 * plan.l_g:.0f} cm along the cable, roll "
               f"{math.degrees(c.roll):.0f} deg, {len(plan.waypoints)} waypoints, {plan.times[-1]:.1f} s, "
               f"cost {plan.cost:.2f} rad ({plan.planner}); {feasible} of {len(plan.candidates)} candidates "
               f"reachable; planned in {plan.planning_s:.2f} s")


def handover_cmd(
    world: Path = typer.Option(..., "--world", help="World artifact: the holder has the cable."),
    plan: Path = typer.Option(..., "--plan", help="Handover plan (dlo plan-handover) on this world."),
    out: Path = OutOpt(..., "--out", kind="folder", help="Output folder: OUT/world.json + .npz and OUT/handover.json."),
    truth: Path = OutOpt(None, "--truth", help="Also write the simulator's truth (true gaps, collisions)."),
    overlay: Path = OutOpt(None, "--overlay", kind="file", help="Also write a PNG of the last ViTac image."),
    holder: str = typer.Option("ur10e", "--holder", help="The robot that holds the cable now."),
    no_correction: bool = typer.Option(False, "--no-correction", help="No re-grasp: the first grasp stands."),
    seed: int = NumOpt(None, "--seed", ge=0, help="Seed of the sensor noise."),
    cell: Path = CellOpt,
    execute: bool = ExecuteOpt,
    config: Path = ConfigOpt,
    set_: list[str] = SetOpt,
) -> None:
    """The mounting Panda takes the cable over: the planned trajectory, the grasp, ViTac re-grasps
    while the gap exceeds 0.93 cm (up to 3), then the holder lets go."""
    from dlo import artifacts
    from dlo.schema import HandoverPlan, World
    from dlo.stages.handover import HandoverConfig, handover
    from dlo.stages.runner import StageRun

    cfg = config_for(HandoverConfig, config, set_ + (["grasp.correction=false"] if no_correction else []), seed=seed)
    run = StageRun("handover", cfg, report=say)
    w = run.load("world", World, world)
    p = run.load("plan", HandoverPlan, plan)
    run.same(p.world_hash, "world", f"{plan} was planned on another world than {world}")
    real = open_cell(cell, w, world, execute, say)
    if real is not None and truth is not None:
        raise InputError("--truth: a real cell has no ground truth")
    new_world, log, true = handover(w, p, cfg, holder=holder, world_hash=run.hash("world"),
                                    plan_hash=run.hash("plan"), cell=real)
    run.save(new_world, out / "world")
    path = run.save(log, out / "handover")
    if truth is not None:
        run.save(dataclasses.replace(true, log_hash=artifacts.content_hash(path)), truth)
    if overlay is not None and log.tries and real is None:
        from dlo.sim.tactile import sense
        from dlo.viz import save_tactile_overlay

        frame, _ = sense(new_world, p.robot, cfg.grasp.sensing)
        save_tactile_overlay(overlay, frame, cfg.grasp.tactile)
    gaps = ", ".join("-" if t.gap is None else f"{1000 * t.gap:.1f}" for t in log.tries)
    line = (f"handover: {log.outcome}, {len(log.tries)} grasp(s), ViTac gaps [{gaps}] mm"
            + (f"; the {holder} let go" if log.released else ""))
    if truth is not None:
        line += (f"; true gap {1000 * true.gaps[-1]:.1f} mm at the grasp, {1000 * true.gap:.1f} mm at the end, "
                 f"{len(true.collisions)} collision(s)")
    run.report(line, written=path)
    if log.outcome != "held":
        raise typer.Exit(1)


def register(app: typer.Typer, sim_app: typer.Typer, eval_app: typer.Typer) -> None:
    sim_app.command("new-held")(sim_new_held)
    app.command("move")(move_cmd)
    app.command("capture-tactile")(capture_tactile_cmd)
    app.command("reconstruct")(reconstruct_cmd)
    app.command("correct")(correct_cmd)
    eval_app.command("held-shape")(eval_held_shape_cmd)
    app.command("plan-handover")(plan_handover_cmd)
    app.command("handover")(handover_cmd)
