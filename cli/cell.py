"""`dlo cell`: the real cell. `check` asks every configured device for an answer; `move` and `grip`
act on a robot through the safety gate, which prints the planned motion and sends nothing
unless --execute is given. Registered on the `dlo` app by cli/main.py."""

from __future__ import annotations

from pathlib import Path

import typer

from dlo.cli.common import NumOpt, OutOpt, SetOpt, say
from dlo.errors import ActionError, InputError

app = typer.Typer(help="The real cell: device check, guarded motions (see fixtures/cells/real-example.toml).",
                  no_args_is_help=True)

CellOpt = typer.Option(..., "--cell", help="Cell config (TOML): device addresses and safety limits.")
ExecuteOpt = typer.Option(False, "--execute", help="Really send the motion. Without it the checked motion is "
                          "printed and nothing is sent.")


@app.command("check")
def check(
    cell: Path = CellOpt,
    timeout: float = NumOpt(None, "--timeout", gt=0, help="s per device (default: the config's timeout)."),
    set_: list[str] = SetOpt,
) -> None:
    """Which devices answer: one read-only request each, in parallel (exit 1 if any does not)."""
    from dlo.real.check import check_cell
    from dlo.real.config import load_cell

    cfg = load_cell(cell, set_)
    if timeout is not None and timeout <= 0:
        raise InputError("--timeout must be positive")
    statuses = check_cell(cfg, timeout)
    if not statuses:
        raise InputError(f"{cell}: the config names no device (every address is empty)")
    width = max(len(s.device) for s in statuses)
    for s in statuses:
        print(f"{s.device:<{width}}  {'answers' if s.answered else 'NO ANSWER':<9}  {s.address}  {s.detail}")
    silent = [s for s in statuses if not s.answered]
    if silent:
        raise ActionError(f"{len(silent)} of {len(statuses)} devices did not answer")
    say(f"cell check: all {len(statuses)} devices answer")


def _cell(cell: Path, world: Path, execute: bool, set_: list[str]):
    from dlo import artifacts
    from dlo.real.cell import RealCell
    from dlo.real.config import load_cell
    from dlo.real.safety import Gate
    from dlo.schema import World

    cfg = load_cell(cell, set_)
    w = artifacts.load(World, world)
    if execute:
        say(f"cell: --execute: motions are sent (speed scale {cfg.safety.speed_scale:g})")
    return RealCell(w, cfg, Gate(execute, cfg.safety, report=print))


@app.command("move")
def move(
    cell: Path = CellOpt,
    world: Path = typer.Option(..., "--world", help="World artifact: the cell's calibration (robot bases, tool)."),
    robot: str = typer.Option("ur10e", "--robot"),
    to: tuple[float, float, float] = typer.Option(None, "--to", help="TCP position x y z, world, m (top-down TCP)."),
    yaw: float = NumOpt(0.0, "--yaw", help="Rotation of the top-down TCP about the world z, rad."),
    q: str = typer.Option(None, "--q", help="Joint target instead of --to: comma-separated angles, rad."),
    speed: float = NumOpt(None, "--speed", gt=0, help="Leading joint speed asked, rad/s (scaled by "
                                "safety.speed_scale; default: the driver's)."),
    execute: bool = ExecuteOpt,
    set_: list[str] = SetOpt,
) -> None:
    """Move a robot to a TCP position or joint target: checked, printed, and sent only with --execute."""
    import numpy as np

    from dlo.model.kinematics import top_down_tcp
    from dlo.real.cell import move_tcp

    if (to is None) == (q is None):
        raise InputError("give exactly one of --to and --q")
    target = None
    if q is not None:
        try:
            target = np.array([float(v) for v in q.split(",") if v.strip()])
        except ValueError:
            raise InputError(f"--q {q!r}: expected comma-separated numbers") from None
    real = _cell(cell, world, execute, set_)
    try:
        arm = real.arm(robot)
        if target is not None:
            arm.follow([target], speed)
        else:
            move_tcp(arm, top_down_tcp(list(to), yaw), speed)
    finally:
        real.close()
    say(f"cell move: {robot}: " + ("sent" if execute else "planned only (no --execute)"))


