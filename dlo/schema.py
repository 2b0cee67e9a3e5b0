"""The schema module: every artifact record of dlo, in one place (DESIGN.md, Artifacts).

Each record is a dataclass deriving from :class:`~dlo.artifacts.Artifact` with its kind and
version; ``np.ndarray`` fields go to the NPZ file, the rest to JSON (dlo/artifacts.py).
Ground truth that only the simulator knows has records of its own (``FrameTruth``), never
fields inside what perception reads.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from dlo.artifacts import Artifact
from dlo.geometry import Intrinsics
from dlo.world import BinSpec, BoardSpec, CableSpec, CameraSpec, ClipSpec, GripperSpec, RobotSpec, SimParams


@dataclass
class World(Artifact):
    """The cell and, in simulation, the state of every body (arrays are per cable segment)."""

    KIND = "world"
    VERSION = (1, 2)

    backend: str
    seed: int
    bin: BinSpec
    cables: list[CableSpec]
    robots: list[RobotSpec]
    cameras: list[CameraSpec]
    board: BoardSpec
    clips: list[ClipSpec]
    sim: SimParams
    robot_q: dict[str, list[float]] = dataclasses.field(default_factory=dict)
    # jaw opening per robot, m (1.1): a gripper closed on a cable stays closed across stages
    gripper_opening: dict[str, float] = dataclasses.field(default_factory=dict)
    # the opening each gripper's jaws are driven to, m (1.2): 0 while squeezing a cable under the
    # force limit. Without it a rebuilt gripper would hold its fingers where they are, touching
    # the cable with no force, and the cable would slip out.
    gripper_command: dict[str, float] = dataclasses.field(default_factory=dict)
    # cables taken out of the cell (1.1): placed on the table by a pick; no longer simulated
    removed: list[int] = dataclasses.field(default_factory=list)
    settle: dict[str, float | bool] = dataclasses.field(default_factory=dict)
    seg_cable: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, np.int32))
    seg_pos: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 3)))
    seg_quat: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 4)))
    seg_linvel: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 3)))
    seg_angvel: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 3)))

    def camera(self, name: str) -> CameraSpec:
        from dlo.errors import InputError

        for cam in self.cameras:
            if cam.name == name:
                return cam
        raise InputError(f"unknown camera {name!r}; this world has {', '.join(c.name for c in self.cameras)}")

    def robot(self, name: str) -> RobotSpec:
        from dlo.errors import InputError

        for r in self.robots:
            if r.name == name:
                return r
        raise InputError(f"unknown robot {name!r}; this world has {', '.join(r.name for r in self.robots)}")


@dataclass
class Frame(Artifact):
    """One RGB-D image: RGB uint8 H x W x 3, depth float32 metres along the optical axis, NaN = no data."""

    KIND = "frame"
    VERSION = (1, 1)  # 1.1: workspace_floor
    NAN_OK = ("depth",)
    SAME = (("rgb.0", "depth.0"), ("rgb.1", "depth.1"))

    camera: str
    model: str
    intrinsics: Intrinsics
    T_world_camera: list[list[float]]
    source: str  # "sim", "real" or "bag"
    world_hash: str | None = None
    # Where the work is in the image: a polygon (x y pixels) around the bin's floor, projected
    # from the cell's calibration; empty = the whole image (a photo, a dataset).
    workspace: list[list[float]] = dataclasses.field(default_factory=list)
    # The same outline in the world frame (x y z per corner, the walls rise vertically from it):
    # what keeps a gripper's fingers off the walls. Empty = unknown (no wall check).
    workspace_floor: list[list[float]] = dataclasses.field(default_factory=list)
    stamp: float = 0.0
    rgb: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 0, 3), np.uint8))
    depth: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 0), np.float32))

    def floor_z(self) -> float | None:
        """The height of the workspace's floor (world z, m), None where the frame does not know it."""
        return float(np.mean([c[2] for c in self.workspace_floor])) if self.workspace_floor else None

    def check(self) -> str | None:
        image = self.rgb if self.rgb.size else self.depth
        if not image.size:
            return "the frame has neither an image nor depth"
        K = self.intrinsics
        if (K.height, K.width) != image.shape[:2]:
            return f"intrinsics are {K.width}x{K.height}, the image {image.shape[1]}x{image.shape[0]}"
        if not (K.fx > 0 and K.fy > 0):
            return f"focal lengths must be positive (fx {K.fx:g}, fy {K.fy:g})"
        if self.depth.size and not np.isfinite(self.depth).any():
            return "depth has no valid pixel"
        return None


