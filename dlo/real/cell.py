"""The real cell put together: the world's robots and cameras, each behind the driver that the cell
config names, every arm sharing one safety gate. The counterpart of ``dlo.sim.cell.SimCell``
for the stages that act: ``RealCell(world, config, gate).arm("ur10e")`` has SimArm's methods.
"""

from __future__ import annotations

from dlo.errors import ActionError, InputError
from dlo.real.config import CellConfig
from dlo.real.safety import Gate
from dlo.schema import World


class RealCell:
    def __init__(self, world: World, config: CellConfig, gate: Gate, rtde=None, panda_py=None):
        """``rtde``/``panda_py``: the vendor adapters (dlo/real/ur.py ``RTDE``, dlo/real/franka.py
        ``PandaPy``); None for the real packages."""
        self.world, self.config, self.gate = world, config, gate
        self._rtde, self._panda_py = rtde, panda_py
        self._open: list = []

    def arm(self, robot: str):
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
            arm = URArm(spec, cfg.ur, self.gate, rtde=self._rtde, ft=ft)
        elif spec.model == "panda":
            match = [p for p in cfg.pandas if p.robot == robot and p.host]
            if not match:
                raise InputError(f"robot {robot!r}: the cell config has no [[pandas]] entry with a host for it")
            from dlo.real.franka import PandaArm

            arm = PandaArm(spec, match[0], self.gate, panda_py=self._panda_py)
        else:
            raise InputError(f"robot {robot!r}: no real driver for model {spec.model!r}")
        self._open.append(arm)
        return arm

    def camera(self, name: str):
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
        spec = self.world.robot(robot)
        if spec.gripper is None or not spec.gripper.vitac_finger:
            raise ActionError(f"robot {robot!r} has no ViTac finger in the world")
        for g in self.config.gelsight:
            if g.robot == robot and g.device >= 0:
                from dlo.real.gelsight import GelSightMini

                sensor = GelSightMini(g, spec.gripper.vitac.resolution)
                self._open.append(sensor)
                return sensor
        raise InputError(f"robot {robot!r}: the cell config has no [[gelsight]] device for it")

    def close(self) -> None:
        for device in self._open:
            device.close()
        self._open.clear()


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
