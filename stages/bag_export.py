"""bag export: stage outputs as ROS messages in a bag that rviz, rosbag/ros2 bag and Foxglove open.

What each artifact becomes (topics under ``prefix``, default ``/dlo``; poses and shapes of the world
in ``world_frame``):
  frame          <camera>/color/image_raw (rgb8), <camera>/depth/image_raw (32FC1 m, NaN = no data),
                 a camera_info beside each, world -> <camera>_optical_frame on /tf_static, and
                 <camera>/workspace (std_msgs/String, JSON: the bin's floor in pixels, "workspace",
                 and in the world, "workspace_floor") where the frame knows it
  shape_series   shape: one PointCloud2 per entry, in its own frame and stamp
  held_shape     <robot>/held_shape (or held_shape_corrected): a PointCloud2
  grasp          grasp/pose (PoseStamped, T_world_grasp), grasp/shape (PointCloud2, S)
  handover_plan  <robot>/handover/trajectory (JointTrajectory), .../grasp_pose, .../pregrasp_pose
  wrench_series  wrench (WrenchStamped); joint_series: joint_states (JointState)
  world          every robot: <robot>/robot_description (its URDF, links named <robot>/<link>),
                 <robot>/joint_states, and world -> <robot>/<link> on /tf_static for every link at
                 the world's joint angles (rviz and Foxglove draw the robots from these); the
                 cables' centrelines as cables (PointCloud2)
Stamps come from the artifact where it has one (frames, series); the rest take ``stamp``.
"""

from __future__ import annotations

import dataclasses
import json
import re

import numpy as np

from dlo import bags
from dlo.artifacts import Artifact
from dlo.config import field
from dlo.errors import InputError
from dlo.model.cable import world_centrelines
from dlo.model.kinematics import Arm
from dlo.model.robots import described
from dlo.schema import Frame, Grasp, HandoverPlan, HeldShape, JointSeries, ShapeSeries, World, WrenchSeries

EXPORTED = (Frame, ShapeSeries, HeldShape, Grasp, HandoverPlan, WrenchSeries, JointSeries, World)


@dataclasses.dataclass
class BagExportConfig:
    prefix: str = field("/dlo", "namespace of the topics written")
    world_frame: str = field("world", "frame_id of poses and shapes in the world frame; the cameras' tf parent")
    stamp: float = field(0.0, "stamp of messages whose artifact has none (grasps, held shapes, plans), s since 1970")
    joint_names: list[str] = field(
        [], "joint names of trajectories; empty: panda_joint1..7 for a 7-joint plan (plan-handover plans the "
        "Panda of example-robot-data's panda.urdf, whose arm joints these are)")


def _name(s: str) -> str:
    """A ROS name token: letters, digits and underscores."""
    s = re.sub(r"[^A-Za-z0-9_]", "_", s)
    return s if s and not s[0].isdigit() else "_" + s


def _ns(seconds: float) -> int:
    return int(round(seconds * 1e9))