@dataclass
class FrameTruth(Artifact):
    """What only the simulator knows about a frame. Never an input of a perception stage."""

    KIND = "frame_truth"
    VERSION = (1, 0)
    NAN_OK = ("depth_true",)
    SAME = (("centreline.0", "centreline_cable.0"), ("cable_ids.0", "depth_true.0"), ("cable_ids.1", "depth_true.1"))

    frame_hash: str
    T_world_camera_true: list[list[float]]
    top_layer: list[int]
    cable_radius: list[float]
    cable_ids: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 0), np.int16))
    depth_true: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 0), np.float32))
    visible_fraction: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    covered_by: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 0), bool))
    centreline: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 3)))
    centreline_cable: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, np.int32))

    def centreline_of(self, cable: int) -> np.ndarray:
        return self.centreline[self.centreline_cable == cable]


@dataclass
class Segmentation(Artifact):
    """Instance masks of the cables of one image (paper, Sec. III-A, Algorithm 1)."""

    KIND = "segmentation"
    VERSION = (1, 0)
    SAME = (("masks.0", "scores.0"), ("masks.1", "top_layer.0"), ("masks.2", "top_layer.1"))

    backend: str
    width: int
    height: int
    frame_hash: str | None = None
    top_threshold: float | None = None  # depth threshold of the top layer, m (None without depth)
    a_threshold_px: int = 0
    merged_from: list[list[int]] = dataclasses.field(default_factory=list)  # prompt indices per mask
    masks: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 0, 0), bool))
    scores: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    prompts: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 2)))  # N x 2, x then y
    raw_scores: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    top_layer: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 0), bool))


@dataclass
class GraspPose:
    """A top-down grasp on a cable: position on its axis and the rotation about the world z."""

    mask: int  # index of the segmentation mask (the cable) it lies on
    r: float  # fraction of the shape's length from its start (the lower end)
    position: list[float]  # p_g, world, m: a point of the cable's axis
    yaw: float  # o_gz, rad in (-pi/2, pi/2]: the tangent's direction in the XY plane (o_gx = o_gy = 0)


@dataclass
class Grasp(Artifact):
    """The chosen cable, its 3D shape S and the grasp on it (paper, Sec. III-A, end).

    The gripper frame ``T_world_grasp``: origin p_g, x along the cable's tangent projected on the
    XY plane (o_gz), z pointing down (the approach), y the direction the jaws close along."""

    KIND = "grasp"
    VERSION = (1, 1)

    frame_hash: str | None
    segmentation_hash: str | None
    chosen: GraspPose
    T_world_grasp: list[list[float]]
    jaw_opening: float  # m, the opening the fingers descend with
    length: float  # m, the chosen cable's visible length (arc length of S)
    alternatives: list[GraspPose] = dataclasses.field(default_factory=list)  # ranked, for retries
    rejected: dict[str, int] = dataclasses.field(default_factory=dict)  # candidate grasps refused, by reason
    covered: dict[str, str] = dataclasses.field(default_factory=dict)  # mask id -> why it seems to lie under another
    world_hash: str | None = None  # the world the frame was captured from (simulation)
    shape: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 3)))  # S: N x 3, uniform spacing
    skeleton: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 2)))  # its pixels, x y


@dataclass
class Transition:
    """One step of the pick state machine and the sensor values it was taken on."""

    state: str
    t: float  # simulated (or wall) time since the pick began, s
    tcp: list[float]  # TCP position, world, m
    opening: float  # jaw opening, m
    load: float | None = None  # F_z load at the measurement pose beyond the tare, N
    note: str = ""


