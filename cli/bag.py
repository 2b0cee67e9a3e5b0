"""Commands of ROS bags: recorded data in (`dlo bag import`), stage outputs out (`dlo bag export`).
Registered on the `dlo` app by cli/main.py."""

from __future__ import annotations

from pathlib import Path

import typer

from dlo.cli.common import (ConfigOpt, NumOpt, OutOpt, SetOpt, WorkspaceOpt, WorkspaceWorldOpt, apply_workspace,
                            config_for, say)
from dlo.errors import InputError

app = typer.Typer(help="ROS bags (ROS1 .bag files, ROS2 bag folders): recordings in, stage outputs out.",
                  no_args_is_help=True)


@app.command("import")
def import_cmd(
    bag: Path = typer.Option(..., "--bag", help="A ROS1 .bag file, or a ROS2 bag folder (or its .mcap / .db3 file)."),
    out: Path = OutOpt(..., "--out", help="Artifact to write (OUT.json + OUT.npz)."),
    what: str = typer.Option(None, "--as", help="frame, shapes (PointCloud2), wrench (WrenchStamped) or joints "
                             "(JointState); default: what the topics given, or the bag, hold."),
    topic: list[str] = typer.Option([], "--topic", help="A topic to read; repeat for a frame (colour image, depth "
                                    "image, camera info). Default: found by message type and image encoding."),
    index: int = NumOpt(None, "--index", ge=0, help="Take only this message of the (colour) topic, in recorded "
                              "order, negative from the end. Default: a frame takes the first, a series all."),
    camera: str = typer.Option(None, "--camera", help="frame: the camera's name (default: the image's frame_id "
                               "without _optical_frame)."),
    world_frame: str = typer.Option(None, "--world-frame", help="frame: the tf frame T_world_camera is looked up "
                                    "from (default world)."),
    camera_height: float = NumOpt(None, "--camera-height", gt=0, help="frame without tf to the camera: it looks "
                                        "straight down from this height, m (default 1)."),
    workspace: str = WorkspaceOpt,
    world: Path = WorkspaceWorldOpt,
    config: Path = ConfigOpt,
    set_: list[str] = SetOpt,
) -> None:
    """Read a ROS1 or ROS2 bag into a frame, shape, wrench or joint artifact.

    A frame pairs the colour image with the depth image nearest in stamp (sync_tolerance) and the
    camera info beside it; its pose comes from /tf and /tf_static. Shapes keep every PointCloud2
    message of the topic (one entry each, points as published, in their frame); NaN points are
    left out and counted."""
    import dataclasses

    from dlo import bags
    from dlo.config import to_dict
    from dlo.stages.bag_import import BagImportConfig, bag_import
    from dlo.stages.runner import StageRun

    cfg = config_for(BagImportConfig, config, set_, world_frame=world_frame, camera_height=camera_height)
    run = StageRun("bag import", None, report=say)
    with bags.BagReader(bag) as b:
        result = bag_import(b, cfg, what, list(topic), index, camera)
    if workspace is not None or world is not None:
        if result.what != "frame":
            raise InputError(f"--workspace and --world are for a frame; {bag} gave {result.what}")
        result = dataclasses.replace(result, artifact=apply_workspace(result.artifact, workspace, world, run))
    # what was read is part of the settings: the same bag gives other artifacts with other topics
    run.config = {**to_dict(cfg), "as": result.what, "topics": result.topics, "index": index, "camera": camera}
    if workspace is not None:
        run.config["workspace"] = workspace
    run.record("bag", bags.bag_sha256(bag))
    run.save(result.artifact, out)
    run.report(f"bag import: {_summary(result)}", then="".join(f"; {n}" for n in result.notes))