@app.command("grip")
def grip(
    cell: Path = CellOpt,
    world: Path = typer.Option(..., "--world", help="World artifact (the gripper's geometry and force limit)."),
    robot: str = typer.Option("ur10e", "--robot"),
    opening: float = NumOpt(None, "--opening", ge=0, help="Jaw opening to drive to, m."),
    activate: bool = typer.Option(False, "--activate", help="Activate the Robotiq gripper (it opens and closes)."),
    execute: bool = ExecuteOpt,
    set_: list[str] = SetOpt,
) -> None:
    """Drive a gripper's jaws (or activate a Robotiq): checked, printed, and sent only with --execute."""
    if (opening is None) == (not activate):
        raise InputError("give exactly one of --opening and --activate")
    real = _cell(cell, world, execute, set_)
    try:
        arm = real.arm(robot)
        if activate:
            if not hasattr(arm, "activate_gripper"):
                raise InputError(f"{robot}: only the Robotiq gripper needs activating")
            arm.activate_gripper()
        else:
            reached = arm.grip(opening)
            say(f"cell grip: {robot}: jaws at {1000 * reached:.1f} mm")
    finally:
        real.close()


@app.command("world")
def world_cmd(
    cell: Path = CellOpt,
    world: Path = typer.Option(..., "--from", help="World artifact with the cell's geometry and calibration (robot "
                               "bases, cameras, bin, clips, the cables' kind): a simulated one, or a real one."),
    out: Path = OutOpt(..., "--out", help="The real cell's world to write (OUT.json + OUT.npz)."),
    set_: list[str] = SetOpt,
) -> None:
    """Record the real cell as it stands: the geometry of --from with every configured robot's joint
    angles and jaws as its controller reports them, no simulated state (the acting stages' --world)."""
    from dlo.real.cell import RealCell, calibration_world
    from dlo.real.config import load_cell
    from dlo.real.safety import Gate
    from dlo.schema import World
    from dlo.stages.runner import StageRun

    cfg = load_cell(cell, set_)
    run = StageRun("cell world", cfg, report=say)
    w = run.load("from", World, world)
    bare = calibration_world(w)
    real = RealCell(bare, cfg, Gate(False, cfg.safety, report=say))
    read, left = [], []
    with real:
        for spec in bare.robots:
            try:
                real.arm(spec.name)
            except InputError:
                left.append(spec.name)  # no driver for it in the cell config
                continue
            read.append(spec.name)
        recorded = real.to_world()
    # jaws closed on a cable stay commanded closed: what a later stage reads as "holds a cable"
    for name in read:
        g = recorded.robot(name).gripper
        if g is not None and name in recorded.gripper_opening:
            recorded.gripper_command[name] = recorded.gripper_opening[name] if \
                recorded.gripper_opening[name] < 0.95 * g.stroke else g.stroke
    run.save(recorded, out)
    run.report(f"cell world: joint angles and jaws read from {', '.join(read) or 'no robot'}"
               + (f"; {', '.join(left)} left at their home (no driver in {cell})" if left else ""))


@app.command("tactile-reference")
def tactile_reference_cmd(
    cell: Path = CellOpt,
    world: Path = typer.Option(..., "--world", help="World artifact (the robot's gripper and ViTac geometry)."),
    robot: str = typer.Option(..., "--robot", help="The robot whose GelSight to read."),
    out: Path = OutOpt(..., "--out", kind="file", help="PNG to write: the gel with nothing on it."),
    frames: int = NumOpt(10, "--frames", ge=1, help="Frames averaged."),
    set_: list[str] = SetOpt,
) -> None:
    """Record a ViTac finger's no-contact reference, the jaws open (name it as the `reference` of
    the finger's gelsight table): every ViTac frame of that finger is read against it."""
    from dlo.viz import save_png

    if frames < 1:
        raise InputError("--frames must be at least 1")
    real = _cell(cell, world, False, set_)
    with real:
        stroke = real.world.robot(robot).gripper.stroke if real.world.robot(robot).gripper else 0.0
        opening = real.arm(robot).opening()
        if opening < 0.9 * stroke:
            raise ActionError(f"the {robot}'s jaws are at {1000 * opening:.1f} mm, not open ({1000 * stroke:.0f} mm): "
                              "the reference must show the gel with nothing on it")
        image = real.tactile(robot).reference(frames)
    save_png(out, image)
    say(f"cell tactile-reference: {robot}, {image.shape[1]} x {image.shape[0]}, mean of {frames} frames -> {out}; "
        f"set reference = \"{out}\" in its [[gelsight]] table")
