"""What the cell is made of: robots, cameras, bin, fixtures and cables (the World artifact holds them).

Frames: the world origin lies on the workbench top under the bin's centre, z up. The cell is
laid out as in the paper's Fig. 1: the UR10e handling robot beside the bin, a shared handover
area to its side under an inclined RGB-D camera, and two Pandas facing a board of clip fixtures.
Every pose here is data: a real cell replaces these numbers with its calibration.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from dlo.config import field
from dlo.geometry import Intrinsics, look_at, rot_z, transform


def _T(R=None, p=None) -> list[list[float]]:
    return transform(R, p).round(12).tolist()


GRAVITY = 9.81  # m/s^2, in the simulator and in every load the robots expect to feel

# The paper's cables (Sec. IV-A bin picking, Sec. IV-C full run): the physical cables in the
# simulated cell and what the perception stages assume by default.
BIN_CABLE_DIAMETER = 0.011
FULL_RUN_CABLE_DIAMETER = 0.0095


@dataclass
class CableSpec:
    """One cable's physical parameters. Defaults: the paper's bin-picking cables (Sec. IV-A)."""

    length: float = field(
        0.50,
        "cable length without connectors, m. The paper gives none for bin picking; 0.50 m is a "
        "typical high-voltage harness branch and spans the bin's long side, so cables lie curved "
        "and cross each other as in Fig. 3",
        gt=0)
    diameter: float = field(BIN_CABLE_DIAMETER, "cable diameter, m", "Sec. IV-A")
    mass: float = field(0.13, "total mass including both connectors, kg", "Sec. IV-A")
    connector_mass: float = field(0.012, "mass of each dummy connector, kg (part of `mass`)")
    connector_size: tuple[float, float, float] = field(
        (0.032, 0.024, 0.020), "dummy connector box: length along the cable, width, height, m", "Sec. IV-A"
    )
    segment_length: float = field(0.028, "target length of one capsule segment, m (about 2.5 diameters)")
    bending_stiffness: float = field(0.015, "bending stiffness EI, N m^2 (a stiff 11 mm HV cable)")
    torsion_stiffness: float = field(0.010, "torsional stiffness GJ, N m^2")
    damping_ratio: float = field(0.5, "damping of the bending/torsion springs as a fraction of critical")
    friction: float = field(0.5, "Coulomb friction coefficient (cable jacket on cable, plastic, steel)")
    colour: tuple[float, float, float] = field((0.93, 0.42, 0.06), "RGB colour 0..1 (orange HV cable)")

    @property
    def radius(self) -> float:
        return self.diameter / 2

    @property
    def n_segments(self) -> int:
        return max(3, int(round(self.length / self.segment_length)))


@dataclass
class BinSpec:
    """A standard small-load carrier (VDA KLT 6422 class: 600 x 400 x 220 mm outside)."""

    inner_size: tuple[float, float, float] = field((0.55, 0.35, 0.20), "inner length, width, depth, m")
    wall: float = field(0.015, "wall and floor thickness, m")
    centre: tuple[float, float] = field((0.0, 0.0), "bin centre on the workbench, world x y, m")
    friction: float = field(0.4, "friction of the bin's plastic")

    @property
    def floor_z(self) -> float:
        return self.wall

    @property
    def rim_z(self) -> float:
        return self.wall + self.inner_size[2]

    def inside(self, points) -> np.ndarray:
        """Which points (N x 2 or N x 3, world) lie within the inner walls (and, with z, below the rim)."""
        P = np.atleast_2d(np.asarray(points, float))
        L, W, _ = self.inner_size
        ok = (np.abs(P[:, 0] - self.centre[0]) <= L / 2) & (np.abs(P[:, 1] - self.centre[1]) <= W / 2)
        return ok & (P[:, 2] < self.rim_z) if P.shape[1] > 2 else ok


@dataclass
class SensorNoise:
    """Depth-camera noise model (documented in dlo/sim/camera.py)."""

    depth_sigma0: float = 0.0003
    depth_sigma_z2: float = 0.0015
    edge_jump: float = 0.008
    edge_dropout: float = 0.5
    random_dropout: float = 0.002
    rgb_sigma: float = 2.0
    extrinsic_trans_sigma: float = 0.0
    extrinsic_rot_sigma_deg: float = 0.0


@dataclass
class CameraSpec:
    name: str
    model: str
    intrinsics: Intrinsics
    T_world_camera: list[list[float]]
    near: float = 0.1
    far: float = 3.0
    noise: SensorNoise = dataclasses.field(default_factory=SensorNoise)


@dataclass
class TactileSpec:
    """A vision-based tactile sensor of the GelSight Mini's size: a camera looking through a
    gel pad that forms the finger's inner face. Its sensing area (18.6 x 14.3 mm) is what the
    paper's success gap comes from: 0.93 cm is half its long side (Sec. IV-B): a cable farther than
    that from the TCP along the finger is out of the sensor's view."""

    model: str = field("gelsight_mini", "sensor model")
    sensing_area: tuple[float, float] = field(
        (0.0143, 0.0186), "gel area the camera sees, m: across the finger (the grasped cable's direction), "
        "along the finger towards its tip. The long side runs along the finger: a cable crosses the pad, "
        "and where it sits along the finger is what the image measures")
    resolution: tuple[int, int] = field((240, 320), "tactile image width, height, px")
    centre_below_tcp: float = field(0.0, "the sensing area's centre lies this far below the TCP along the finger, m",
                                    signed=True)