def _summary(result) -> str:
    a = result.artifact
    if result.what == "frame":
        i = a.intrinsics
        return (f"frame {i.width}x{i.height} of camera {a.camera!r} at {a.stamp:.6f} s from "
                f"{', '.join(result.topics)}")
    n = len(a.stamps_ns)
    span = f"{a.stamps_ns[0] / 1e9:.6f}..{a.stamps_ns[-1] / 1e9:.6f} s"
    if result.what == "shapes":
        counts = sorted({int(c) for c in a.offsets[1:] - a.offsets[:-1]})
        sizes = f"{counts[0]}" if len(counts) == 1 else f"{counts[0]}-{counts[-1]}"
        return f"{n} shape{'s' * (n != 1)} of {sizes} points in {a.frame_id!r}, {span}, from {a.topic}"
    if result.what == "wrench":
        return f"{n} wrench{'es' * (n != 1)} in {a.frame_id!r}, {span}, from {a.topic}"
    return f"{n} joint state{'s' * (n != 1)} of {len(a.names)} joints, {span}, from {a.topic}"


@app.command("export")
def export_cmd(
    inputs: list[Path] = typer.Argument(..., help="Artifacts: frame, shape_series, held_shape, grasp, "
                                        "handover_plan, wrench_series, joint_series."),
    out: Path = typer.Option(..., "--out", help="The bag to write: OUT.bag is ROS1, any other name a ROS2 bag "
                             "folder. Never overwritten."),
    storage: str = typer.Option("mcap", "--storage", help="ROS2: mcap (default) or sqlite3."),
    prefix: str = typer.Option(None, "--prefix", help="Namespace of the topics (default /dlo)."),
    stamp: float = NumOpt(None, "--stamp", ge=0, help="Stamp of what has none (grasps, shapes, plans), s."),
    joint_names: str = typer.Option(None, "--joint-names", help="Trajectories: comma-separated joint names "
                                    "(default: the Panda's panda_joint1..7)."),
    config: Path = ConfigOpt,
    set_: list[str] = SetOpt,
) -> None:
    """Write stage outputs to a bag that ROS tools open (ROS1 .bag, or a ROS2 folder).

    Frames become Image + CameraInfo + /tf_static, shapes PointCloud2, grasp poses PoseStamped,
    plans JointTrajectory; the topics are listed in stages/bag_export.py."""
    import dataclasses
    import datetime as dt
    import json

    from dlo import artifacts, bags
    from dlo.stages.bag_export import EXPORTED, BagExportConfig, bag_export
    from dlo.stages.runner import StageRun

    names = None if joint_names is None else [n.strip() for n in joint_names.split(",") if n.strip()]
    cfg = config_for(BagExportConfig, config, set_, prefix=prefix, stamp=stamp, joint_names=names)
    run = StageRun("bag export", cfg, report=say)
    writer = bags.BagWriter(out, storage)  # an impossible --storage fails before anything is read
    if out.exists():
        raise InputError(f"{out} exists already; bags are not overwritten")
    classes = {c.KIND: c for c in EXPORTED}
    items = []
    for p in inputs:
        doc, _ = artifacts.read_document(p)
        kind = doc["schema"].split("/")[0].removeprefix("dlo.")
        if kind not in classes:
            raise InputError(f"{p}: a dlo.{kind} artifact has no ROS message here; bag export writes "
                             f"{', '.join(classes)}")
        items.append((str(p), run.load(str(p), classes[kind], p)))
    # the bag carries the provenance an artifact would have (artifacts.save fills the same two)
    prov = dataclasses.replace(run.provenance(), git_rev=artifacts.git_revision(),
                               created=dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"))
    with writer:
        counts = bag_export(writer, items, cfg, json.dumps(dataclasses.asdict(prov), sort_keys=True))
    kind = "ROS1 bag" if writer.ros1 else f"ROS2 bag ({storage})"
    run.report(f"bag export: {len(items)} artifacts, {sum(counts.values())} messages on {len(counts)} topics "
               f"({run.elapsed():.2f} s)", written=f"{kind} {out}")