@dataclass
class PickLog(Artifact):
    """What the handling robot did and sensed during one pick (paper, Fig. 4)."""

    KIND = "pick_log"
    VERSION = (1, 0)

    world_hash: str
    grasp_hash: str | None
    outcome: str  # placed | held | nothing-grasped | dropped | entangled | blocked (the arm fell short of a pose)
    threshold: float  # T_Fz, N
    transitions: list[Transition] = dataclasses.field(default_factory=list)
    disentangle_attempts: int = 0
    sim_steps: int = 0


@dataclass
class PickTruth(Artifact):
    """What only the simulator knows about a pick: at each measurement, which cables hung
    entirely in the air (their whole weight on the gripper) and which were raised off the pile
    at all (some of them still resting in the bin: dragged along), and which ended on the table."""

    KIND = "pick_truth"
    VERSION = (1, 0)

    airborne: list[list[int]] = dataclasses.field(default_factory=list)  # per "measure" transition
    raised: list[list[int]] = dataclasses.field(default_factory=list)  # per "measure" transition
    placed: list[int] = dataclasses.field(default_factory=list)


@dataclass
class TactileFrame(Artifact):
    """One ViTac image of a gripper's finger, its no-contact reference, and the gripper's pose
    from proprioception at the same instant (paper, Sec. III-B)."""

    KIND = "tactile_frame"
    VERSION = (1, 0)

    robot: str
    gripper: GripperSpec  # its geometry, and its ViTac sensor (``gripper.vitac``)
    opening: float  # jaw opening, m, from the finger joints
    T_world_tcp: list[list[float]]  # from the joint encoders through the kinematic model
    T_tcp_gel: list[list[float]]  # the gel frame (dlo/model/gel.py) in the TCP frame
    source: str  # "sim", "real" or "bag"
    world_hash: str | None = None
    stamp: float = 0.0
    image: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 0, 3), np.uint8))
    reference: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 0, 3), np.uint8))


@dataclass
class TactileTruth(Artifact):
    """What only the simulator knows about a tactile frame."""

    KIND = "tactile_truth"
    VERSION = (1, 0)

    frame_hash: str
    T_world_tcp_true: list[list[float]]
    contact_centre: list[float] | None  # gel frame x y, m: centroid of the imprint; None without contact
    axis_point: list[float] | None  # the held cable's axis point nearest the grasp centre, world, m
    height: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 0), np.float32))  # imprint, m


@dataclass
class HeldShape(Artifact):
    """The 3D shape of a held cable seen by the inclined camera (paper, Sec. III-B, Algorithm 2):
    written by reconstruct (the visual estimate S~) and by correct (S, translated by the tactile
    correction)."""

    KIND = "held_shape"
    VERSION = (1, 0)
    SAME = (("points.0", "observed.0"), ("raw.0", "raw_cluster.0"))

    frame_hash: str | None
    robot: str  # the robot whose gripper holds it
    diameter: float  # m
    clusters: int  # DBSCAN clusters (unoccluded segments) the shape was built from
    corrected: bool = False
    correction: list[float] | None = None  # p_c - p~_c, m (correct only)
    grasp_centre: list[float] | None = None  # p_c: the grasp centre from touch and proprioception, world
    matched: list[float] | None = None  # p~_c: its counterpart on S~
    matched_on: str = ""  # "interpolated" (Algorithm 2) or "observed" (no gap in reach, see correct)
    # where the inclined camera sees the jaws minus where proprioception puts them, m (reconstruct;
    # None: too little of the gripper in view): locates the grasp along the cable for correct
    jaws_offset: list[float] | None = None
    tactile_hash: str | None = None
    points: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 3)))  # N x 3, uniform spacing
    observed: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, bool))  # per point; False: bridged
    raw: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 3)))  # S^: the lifted points
    raw_cluster: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, np.int32))  # DBSCAN label, -1 noise
    mask: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 0), bool))  # the held cable's pixels

    def check(self) -> str | None:
        return None if self.diameter > 0 else f"diameter must be positive, got {self.diameter:g}"


@dataclass
class GraspCandidate:
    """One candidate co-grasp (Eq. 3) and how far it got: IK, then the planner."""

    roll: float  # rad about the tangent
    tangent_sign: int
    ik: str  # "ok" or why not
    planned: bool = False
    cost: float | None = None  # joint-space path length, rad
    ik_iterations: int = 0
    plan_s: float = 0.0