def bag_export(writer: bags.BagWriter, items: list[tuple[str, Artifact]], config: BagExportConfig,
               provenance: str | None = None) -> dict[str, int]:
    """Write ``items`` ((label for errors, artifact)) to an open writer, in stamp order; returns the
    message count per topic. ``provenance`` (JSON text) goes on ``<prefix>/provenance``."""
    prefix = "".join("/" + _name(p) for p in config.prefix.split("/") if p)
    world = config.world_frame
    default_ns = _ns(config.stamp)
    m = writer.make
    out: list[tuple[int, str, object, bool]] = []  # (stamp ns, topic, message, latched)
    static: dict[str, tuple[int, np.ndarray, str]] = {}  # child frame -> (stamp, T_world_child, from)

    for label, a in items:
        if isinstance(a, Frame):
            t = _ns(a.stamp)
            cam = _name(a.camera)
            fid = cam + bags.OPTICAL_SUFFIX
            base = f"{prefix}/{cam}"
            out += [(t, f"{base}/color/image_raw", m.image(t, fid, a.rgb), False),
                    (t, f"{base}/color/camera_info", m.camera_info(t, fid, a.intrinsics), False)]
            if np.isfinite(a.depth).any():  # all NaN is how a frame without depth says so: no topic then
                out += [(t, f"{base}/depth/image_raw", m.image(t, fid, a.depth.astype(np.float32)), False),
                        (t, f"{base}/depth/camera_info", m.camera_info(t, fid, a.intrinsics), False)]
            if a.workspace:
                ws = {"workspace": a.workspace, "workspace_floor": a.workspace_floor}
                out.append((t, f"{base}/workspace", m.string(json.dumps(ws)), False))
            T = np.asarray(a.T_world_camera, float)
            if fid in static and not np.allclose(static[fid][1], T, atol=1e-9):
                raise InputError(f"{label} and {static[fid][2]}: camera {a.camera!r} at two poses; /tf_static holds "
                                 f"one: export them to separate bags")
            static.setdefault(fid, (t, T, label))
        elif isinstance(a, ShapeSeries):
            for i, t in enumerate(a.stamps_ns):
                out.append((int(t), f"{prefix}/shape", m.pointcloud2(int(t), a.frame_id, a.shape(i)), False))
        elif isinstance(a, HeldShape):
            topic = f"{prefix}/{_name(a.robot)}/held_shape" + ("_corrected" if a.corrected else "")
            out.append((default_ns, topic, m.pointcloud2(default_ns, world, a.points), False))
        elif isinstance(a, Grasp):
            out += [(default_ns, f"{prefix}/grasp/pose", m.pose_stamped(default_ns, world, a.T_world_grasp), False),
                    (default_ns, f"{prefix}/grasp/shape", m.pointcloud2(default_ns, world, a.shape), False)]
        elif isinstance(a, HandoverPlan):
            dof = a.waypoints.shape[1] if a.waypoints.ndim == 2 else 0
            names = list(config.joint_names) or ([f"panda_joint{j + 1}" for j in range(7)] if dof == 7 else [])
            if len(names) != dof:
                raise InputError(f"{label}: a {dof}-joint trajectory; give its {dof} joint names (joint_names)")
            base = f"{prefix}/{_name(a.robot)}/handover"
            out += [(default_ns, f"{base}/trajectory", m.joint_trajectory(default_ns, world, names, a.waypoints,
                                                                           a.times), False),
                    (default_ns, f"{base}/grasp_pose", m.pose_stamped(default_ns, world, a.T_world_grasp), False),
                    (default_ns, f"{base}/pregrasp_pose", m.pose_stamped(default_ns, world, a.T_world_pregrasp),
                     False)]
        elif isinstance(a, WrenchSeries):
            for t, f, tq in zip(a.stamps_ns, a.force, a.torque):
                out.append((int(t), f"{prefix}/wrench", m.wrench_stamped(int(t), a.frame_id, f, tq), False))
        elif isinstance(a, JointSeries):
            for i, t in enumerate(a.stamps_ns):
                out.append((int(t), f"{prefix}/joint_states", _joint_state(m, int(t), a, i), False))
        elif isinstance(a, World):
            out += _world(m, a, default_ns, prefix, world, static, label)
        else:
            raise InputError(f"{label}: a dlo.{a.KIND} artifact has no ROS message here; bag export writes "
                             f"{', '.join(c.KIND for c in EXPORTED)}")
    if static:
        t0 = min(t for t, _, _ in static.values())
        out.append((t0, "/tf_static", m.tf([(t0, world, fid, T) for fid, (_, T, _) in static.items()]), True))
    if provenance is not None:
        t0 = min([t for t, *_ in out] or [default_ns])
        out.append((t0, f"{prefix}/provenance", m.string(provenance), True))
    for t, topic, msg, latched in sorted(out, key=lambda x: x[0]):  # stable: same stamp keeps its order
        writer.write(topic, msg, t, latched)
    return dict(writer.counts)


def _joint_state(m: bags.Messages, t_ns: int, a: JointSeries, i: int):
    """Entry i with the joints it has a value for; an array with a gap is left empty ("not measured")."""
    rows = [a.position[i], a.velocity[i], a.effort[i]]
    cols = [j for j in range(len(a.names)) if any(np.isfinite(r[j]) for r in rows)]
    values = [r[cols] if np.isfinite(r[cols]).all() else np.zeros(0) for r in rows]
    return m.joint_state(t_ns, [a.names[j] for j in cols], *values)


def _world(m: bags.Messages, w: World, t: int, prefix: str, world: str, static: dict, label: str) -> list:
    """The robots of a world as ROS tools draw them, and its cables."""
    out = []
    for spec in w.robots:
        name = _name(spec.name)
        q = np.asarray(w.robot_q.get(spec.name, spec.home), float)
        kin = Arm.for_robot(spec)
        out.append((t, f"{prefix}/{name}/robot_description", m.string(described(spec, name)), True))
        joints = [kin.model.names[j] for j in range(1, kin.model.njoints)]
        out.append((t, f"{prefix}/{name}/joint_states",
                    m.joint_state(t, [f"{name}/{j}" for j in joints], q, [], []), False))
        for link, T in kin.link_poses(q).items():
            fid = f"{name}/{link}"
            if fid in static and not np.allclose(static[fid][1], T, atol=1e-9):
                raise InputError(f"{label} and {static[fid][2]}: robot {spec.name!r} in two poses; /tf_static "
                                 "holds one: export them to separate bags")
            static.setdefault(fid, (t, T, label))
    cables = [c for c in world_centrelines(w) if len(c)]
    if cables:
        out.append((t, f"{prefix}/cables", m.pointcloud2(t, world, np.concatenate(cables)), False))
    return out