@dataclass
class GripperSpec:
    """Two-finger gripper with the Robotiq 2F-85's geometry."""

    model: str = field("robotiq_2f85", "gripper model")
    stroke: float = field(0.085, "largest jaw opening, m")
    finger_width: float = field(0.022, "finger pad width, along the grasped cable, m")
    finger_thickness: float = field(0.012, "finger thickness, across the cable (from the pad outwards), m")
    finger_length: float = field(0.045, "finger length below the gripper body, m")
    body_size: tuple[float, float, float] = field((0.085, 0.065, 0.10), "gripper body box: across the jaws, "
                                                  "along them, height, m")
    force_limit: float = field(60.0, "grip force limit, N")
    tcp_above_tips: float = field(0.012, "the TCP (where a grasped cable's axis sits) lies this far above the "
                                  "fingertips, m")
    pad_stiffness: float = field(
        0.0, "contact stiffness of the finger pads, N/m (0: pybullet's default soft contact, under which a "
        "squeezed 11 mm cable sinks ~2 mm into each pad)")
    pad_damping: float = field(0.0, "contact damping of the finger pads, N s/m (with pad_stiffness)")
    squeeze: float = field(
        0.46, "closed on one cable under the force limit, the jaws stop at this fraction of its diameter: 0.45-0.48 "
        "on the default soft pads (an 11 mm cable at 4.9-5.3 mm), 1 for stiff ones; wider means a second cable "
        "beside it (the pick's wide-closing re-grasp)")
    pad_spinning_friction: float = field(
        0.0055, "torsional friction of a pad's contact, m (pybullet's spinning friction; Bullet multiplies it by "
        "the cable's friction, 0.5). A flat pad touches a cable along a line as long as the pad is wide, which "
        "resists twisting by mu F l / 4 (22 mm pad, mu 1: 5.5 mm); pybullet's point contacts have none, and a held "
        "cable pivoted about the pinch until its short end pointed up")
    vitac_finger: bool = field(False, "the left finger's pad is a ViTac sensor, described by `vitac`")
    vitac: TactileSpec = field(TactileSpec(), "the ViTac sensor (when `vitac_finger`)")


@dataclass
class RobotSpec:
    name: str
    model: str
    T_world_base: list[list[float]]
    home: list[float]
    gripper: GripperSpec | None = None
    ft_sensor: str | None = None


@dataclass
class ClipSpec:
    """A snap-fit cable clip on the board (its geometry and seat check: dlo/model/clips.py; built by dlo/sim/clips.py). Clip frame: origin
    on the board's top at the clip's centre, x across the slot, y along the cable, z up. Two posts
    stand on a base plate, each with a lip at its top on the inner side: a cable pushed onto the
    lips squeezes through the entrance between them and is held in the pocket underneath."""

    name: str
    T_world_clip: list[list[float]]
    slot_width: float = field(0.008, "the entrance between the lips, m: narrower than the cable (9.5 or 11 mm), "
                              "which must be pushed in")
    slot_depth: float = field(0.014, "from the lips' top down to the slot's floor (the base plate's top), m")
    pocket_width: float = field(0.012, "between the posts under the lips, m: wider than the cable")
    lip_height: float = field(0.0025, "lip thickness, m: the pocket under the lips is slot_depth - lip_height high")
    length: float = field(0.016, "along the cable, m", gt=0)
    post_thickness: float = field(0.006, "each post's thickness across the slot, m")
    base_height: float = field(0.03, "the pedestal under the slot, m: a formboard clip stands off the board, so "
                               "that fingers holding the cable either side of it clear the board (the Pandas' "
                               "fingertips reach 12 mm below the held cable's axis)")
    lip_stiffness: float = field(1.2e4, "contact stiffness of the clip's plastic, N/m: how much the lips give to a "
                                 "cable pressed into them, and give it back (the 9.5 mm cable seats under 8 N, the "
                                 "11 mm under 20 N: tests/test_clips.py; at 6000 N/m, 3 and 10 N, a seated cable "
                                 "sprang back out when the mounting hand beside the clip let go)")
    lip_damping: float = field(60.0, "contact damping of the clip's plastic, N s/m")
    friction: float = field(0.6, "friction of the clip's plastic")