@dataclass
class HandoverPlan(Artifact):
    """The mounting robot's collision-free trajectory to its co-grasp on the held cable (Sec. III-B)."""

    KIND = "handover_plan"
    VERSION = (1, 0)
    VOLATILE = ("planning_s", "candidates[].plan_s")

    robot: str
    shape_hash: str | None
    world_hash: str | None
    l_g: float  # m along the shape from the holding grasp
    grasp_index: int  # into the shape's points
    T_world_grasp: list[list[float]]  # the TCP at the co-grasp
    T_world_pregrasp: list[list[float]]  # ... backed off along its approach
    chosen: int  # index into candidates
    cost: float  # rad
    planner: str
    planning_s: float  # IK + planning + selection, wall
    candidates: list[GraspCandidate] = dataclasses.field(default_factory=list)
    stats: dict[str, float] = dataclasses.field(default_factory=dict)  # checks, planner states, ...
    waypoints: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 0)))  # N x dof, rad
    times: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))  # N, s


@dataclass
class GraspTry:
    """One closing of the mounting robot's jaws on the cable and what its ViTac sensor read."""

    T_world_tcp: list[list[float]]  # from the joint encoders
    opening: float  # jaw opening after closing, m
    contact: bool  # the cable's imprint is on the gel
    gap: float | None = None  # m: the cable's axis from the TCP, across the cable (ViTac + TCP)
    centre_in_tcp: list[float] | None = None  # tcp_p_g, m
    move: list[float] | None = None  # the displacement commanded before the next try, TCP frame, m


@dataclass
class HandoverLog(Artifact):
    """What the mounting robot did and sensed taking the cable over (Sec. III-B, IV-B): the planned
    trajectory, each grasp try with its ViTac gap and the re-grasp moves, the holder letting go."""

    KIND = "handover_log"
    VERSION = (1, 0)

    robot: str
    holder: str
    world_hash: str | None
    plan_hash: str | None
    correction: bool  # re-grasps from the ViTac gap were allowed
    outcome: str  # held | missed (nothing between the jaws) | off-gel | dropped (after the holder let go)
    tries: list[GraspTry] = dataclasses.field(default_factory=list)
    transitions: list[Transition] = dataclasses.field(default_factory=list)
    gap: float | None = None  # the last try's ViTac gap, m
    released: bool = False  # the holder opened its jaws and backed off
    sim_steps: int = 0


@dataclass
class HandoverTruth(Artifact):
    """What only the simulator knows about a handover: the true gap at every try and at the end,
    whether the cable stayed in the mounting robot's hand, and every contact that was not part of
    the task (dlo/sim/contacts.py)."""

    KIND = "handover_truth"
    VERSION = (1, 0)

    log_hash: str | None = None  # the handover log this is the truth of
    gaps: list[float] = dataclasses.field(default_factory=list)  # per try: TCP to the cable's true axis, m
    gap: float | None = None  # at the end (after the holder let go), m
    held: bool = False  # the cable between the mounting robot's fingers at the end
    collisions: list[dict] = dataclasses.field(default_factory=list)


@dataclass
class ClipPush:
    """One clip: the walking robot's grasp beside it, the push, and the stage's own seat check."""

    clip: str
    grasp: list[GraspTry] = dataclasses.field(default_factory=list)  # every closing of a hand beside it
    grasp_outcome: str = ""  # the last grasp's: held | missed | off-gel | crossed (dlo/control/vitac_grasp.py)
    push_depth: float | None = None  # how far the pushing hand went down, m
    reached: bool = False  # the pushing hand reached the push height
    peak_force: float | None = None  # the largest push force it felt (estimated from its joint torques), N
    end_force: float | None = None  # ... at the end of the push, N
    gap_after: float | None = None  # the helper's ViTac gap after the push, m
    seen: str = ""  # what the seat camera saw in the clip's entrance (dlo/perception/clipview.py)
    seated: bool = False  # felt at the push height, still in hand, not seen out of the pocket: the robots' verdict
    pushes: int = 0  # pushes it took
    note: str = ""


