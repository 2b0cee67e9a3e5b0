"""The simulated cell: builds a World in pybullet, steps it, and reads its state back.

A stage that acts on the simulation does: ``cell = SimCell(world)`` (rebuilds every body in the
world's order, at its saved pose and velocity), acts with ``cell.step()``, and saves
``cell.to_world()``. The state is stored as explicit arrays (pose and velocity of every cable
segment, joint angles of every robot) rather than a ``saveBullet`` blob: the blob embeds memory
addresses, so two identical states would not hash equal, and it ties saved worlds to one
pybullet build. Re-running a stage from the same saved world gives the same result.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from dlo.errors import InputError
from dlo.geometry import matrix_to_quat
from dlo.model import robots
from dlo.sim import clips
from dlo.sim.quiet import c_stdout_silenced
from dlo.model.cable import (
    SegmentGeometry, centreline, segment_ends, segment_frames, segment_geometry, world_centrelines,
)
from dlo.sim.cable import CONNECTOR_COLOUR, SpringNetwork, tube_mesh
from dlo.schema import World
from dlo.world import GRAVITY

BIN_COLOUR = (0.20, 0.33, 0.55, 1.0)
BENCH_COLOUR = (0.62, 0.60, 0.56, 1.0)
FINGER_FRICTION = 1.0
MIRROR_FORCE = 2000.0  # N: the mirrored finger follows whatever the grip force is


@dataclasses.dataclass
class CableBodies:
    index: int
    body_ids: list[int]
    geometry: list[SegmentGeometry]


class SimCell:
    """``physics=False`` builds the scene for rendering only: each cable is one tube mesh (plus
    its two connector boxes) instead of ~18 dynamic bodies, ten times faster to build; such a
    cell cannot step.

    The stages that act see it through the interface it shares with ``dlo.real.cell.RealCell``:
    ``arm``, ``frame``, ``tactile_frame``, ``move_together``, ``contact_watch``, ``to_world``, ``simulated``; the rest (cable
    nodes, raised cables, contacts) is the simulator's truth, read only where ``simulated``."""

    simulated = True

    def __init__(self, world: World, physics: bool = True):
        with c_stdout_silenced():
            self._init(world, physics)

    def _init(self, world: World, physics: bool) -> None:
        import pybullet as p

        self.p = p
        self.world = world
        self.physics = physics
        self.client = p.connect(p.DIRECT)
        self._kw = {"physicsClientId": self.client}
        p.resetSimulation(**self._kw)
        p.setPhysicsEngineParameter(
            fixedTimeStep=world.sim.timestep,
            numSolverIterations=world.sim.solver_iterations,
            deterministicOverlappingPairs=1,
            erp=world.sim.constraint_erp,
            contactBreakingThreshold=world.sim.contact_breaking,
            **self._kw,
        )
        p.setGravity(0, 0, -GRAVITY, **self._kw)
        self.springs = SpringNetwork(world.sim.timestep)
        self.cables: list[CableBodies] = []
        self.body_ids: list[int] = []  # cable segment bodies, in world order
        self.robot_ids: dict[str, int] = {}
        self.static_ids: dict[str, int] = {}
        self._shape_cache: dict[tuple, tuple[int, int]] = {}
        self.gripper_command: dict[str, float] = {}
        # called after every physics step (e.g. dlo/sim/contacts.py watching for collisions)
        self.after_step: list = []
        # (body, driven finger, mirrored finger) per gripper: the 2F-85's fingers are one linkage,
        # so a grasped cable sits midway. Two servos each at its force limit left it anywhere in
        # between (1.5-2 mm off-centre, measured); here the right finger follows the left stiffly.
        self._mirrored: list[tuple[int, int, int]] = []
        self._build_static()
        self._build_robots()
        if len(world.seg_pos):
            if physics:
                self._build_cables_from_state()
            else:
                self._build_cables_visual()

    # -- building -------------------------------------------------------------------------------

    def _box_body(self, half_extents_list, positions, colour, friction: float, name: str,
                  T_world_body: np.ndarray | None = None) -> int:
        p, kw = self.p, self._kw
        T = np.eye(4) if T_world_body is None else np.asarray(T_world_body, dtype=float)
        n = len(half_extents_list)
        col = p.createCollisionShapeArray(
            [p.GEOM_BOX] * n, halfExtents=half_extents_list, collisionFramePositions=positions, **kw
        )
        vis = p.createVisualShapeArray(
            [p.GEOM_BOX] * n, halfExtents=half_extents_list, visualFramePositions=positions,
            rgbaColors=[colour] * n, **kw
        )
        body = p.createMultiBody(0, col, vis, T[:3, 3].tolist(), matrix_to_quat(T[:3, :3]).tolist(), **kw)
        p.changeDynamics(body, -1, lateralFriction=friction, **kw)
        self.static_ids[name] = body
        return body

    def _build_static(self) -> None:
        w = self.world
        b = w.bin
        L, W, H = b.inner_size
        t = b.wall
        cx, cy = b.centre
        # The workbench: a thick slab whose top is z = 0, spanning the whole cell.
        self._box_body([[1.6, 1.4, 0.05]], [[0.6, -0.5, -0.05]], BENCH_COLOUR, 0.5, "bench")
        he = [
            [L / 2 + t, W / 2 + t, t / 2],  # floor
            [t / 2, W / 2 + t, H / 2], [t / 2, W / 2 + t, H / 2],
            [L / 2, t / 2, H / 2], [L / 2, t / 2, H / 2],
        ]
        zc = t + H / 2
        pos = [
            [cx, cy, t / 2],
            [cx + L / 2 + t / 2, cy, zc], [cx - L / 2 - t / 2, cy, zc],
            [cx, cy + W / 2 + t / 2, zc], [cx, cy - W / 2 - t / 2, zc],
        ]
        self._box_body(he, pos, BIN_COLOUR, b.friction, "bin")
        T = np.asarray(w.board.T_world_board)
        sx, sy, sz = w.board.size
        self._box_body([[sx / 2, sy / 2, sz / 2]], [[0, 0, 0]], (0.85, 0.83, 0.78, 1), 0.5, "board", T)
        for clip in w.clips:  # snap-fit clips (dlo/sim/clips.py)
            self.static_ids[clip.name] = clips.build(self.p, clip, **self._kw)

    def _build_robots(self) -> None:
        p, kw = self.p, self._kw
        for spec in self.world.robots:
            path = robots.urdf_file(robots.robot_urdf(spec), spec.model)
            T = np.asarray(spec.T_world_base)
            body = p.loadURDF(
                str(path), T[:3, 3].tolist(), matrix_to_quat(T[:3, :3]).tolist(), useFixedBase=True, **kw
            )
            self.robot_ids[spec.name] = body
            q = self.world.robot_q.get(spec.name, spec.home)
            arm = self.arm_joints(spec.name)
            if len(q) != len(arm):
                raise InputError(f"robot {spec.name!r}: {len(q)} joint values for {len(arm)} joints")
            for j, v in zip(arm, q):
                p.resetJointState(body, j, v, **kw)
            p.setJointMotorControlArray(
                body, arm, p.POSITION_CONTROL, targetPositions=list(q), forces=[500.0] * len(arm), **kw
            )
            if spec.ft_sensor:
                p.enableJointForceTorqueSensor(body, self.joint_index(spec.name, "ft_sensor_joint"), True, **kw)
            if spec.gripper is not None:
                # the jaws as saved (open by default), held there by their motors
                opening = self.world.gripper_opening.get(spec.name, spec.gripper.stroke)
                command = self.world.gripper_command.get(spec.name, opening)
                fingers = self.finger_joints(spec.name)
                pads = {"contactStiffness": spec.gripper.pad_stiffness,
                        "contactDamping": spec.gripper.pad_damping} if spec.gripper.pad_stiffness > 0 else {}
                for j in fingers:
                    p.resetJointState(body, j, opening / 2, **kw)
                    p.changeDynamics(body, j, lateralFriction=FINGER_FRICTION,
                                     spinningFriction=spec.gripper.pad_spinning_friction, **pads, **kw)
                self._mirrored.append((body, fingers[0], fingers[1]))
                self.command_gripper(spec.name, command)

    def command_gripper(self, robot: str, opening: float) -> None:
        """Drive the jaws towards ``opening`` (m) under the gripper's force limit: the left finger's
        servo; the right finger mirrors it in ``step``."""
        spec = self.world.robot(robot)
        self.gripper_command[robot] = opening
        self.p.setJointMotorControl2(self.robot_ids[robot], self.finger_joints(robot)[0], self.p.POSITION_CONTROL,
                                     targetPosition=opening / 2, force=spec.gripper.force_limit, positionGain=0.05,
                                     **self._kw)

    def joint_index(self, robot: str, name: str) -> int:
        body = self.robot_ids[robot]
        for j in range(self.p.getNumJoints(body, **self._kw)):
            if self.p.getJointInfo(body, j, **self._kw)[1].decode() == name:
                return j
        raise KeyError(f"{robot} has no joint {name}")

    def finger_joints(self, robot: str) -> list[int]:
        return [self.joint_index(robot, "left_finger_joint"), self.joint_index(robot, "right_finger_joint")]

    def gripper_opening(self) -> dict[str, float]:
        p, kw = self.p, self._kw
        return {spec.name: float(sum(p.getJointState(self.robot_ids[spec.name], j, **kw)[0]
                                     for j in self.finger_joints(spec.name)))
                for spec in self.world.robots if spec.gripper is not None}

    def arm_joints(self, robot: str) -> list[int]:
        """Revolute joints of the arm (the fingers are prismatic), in URDF order."""
        body = self.robot_ids[robot]
        return [
            j for j in range(self.p.getNumJoints(body, **self._kw))
            if self.p.getJointInfo(body, j, **self._kw)[2] == self.p.JOINT_REVOLUTE
        ]

    def add_cable(self, index: int, nodes: np.ndarray) -> CableBodies:
        """Create cable ``index`` of the world along ``nodes`` ((n_segments + 1) x 3), at rest."""
        spec = self.world.cables[index]
        geom = segment_geometry(spec, self.world.sim)
        if len(nodes) != len(geom) + 1:
            raise ValueError(f"cable {index}: {len(nodes)} nodes for {len(geom)} segments")
        centres, Rs = segment_frames(nodes)
        # The body frame is the COM: shift each centre along the segment by -com.
        coms = np.array([c - R[:, 2] * g.com for c, R, g in zip(centres, Rs, geom)])
        quats = matrix_to_quat(Rs)
        return self._create_cable_bodies(index, geom, coms, quats)

    def _segment_shapes(self, spec, g: SegmentGeometry) -> tuple[int, int]:
        """Collision and visual shape of a segment, made once per distinct geometry (creating them
        per body was half the time of rebuilding a 31-cable world)."""
        key = (spec.radius, g.length, g.com, g.connector_z, tuple(spec.connector_size), tuple(spec.colour))
        if key in self._shape_cache:
            return self._shape_cache[key]
        p, kw = self.p, self._kw
        r = spec.radius
        types, radii, lengths, half, frames = [p.GEOM_CAPSULE], [r], [g.length], [[0, 0, 0]], [[0, 0, g.com]]
        colours = [(*spec.colour, 1.0)]
        if g.connector_z is not None:
            cl, cw, ch = spec.connector_size
            types.append(p.GEOM_BOX)
            radii.append(0)
            lengths.append(0)
            half.append([cw / 2, ch / 2, cl / 2])
            frames.append([0, 0, g.connector_z])
            colours.append((*CONNECTOR_COLOUR, 1.0))
        col = p.createCollisionShapeArray(
            types, radii=radii, lengths=lengths, halfExtents=half, collisionFramePositions=frames, **kw
        )
        vis = p.createVisualShapeArray(
            types, radii=radii, lengths=lengths, halfExtents=half, visualFramePositions=frames,
            rgbaColors=colours, **kw
        )
        self._shape_cache[key] = (col, vis)
        return col, vis

    def _create_cable_bodies(self, index, geom, positions, quats) -> CableBodies:
        p, kw = self.p, self._kw
        spec = self.world.cables[index]
        ids = []
        first = len(self.body_ids)
        for g, pos, q in zip(geom, positions, quats):
            col, vis = self._segment_shapes(spec, g)
            body = p.createMultiBody(g.mass, col, vis, list(pos), list(q), **kw)
            p.changeDynamics(
                body, -1, lateralFriction=spec.friction, rollingFriction=0.0, spinningFriction=0.0,
                linearDamping=self.world.sim.linear_damping, angularDamping=self.world.sim.angular_damping,
                localInertiaDiagonal=[g.inertia] * 3, **kw
            )
            ids.append(body)
        for a in range(len(ids) - 1):
            c = p.createConstraint(
                ids[a], -1, ids[a + 1], -1, p.JOINT_POINT2POINT, [0, 0, 0],
                [0, 0, geom[a].node_front], [0, 0, geom[a + 1].node_back], **kw
            )
            p.changeConstraint(c, maxForce=500.0, **kw)
            p.setCollisionFilterPair(ids[a], ids[a + 1], -1, -1, 0, **kw)
        self.springs.add_cable(first, spec, geom)
        self.body_ids.extend(ids)
        cable = CableBodies(index, ids, geom)
        self.cables.append(cable)
        return cable

    def _build_cables_from_state(self) -> None:
        w = self.world
        if len(w.seg_cable) != len(w.seg_pos) or len(w.seg_quat) != len(w.seg_pos):
            raise InputError("world state arrays disagree in length")
        for index, spec in enumerate(w.cables):
            if index in w.removed:
                continue  # taken out of the cell (placed on the table): its last state stays on record
            rows = np.flatnonzero(w.seg_cable == index)
            geom = segment_geometry(spec, w.sim)
            if len(rows) != len(geom):
                raise InputError(f"world state has {len(rows)} segments for cable {index}, its spec {len(geom)}")
            cable = self._create_cable_bodies(index, geom, w.seg_pos[rows], w.seg_quat[rows])
            for body, row in zip(cable.body_ids, rows):
                self.p.resetBaseVelocity(body, w.seg_linvel[row].tolist(), w.seg_angvel[row].tolist(), **self._kw)

    def _build_cables_visual(self) -> None:
        from dlo.geometry import quat_to_matrix

        p, kw = self.p, self._kw
        w = self.world
        for index, (spec, nodes) in enumerate(zip(w.cables, world_centrelines(w))):
            verts, normals, tris = tube_mesh(nodes, spec.radius)
            vis = p.createVisualShape(
                p.GEOM_MESH, vertices=verts.tolist(), normals=normals.tolist(), indices=tris.ravel().tolist(),
                rgbaColor=(*spec.colour, 1.0), **kw
            )
            ids = [p.createMultiBody(0, -1, vis, [0, 0, 0], **kw)]
            geom = segment_geometry(spec, w.sim)
            rows = np.flatnonzero(w.seg_cable == index)
            for g, row in zip(geom, rows):
                if g.connector_z is None:
                    continue
                cl, cw, ch = spec.connector_size
                R = quat_to_matrix(w.seg_quat[row])
                box = p.createVisualShape(p.GEOM_BOX, halfExtents=[cw / 2, ch / 2, cl / 2],
                                          rgbaColor=(*CONNECTOR_COLOUR, 1.0), **kw)
                ids.append(p.createMultiBody(0, -1, box, (w.seg_pos[row] + R[:, 2] * g.connector_z).tolist(),
                                             w.seg_quat[row].tolist(), **kw))
            self.cables.append(CableBodies(index, ids, geom))

    # -- stepping and state ---------------------------------------------------------------------

    def read_bodies(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        p, kw = self.p, self._kw
        poses = [p.getBasePositionAndOrientation(b, **kw) for b in self.body_ids]
        vels = [p.getBaseVelocity(b, **kw) for b in self.body_ids]
        pos = np.array([x[0] for x in poses]).reshape(-1, 3)
        quat = np.array([x[1] for x in poses]).reshape(-1, 4)
        lin = np.array([v[0] for v in vels]).reshape(-1, 3)
        ang = np.array([v[1] for v in vels]).reshape(-1, 3)
        return pos, quat, lin, ang

    def step(self, n: int = 1) -> None:
        if not self.physics:
            raise RuntimeError("a render-only cell cannot step")
        p, kw = self.p, self._kw
        torque_frame = p.WORLD_FRAME
        for _ in range(n):
            for body, driven, mirror in self._mirrored:
                q = p.getJointState(body, driven, **kw)[0]
                p.setJointMotorControl2(body, mirror, p.POSITION_CONTROL, targetPosition=q, force=MIRROR_FORCE,
                                        positionGain=1.0, **kw)
            if self.body_ids:
                quat = np.array([p.getBasePositionAndOrientation(b, **kw)[1] for b in self.body_ids])
                ang = np.array([p.getBaseVelocity(b, **kw)[1] for b in self.body_ids])
                for b, t in zip(self.body_ids, self.springs.torques(quat, ang).tolist()):
                    p.applyExternalTorque(b, -1, t, torque_frame, **kw)
            p.stepSimulation(**kw)
            for hook in self.after_step:
                hook()

    def kinetic_energy(self) -> float:
        """Translational kinetic energy of the cables, J."""
        if not self.cables:
            return 0.0
        _, _, lin, _ = self.read_bodies()
        masses = np.concatenate([[g.mass for g in c.geometry] for c in self.cables])
        return float(0.5 * (masses * (lin**2).sum(1)).sum())

    def set_cable_damping(self, linear: float, angular: float) -> None:
        for b in self.body_ids:
            self.p.changeDynamics(b, -1, linearDamping=linear, angularDamping=angular, **self._kw)

    def cable_nodes(self) -> list[np.ndarray]:
        """Each cable's centreline: its (n_segments + 1) joint nodes, world frame."""
        if not self.physics:
            return world_centrelines(self.world)
        pos, quat, _, _ = self.read_bodies()
        rows = np.cumsum([0] + [len(c.body_ids) for c in self.cables])
        return [centreline(pos[a:b], quat[a:b], c.geometry) for c, a, b in zip(self.cables, rows, rows[1:])]

    def joint_stretch(self) -> float:
        """Largest gap at a segment joint, as a fraction of the segment length."""
        pos, quat, _, _ = self.read_bodies()
        rows = np.cumsum([0] + [len(c.body_ids) for c in self.cables])
        worst = 0.0
        for cable, a, b in zip(self.cables, rows, rows[1:]):
            back, front = segment_ends(pos[a:b], quat[a:b], cable.geometry)
            gap = np.linalg.norm(front[:-1] - back[1:], axis=1) / cable.geometry[0].length
            worst = max(worst, float(gap.max(initial=0.0)))
        return worst

    def robot_q(self) -> dict[str, list[float]]:
        p, kw = self.p, self._kw
        return {
            name: [float(p.getJointState(body, j, **kw)[0]) for j in self.arm_joints(name)]
            for name, body in self.robot_ids.items()
        }

    def to_world(self, removed: list[int] | None = None, **changes) -> World:
        """The world as it is now; ``removed`` cables leave the physics from then on (their last
        state is kept, and they are no longer built)."""
        pos, quat, lin, ang = self.read_bodies()
        built = np.concatenate(
            [np.full(len(c.body_ids), c.index, np.int32) for c in self.cables] or [np.zeros(0, np.int32)]
        )
        w = self.world
        # every cable's rows in cable order: the built ones as they are now, the others as saved
        seg_cable, P, Q, L, A = [], [], [], [], []
        for index in range(len(w.cables)):
            now = built == index
            if now.any():
                rows = (pos[now], quat[now], lin[now], ang[now])
            else:
                old = w.seg_cable == index
                rows = (w.seg_pos[old], w.seg_quat[old], np.zeros_like(w.seg_pos[old]), np.zeros_like(w.seg_pos[old]))
            seg_cable.append(np.full(len(rows[0]), index, np.int32))
            for acc, r in zip((P, Q, L, A), rows):
                acc.append(r)

        def cat(parts, width):
            return np.concatenate(parts) if parts else np.zeros((0, width))

        return dataclasses.replace(
            w, seg_cable=np.concatenate(seg_cable) if seg_cable else np.zeros(0, np.int32), seg_pos=cat(P, 3),
            seg_quat=cat(Q, 4), seg_linvel=cat(L, 3), seg_angvel=cat(A, 3),
            robot_q=self.robot_q(), gripper_opening=self.gripper_opening(),
            gripper_command=dict(self.gripper_command),
            removed=sorted(set(w.removed) | set(removed or [])), **changes,
        )

    def cables_raised(self, above: float, entirely: bool) -> list[int]:
        """Cables (built ones) with every node (``entirely``) or some node above height ``above``."""
        test = np.all if entirely else np.any
        return [c.index for c, nodes in zip(self.cables, self.cable_nodes()) if test(nodes[:, 2] > above)]

    def cables_out_of_bin(self) -> list[int]:
        """Cables (built ones) out of the bin (``dlo.sim.truth.out_of_bin``)."""
        from dlo.sim.truth import out_of_bin

        return [self.cables[k].index for k in out_of_bin(self.world.bin, self.cable_nodes())]

    # -- the interface shared with the real cell ----------------------------------------------------

    def arm(self, robot: str, rng: np.random.Generator, joint_speed: float = 1.2, linear_speed: float = 0.25,
            kinematics=None):
        from dlo.model.kinematics import Arm
        from dlo.sim.robot import SimArm

        kin = kinematics or Arm.for_robot(self.world.robot(robot))
        return SimArm(self, robot, kin, rng, joint_speed=joint_speed, linear_speed=linear_speed)

    def frame(self, camera: str, seed: int = 0):
        """The camera's RGB-D frame now: the scene as it stands rendered, through the camera's
        sensor model drawn from ``seed`` (dlo/sim/camera.py; the capture stage's frames, mid-stage)."""
        from dlo.sim.camera import render, sensed_frame

        cam = self.world.camera(camera)
        rgb, depth, _ = render(self.client, cam)
        return sensed_frame(self.world, cam, rgb, depth, cam.noise, seed)

    def tactile_frame(self, robot: str, sensing):
        """The robot's ViTac frame now, rendered from the true state (dlo/sim/tactile.py)."""
        from dlo.sim.tactile import sense

        return sense(self.to_world(), robot, sensing)[0]

    def contact_watch(self, robots: list[str]):
        """Every contact of these robots that is not part of the task, from now on (truth)."""
        from dlo.sim.contacts import ContactWatch

        return ContactWatch(self, robots)

    def move_together(self, arms, paths, steps_per_leg: int) -> None:
        from dlo.sim.robot import move_together

        move_together(arms, paths, steps_per_leg)

    def body_to_cable(self) -> dict[int, int]:
        return {b: c.index for c in self.cables for b in c.body_ids}

    def close(self) -> None:
        if self.client is not None:
            self.p.disconnect(self.client)
            self.client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