@dataclass
class BoardSpec:
    T_world_board: list[list[float]]
    size: tuple[float, float, float] = (0.60, 0.30, 0.02)


@dataclass
class SimParams:
    """pybullet settings; why each value, in dlo/sim/cable.py."""

    timestep: float = field(1 / 240, "physics step, s", gt=0)
    solver_iterations: int = field(60, "constraint solver iterations per step")
    constraint_erp: float = field(
        0.9, "error reduction of the joint constraints: at pybullet's 0.2 the spring torques left joints stretched 7 %"
    )
    linear_damping: float = field(0.04, "pybullet linear damping of cable segments (air drag)")
    angular_damping: float = field(
        0.3, "pybullet angular damping of cable segments: damps the slow swinging that the raised inertia brings"
    )
    spring_omega_dt: float = field(
        0.5, "cable segments' rotational inertia is raised until the bending springs' omega * dt is this"
    )
    contact_breaking: float = field(
        0.005, "pybullet's contact breaking threshold, m: its 0.02 default keeps contacts between 11 mm cables "
        "2 cm apart, and a step of a 31-cable bin took 22 ms instead of 15"
    )


# A gel pad wraps round the cable it presses on (the imprint is ~5 mm wide along the pad's whole
# width), so it resists twisting more than a flat pad's line contact. Measured on the handover
# experiment (stiff cable) and the tracking experiment (soft cable, random moves): at the flat
# pad's 0.0055 the stiff cable turned in the UR's jaws (4 deg/s) and 24 of 32 handovers succeeded;
# at 0.04 the soft cable kept its angle in the jaws, its short end often hidden behind them, and
# only 316 of 400 tracking frames could be scored; 0.02 serves both (handover 32 of 32).
GEL_PAD_SPINNING_FRICTION = 0.02

def vitac_jaws(gripper: GripperSpec) -> GripperSpec:
    """A gripper with a ViTac sensor in its left jaw (the UR10e's for the handover, Sec. IV-B; for
    bin picking alone the paper uses 3D-printed jaws instead). The gel pads take the squeeze
    stiffly: under pybullet's soft default a cable held by its middle sank 2 mm into each pad and
    pivoted 30-40 deg under the weight of its longer side."""
    return dataclasses.replace(gripper, vitac_finger=True, pad_stiffness=1e5, pad_damping=1e3,
                               pad_spinning_friction=GEL_PAD_SPINNING_FRICTION, squeeze=1.0)


# The Pandas' jaws (Sec. IV: each robot carries a GelSight Mini in one jaw): custom jaws on the
# Franka Hand's place, with its stroke, continuous force and TCP height (0.1034 m from the flange).
PANDA_JAWS = GripperSpec(
    model="franka_hand_vitac", stroke=0.08, finger_width=0.024, finger_thickness=0.020, finger_length=0.057,
    body_size=(0.204, 0.063, 0.0584), force_limit=70.0, tcp_above_tips=0.012, pad_stiffness=1e5, pad_damping=1e3,
    pad_spinning_friction=GEL_PAD_SPINNING_FRICTION, vitac_finger=True, squeeze=1.0,
)

# UR10e joint angles with the arm upright over its base ("candle"): clear of the bin, the cameras and the Pandas.
UR10E_HOME = [0.0, -1.5708, 0.0, -1.5708, 0.0, 0.0]
PANDA_HOME = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]