@dataclass
class MountLog(Artifact):
    """What the two Pandas did mounting the cable into the clips (paper, Sec. III-C)."""

    KIND = "mount_log"
    VERSION = (1, 0)

    carrier: str  # the Panda that brought the cable (it held it after the handover)
    helper: str  # the Panda that joined at the first clip and walked on to the others
    world_hash: str | None
    clips: list[str]
    outcome: str  # mounted (every clip seated by the robots' hands, none seen out of its pocket) | failed
    failure: str = ""  # why, in words, when it failed
    pushes: list[ClipPush] = dataclasses.field(default_factory=list)
    transitions: list[Transition] = dataclasses.field(default_factory=list)
    released: bool = False  # both let go and backed off
    sim_steps: int = 0


@dataclass
class MountTruth(Artifact):
    """What only the simulator knows about a mount: where the cable lies in each clip after both
    robots let go (dlo/model/clips.py), and every contact not part of the task."""

    KIND = "mount_truth"
    VERSION = (1, 1)

    log_hash: str | None = None
    mounted: dict[str, bool] = dataclasses.field(default_factory=dict)  # per clip, after letting go
    # after each push, ease and hand letting go, for the clips pushed so far: {"after": what, "t": s,
    # "clips": {clip: in its pocket}, "depth": {clip: axis below the lips, m}} (while a hand holds the
    # cable it is where the hand puts it)
    in_pockets: list[dict] = dataclasses.field(default_factory=list)
    depth: dict[str, float | None] = dataclasses.field(default_factory=dict)  # axis below the lips, m
    grasp_gaps: dict[str, list[float]] = dataclasses.field(default_factory=dict)  # per clip: true gap per closing
    collisions: list[dict] = dataclasses.field(default_factory=list)


@dataclass
class ShapeSeries(Artifact):
    """DLO shapes over time as recorded, e.g. a tracker's rope points from a bag's PointCloud2 topic.
    Entry i is ``points[offsets[i]:offsets[i + 1]]``: N_i x 3, m, in the order published, in the
    frame ``frame_id`` as published (not moved to the world), stamped ``stamps_ns[i]``."""

    KIND = "shape_series"
    VERSION = (1, 0)

    source: str  # "bag", "sim" or "real"
    frame_id: str  # the frame the points are given in ("" = unknown)
    topic: str = ""  # where they were recorded
    # int64 ns, not float s: a float64 holds an epoch time only to ~0.2 us, and stamps pair messages
    stamps_ns: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, np.int64))
    offsets: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(1, np.int64))  # M + 1
    points: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 3)))
    dropped: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, np.int64))  # per entry: NaN points

    def shape(self, i: int) -> np.ndarray:
        return self.points[self.offsets[i]:self.offsets[i + 1]]

    def check(self) -> str | None:
        o = self.offsets
        if len(o) != len(self.stamps_ns) + 1 or o[0] != 0 or o[-1] != len(self.points) or (np.diff(o) < 0).any():
            return "offsets do not index the points (M + 1 non-decreasing, from 0 to the number of points)"
        return None


@dataclass
class WrenchSeries(Artifact):
    """Force/torque readings over time, e.g. a wrist F/T sensor's geometry_msgs/WrenchStamped."""

    KIND = "wrench_series"
    VERSION = (1, 0)
    SAME = (("stamps_ns.0", "force.0", "torque.0"),)

    source: str  # "bag", "sim" or "real"
    frame_id: str  # the frame the wrench is expressed in (the sensor's)
    topic: str = ""
    stamps_ns: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, np.int64))  # as ShapeSeries
    force: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 3)))  # M x 3, N
    torque: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 3)))  # M x 3, N m


@dataclass
class JointSeries(Artifact):
    """Joint readings over time, e.g. sensor_msgs/JointState. NaN: that message had no value."""

    KIND = "joint_series"
    VERSION = (1, 0)
    NAN_OK = ("position", "velocity", "effort")
    SAME = (("stamps_ns.0", "position.0", "velocity.0", "effort.0"),)

    source: str  # "bag", "sim" or "real"
    names: list[str]  # the columns
    topic: str = ""
    stamps_ns: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, np.int64))  # as ShapeSeries
    position: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 0)))  # M x J, rad or m
    velocity: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 0)))  # M x J, rad/s or m/s
    effort: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 0)))  # M x J, N m or N
