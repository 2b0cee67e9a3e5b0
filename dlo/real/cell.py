"""The real cell put together: the world's robots and cameras, each behind the driver that the cell
config names, every arm sharing one safety gate. The counterpart of ``dlo.sim.cell.SimCell`` for
the stages that act (capture, capture-tactile, pick, move, handover, mount): both offer

* ``arm(robot, rng=None, joint_speed=..., linear_speed=...)``: SimArm's interface (dlo/model/cell.py);
* ``frame(camera)``, ``tactile_frame(robot, sensing)``: a camera's RGB-D frame, a ViTac frame;
* ``move_together(arms, paths, steps_per_leg)``: two arms along joint paths in step;
* ``contact_watch(robots)``: the simulator's record of unplanned contacts; here a stand-in that
  keeps the phase names a stage sets and finds nothing (no truth of contacts on a real cell);
* ``to_world()``: the world as the cell stands now (here: the calibration with the arms' joint
  angles and jaws as read, or as commanded in a dry run);
* ``simulated``: False here, so that a stage leaves out what only the simulator knows.

Time in ``move_together`` is counted in the world's timestep (``world.sim.timestep``), the unit the
stages' motions are timed in, simulated or not.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from dlo.errors import ActionError, InputError
from dlo.images import read_image
from dlo.real.config import CellConfig
from dlo.real.safety import Gate
from dlo.schema import Frame, TactileFrame, World


class RealCell:
    simulated = False

    def __init__(self, world: World, config: CellConfig, gate: Gate, rtde=None, panda_py=None, arms=None,
                 cameras=None, tactile=None):
        """``rtde``/``panda_py``: the vendor adapters (dlo/real/ur.py ``RTDE``, dlo/real/franka.py
        ``PandaPy``); ``arms``/``cameras``/``tactile``: drivers by robot or camera name. None for the
        real devices; the tests pass drivers on recording fakes."""
        self.world, self.config, self.gate = world, config, gate
        self._rtde, self._panda_py = rtde, panda_py
        self._cameras = dict(cameras or {})
        self._tactile = dict(tactile or {})
        self._arms: dict[str, object] = dict(arms or {})
        self._open: list = []
        self._t0 = time.monotonic()

    # -- devices ---------------------------------------------------------------------------------

    def arm(self, robot: str, rng=None, joint_speed: float | None = None, linear_speed: float | None = None,
            kinematics=None):
        """The robot's driver (one per robot: every stage's motions of it go through one object);
        ``rng`` is the simulated sensors' noise, unused here."""
        if robot not in self._arms:
            self._arms[robot] = self._make_arm(robot, kinematics)
        arm = self._arms[robot]
        if joint_speed is not None:
            arm.joint_speed = joint_speed
        if linear_speed is not None:
            arm.linear_speed = linear_speed
        return arm

    def _make_arm(self, robot: str, kinematics=None):
        spec = self.world.robot(robot)
        cfg = self.config
        if spec.model == "ur10e":
            if cfg.ur.robot != robot or not cfg.ur.host:
                raise InputError(f"robot {robot!r}: the cell config has no UR controller for it (ur.robot, ur.host)")
            from dlo.real.ur import URArm

            ft = None
            if cfg.bota.port and cfg.bota.robot == robot:
                from dlo.real.bota import BotaSensONE

                ft = BotaSensONE(cfg.bota.port, cfg.bota.baud, cfg.bota.sinc_length, cfg.timeout)
            arm = URArm(spec, cfg.ur, self.gate, rtde=self._rtde, ft=ft, kinematics=kinematics)
        elif spec.model == "panda":
            match = [p for p in cfg.pandas if p.robot == robot and p.host]
            if not match:
                raise InputError(f"robot {robot!r}: the cell config has no [[pandas]] entry with a host for it")
            from dlo.real.franka import PandaArm

            arm = PandaArm(spec, match[0], self.gate, panda_py=self._panda_py, kinematics=kinematics)
        else:
            raise InputError(f"robot {robot!r}: no real driver for model {spec.model!r}")
        self._open.append(arm)
        return arm

    def camera(self, name: str):
        if name in self._cameras:
            return self._cameras[name]
        spec = self.world.camera(name)
        cfg = self.config
        if cfg.realsense.camera == name and cfg.realsense.serial:
            from dlo.real.realsense import RealSense

            return RealSense(spec, cfg.realsense, timeout=cfg.timeout)
        if cfg.rc_visard.camera == name and cfg.rc_visard.host:
            from dlo.real.rc_visard import RcVisard

            return RcVisard(spec, cfg.rc_visard, timeout=cfg.timeout)
        raise InputError(f"camera {name!r}: the cell config names no device for it")

    def tactile(self, robot: str):
        if robot in self._tactile:
            return self._tactile[robot]
        spec = self.world.robot(robot)
        if spec.gripper is None or not spec.gripper.vitac_finger:
            raise ActionError(f"robot {robot!r} has no ViTac finger in the world")
        for g in self.config.gelsight:
            if g.robot == robot and g.device >= 0:
                from dlo.real.gelsight import GelSightMini

                sensor = GelSightMini(g, spec.gripper.vitac.resolution)
                self._open.append(sensor)
                self._tactile[robot] = sensor
                return sensor
        raise InputError(f"robot {robot!r}: the cell config has no [[gelsight]] device for it")

    # -- what the stages read ----------------------------------------------------------------------

    def frame(self, camera: str, seed: int = 0) -> Frame:
        """One RGB-D frame, with the bin's outline from the calibration (as the simulated capture);
        ``seed`` draws the simulated sensor's noise, unused here."""
        from dlo.calibration import bin_floor, bin_floor_polygon

        self.gate.reading(f"the {camera} camera's image")
        frame = self.camera(camera).capture()
        T = np.asarray(frame.T_world_camera, float)
        frame.workspace = bin_floor_polygon(self.world, frame.intrinsics, T)
        frame.workspace_floor = bin_floor(self.world).round(6).tolist()
        return frame

    def tactile_frame(self, robot: str, sensing=None) -> TactileFrame:
        """The finger's ViTac image against its recorded reference, the jaws and the TCP from the
        encoders at the same moment; ``sensing`` is the simulated sensor's model, unused here."""
        from dlo.model.gel import gel_pose

        self.gate.reading(f"the {robot}'s ViTac image")
        spec = self.world.robot(robot)
        sensor = self.tactile(robot)
        reference = self._reference(robot, sensor)
        arm = self.arm(robot)
        image = sensor.image()
        opening, T_tcp = arm.opening(), arm.tcp()
        return TactileFrame(robot=robot, gripper=spec.gripper, opening=round(float(opening), 6),
                            T_world_tcp=T_tcp.round(12).tolist(),
                            T_tcp_gel=gel_pose(spec.gripper.vitac, opening).round(12).tolist(), source="real",
                            stamp=time.time(), image=image, reference=reference)

    def _reference(self, robot: str, sensor) -> np.ndarray:
        import cv2

        path = next((g.reference for g in self.config.gelsight if g.robot == robot), "")
        if not path:
            raise InputError(f"robot {robot!r}: its [[gelsight]] has no reference image; record one with the jaws "
                             f"open: dlo cell tactile-reference --robot {robot}")
        try:
            bgr = read_image(path, cv2.IMREAD_COLOR)
        except InputError:
            raise InputError(f"{path}: cannot read the ViTac reference image of the {robot}") from None
        reference = np.ascontiguousarray(bgr[:, :, ::-1])
        width, height = sensor.resolution
        if reference.shape[:2] != (height, width):
            raise InputError(f"{path}: the reference is {reference.shape[1]} x {reference.shape[0]}, the {robot}'s "
                             f"ViTac images {width} x {height}")
        return reference

    def to_world(self, removed: list[int] | None = None, **changes) -> World:
        """The calibration world with the joint angles and jaws of every arm a stage used."""
        import dataclasses

        q, opening, command = dict(self.world.robot_q), dict(self.world.gripper_opening), \
            dict(self.world.gripper_command)
        for name, arm in self._arms.items():
            q[name] = [round(float(v), 9) for v in arm.q()]
            if self.world.robot(name).gripper is not None and arm.has_jaws():
                opening[name] = round(float(arm.opening()), 6)
                if arm.jaw_command is not None:
                    command[name] = round(float(arm.jaw_command), 6)
        return dataclasses.replace(self.world, robot_q=q, gripper_opening=opening, gripper_command=command, **changes)

    def contact_watch(self, robots: list[str]) -> "NoContactWatch":
        return NoContactWatch()

    def check_stands(self, robot: str, q_world, tolerance: float = 0.02) -> None:
        """Refuse to act when the robot stands elsewhere than the world has it: a stage plans from
        the world's joint angles (the last stage's, or `dlo cell world`'s), and a plan made for
        another configuration must not be sent."""
        q = self.arm(robot).q()
        off = float(np.max(np.abs(q - np.asarray(q_world, float))))
        if off > tolerance:
            raise InputError(f"the {robot} stands {off:.3f} rad from where the world has it (more than {tolerance}); "
                             "use the world the last stage wrote, or record the cell as it stands: dlo cell world")

    def elapsed(self) -> float:
        return time.monotonic() - self._t0

    # -- acting ------------------------------------------------------------------------------------

    def move_together(self, arms, paths, steps_per_leg: int) -> None:
        """Arms along joint paths of equal length at once: every arm's motion is checked before
        any is sent, then each streams from its own thread (their controllers are apart)."""
        if len({len(p) for p in paths}) != 1:
            raise ValueError("the arms' paths differ in length")
        leg_time = steps_per_leg * self.world.sim.timestep
        motions = [arm.plan_sweep(path, leg_time) for arm, path in zip(arms, paths)]
        if not self.gate.execute:
            for arm, motion in zip(arms, motions):
                arm.send_sweep(motion)
            return
        errors: list[Exception] = []

        def run(arm, motion) -> None:
            try:
                arm.send_sweep(motion)
            except Exception as e:  # reported below, after both threads ended
                errors.append(e)

        threads = [threading.Thread(target=run, args=(a, m)) for a, m in zip(arms, motions)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        if errors:
            raise errors[0]

    def close(self) -> None:
        for device in self._open:
            device.close()
        self._open.clear()
        self._arms.clear()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def calibration_world(world: World) -> World:
    """A real cell's world from any world of the same cell: its geometry and calibration (robots,
    cameras, bin, clips, the cables' kind), none of the simulated state."""
    import dataclasses

    return dataclasses.replace(
        world, backend="real", robot_q={}, gripper_opening={}, gripper_command={}, removed=[], settle={},
        seg_cable=world.seg_cable[:0], seg_pos=world.seg_pos[:0], seg_quat=world.seg_quat[:0],
        seg_linvel=world.seg_linvel[:0], seg_angvel=world.seg_angvel[:0])


class NoContactWatch:
    def __init__(self) -> None:
        self.phase = "idle"
        self.grasping: set[str] = set()
        self.letting_go: set[str] = set()

    def collisions(self) -> list:
        return []


def move_tcp(arm, T_world_target, speed: float | None = None) -> None:
    """One joint motion of ``arm`` that brings its TCP to ``T_world_target``: IK from where the
    arm stands (its present branch), then ``follow`` through the gate."""
    q0 = arm.q()
    r = arm.kin.ik(T_world_target, q0)
    if r.q is None:
        p = T_world_target[:3, 3]
        raise ActionError(f"{arm.name}: no IK solution for the TCP at ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) "
                          f"(best {1000 * r.position_error:.1f} mm, {r.rotation_error:.3f} rad off)")
    arm.follow([r.q], speed)