def default_cell(bin_spec: BinSpec) -> tuple[list[RobotSpec], list[CameraSpec], BoardSpec, list[ClipSpec]]:
    """The paper's cell (Fig. 1, Sec. IV) laid out around the bin."""
    bx, by = bin_spec.centre
    robots = [
        RobotSpec(
            "ur10e", "ur10e", _T(rot_z(np.pi / 2), [bx, by - 0.62, 0.0]), UR10E_HOME,
            gripper=GripperSpec(), ft_sensor="bota_sensone",
        ),
        RobotSpec("panda_a", "panda", _T(rot_z(np.pi), [bx + 1.30, by - 1.00, 0.0]), PANDA_HOME, gripper=PANDA_JAWS),
        RobotSpec("panda_b", "panda", _T(rot_z(np.pi), [bx + 1.30, by - 0.20, 0.0]), PANDA_HOME, gripper=PANDA_JAWS),
    ]
    # rc_visard 65c: 61 x 48 deg field of view; depth at 640 x 480. 0.80 m above the bin (Sec. IV).
    top = CameraSpec(
        "top", "rc_visard_65c", Intrinsics(640, 480, 543.0, 539.0, 319.5, 239.5),
        _T(np.diag([1.0, -1.0, -1.0]), [bx, by, bin_spec.rim_z + 0.80]),
        near=0.3, far=1.5,
        noise=SensorNoise(depth_sigma0=0.0003, depth_sigma_z2=0.0015),
    )
    # RealSense D435 (colour-aligned depth, 640 x 480, 69 x 42 deg), inclined over the handover area
    # from the side away from the robots' bases: the UR10e's arm reaches in from the left of its
    # image, above the cable, instead of in front of it.
    handover_target = np.array([bx + 0.80, by - 0.60, 0.40])
    inclined = CameraSpec(
        "inclined", "realsense_d435", Intrinsics(640, 480, 615.0, 615.0, 319.5, 239.5),
        look_at(handover_target + [0.0, -0.60, 0.55], handover_target).round(12).tolist(),
        near=0.2, far=3.0,
        # A hand-eye calibrated D435 is off by millimetres and tenths of a degree: the drift that the
        # tactile correction removes (Sec. III-B).
        noise=SensorNoise(depth_sigma0=0.0005, depth_sigma_z2=0.0040, edge_dropout=0.6, random_dropout=0.01,
                          extrinsic_trans_sigma=0.008, extrinsic_rot_sigma_deg=0.3),
    )
    board = BoardSpec(_T(None, [bx + 0.95, by - 0.60, 0.01]))
    # Three clips in a row along the board's centre line, on its top, 10 cm apart: a cable runs
    # through all of them. Each clip's y (the cable's direction) is world +x, so rot_z(-pi/2) (clip
    # x: world -y). The row with the two Pandas' grasps either side of it spans 25 cm of cable, what a
    # 0.60 m cable held near its middle after the handover has free on one side.
    clips = [
        ClipSpec(f"clip{i + 1}", _T(rot_z(-np.pi / 2), [bx + 0.95 + dx, by - 0.60, 0.02]))
        for i, dx in enumerate((-0.10, 0.0, 0.10))
    ]
    # A second D435 straight over the board's row, 0.93 m above it: the mounting Pandas reach in from
    # the row's +x end and hold the cable low over it, so from above only their hands stand over the
    # cable, while from the inclined camera the carrier's arm hides the whole row (its base lies
    # between that camera and the board). Calibrated like the inclined one.
    board_cam = CameraSpec(
        "board", "realsense_d435", Intrinsics(640, 480, 615.0, 615.0, 319.5, 239.5),
        look_at([bx + 0.95, by - 0.60, 0.95], [bx + 0.95, by - 0.60, 0.02]).round(12).tolist(),
        near=0.2, far=3.0,
        noise=SensorNoise(depth_sigma0=0.0005, depth_sigma_z2=0.0040, edge_dropout=0.6, random_dropout=0.01,
                          extrinsic_trans_sigma=0.008, extrinsic_rot_sigma_deg=0.3),
    )
    # A noise-free view of the whole cell, for people (debugging, image sequences), not perception.
    overview = CameraSpec(
        "overview", "virtual", Intrinsics(960, 540, 700.0, 700.0, 479.5, 269.5),
        look_at([bx - 0.9, by - 2.2, 1.9], [bx + 0.55, by - 0.45, 0.2]).round(12).tolist(),
        near=0.3, far=6.0,
        noise=SensorNoise(depth_sigma0=0, depth_sigma_z2=0, edge_dropout=0, random_dropout=0, rgb_sigma=0),
    )
    return robots, [top, inclined, board_cam, overview], board, clips
