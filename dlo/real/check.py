"""`dlo cell check`: which of the cell's devices answer.

Each configured device gets one read-only request over its own interface (nothing here moves
or reconfigures anything), all in parallel, each within the timeout. A device counts as
answering only when that request returned an answer from it; a refused connection, a timeout,
a missing vendor package or a reply that does not parse are reported as not answering, with
the reason. Probe threads are daemons: a vendor call that hangs past the deadline is reported
and abandoned, and cannot keep the command from exiting.
"""

from __future__ import annotations

import dataclasses
import socket
import threading
import time
from typing import Callable

import numpy as np

from dlo.errors import DloError
from dlo.real import MissingPackage, vendor
from dlo.real.config import CellConfig

RTDE_PORT = 30004  # UR controller: RTDE
FRANKA_COMMAND_PORT = 1337  # libfranka's robot command port (the gripper's is 1338)
FRANKA_GRIPPER_PORT = 1338


@dataclasses.dataclass
class DeviceStatus:
    device: str
    address: str
    answered: bool
    detail: str


def tcp_open(host: str, port: int, timeout: float) -> None:
    try:
        with socket.create_connection((host, port), timeout):
            pass
    except OSError as e:
        raise DloError(f"no connection to port {port}: {e.strerror or e}") from None


def _package(module: str, package: str) -> str | None:
    try:
        vendor(module, package)
    except MissingPackage as e:
        return str(e)
    return None


def _tcp_then_vendor(host: str, port: int, timeout: float, module: str, package: str) -> None:
    """A fast TCP probe first (a vendor constructor may block long on an absent host), and the
    missing package named either way."""
    missing = _package(module, package)
    try:
        tcp_open(host, port, timeout)
    except DloError as e:
        raise DloError(str(e) + (f"; {missing}" if missing else "")) from None
    if missing:
        raise DloError(f"port {port} is open, but {missing}")


def probe_ur(host: str, timeout: float) -> str:
    _tcp_then_vendor(host, RTDE_PORT, timeout, "rtde_receive", "ur-rtde")
    r = vendor("rtde_receive", "ur-rtde").RTDEReceiveInterface(host)
    try:
        q = np.asarray(r.getActualQ(), float)
        mode, safety = r.getRobotMode(), r.getSafetyMode()
    finally:
        r.disconnect()
    if q.shape != (6,):
        raise DloError(f"RTDE answered {q.size} joint angles")
    return f"RTDE: q [{' '.join(f'{v:+.3f}' for v in q)}] rad, robot mode {mode}, safety mode {safety}"


def probe_robotiq(host: str, port: int, timeout: float) -> str:
    from dlo.real.ur import Robotiq2F85

    g = Robotiq2F85(host, port, timeout=timeout)
    try:
        sta, pos, flt = g.get("STA"), g.get("POS"), g.get("FLT")
    finally:
        g.close()
    return f"STA {sta} ({'active' if sta == 3 else 'not activated'}), POS {pos}, FLT {flt}"


def probe_panda(host: str, timeout: float) -> str:
    _tcp_then_vendor(host, FRANKA_COMMAND_PORT, timeout, "panda_py", "panda-python")
    q = np.asarray(vendor("panda_py", "panda-python").Panda(host).q, float).reshape(-1)
    return f"FCI: q [{' '.join(f'{v:+.3f}' for v in q)}] rad"


def probe_franka_hand(host: str, timeout: float) -> str:
    _tcp_then_vendor(host, FRANKA_GRIPPER_PORT, timeout, "panda_py.libfranka", "panda-python")
    width = float(vendor("panda_py.libfranka", "panda-python").Gripper(host).read_once().width)
    return f"width {1000 * width:.1f} mm"


def probe_realsense(serial: str, timeout: float) -> str:
    from dlo.real.realsense import devices

    found = devices(vendor("pyrealsense2", "pyrealsense2"))
    for d in found:
        if d["serial"] == serial:
            return f"{d['name']}, firmware {d['firmware']}"
    raise DloError(f"not on USB ({len(found)} RealSense device(s) found: "
                   f"{', '.join(d['serial'] for d in found) or 'none'})")


def probe_gelsight(index: int, timeout: float) -> str:
    import cv2

    from dlo.real.gelsight import device_name, open_capture

    name = device_name(index)
    if name is None:
        raise DloError(f"/dev/video{index} does not exist")
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    try:
        cap = open_capture(cv2, index)
        try:
            ok, frame = cap.read() if cap.isOpened() else (False, None)
        finally:
            cap.release()
    finally:
        cv2.utils.logging.setLogLevel(level)
    if not ok or frame is None:
        raise DloError(f"/dev/video{index} ({name}) gave no frame")
    return f"{name}: {frame.shape[1]} x {frame.shape[0]} frame"


def probe_bota(port: str, baud: int, timeout: float) -> str:
    from dlo.real.bota import BotaSensONE

    missing = _package("serial", "pyserial")
    if missing:
        raise DloError(missing)
    sensor = BotaSensONE(port, baud, timeout=timeout)
    try:
        r = sensor.read()
    finally:
        sensor.close()
    f = r.wrench
    return f"streaming: F ({f[0]:+.2f}, {f[1]:+.2f}, {f[2]:+.2f}) N, {r.temperature:.1f} C"


def probe_rc_visard(host: str, timeout: float) -> str:
    from dlo.real.rc_visard import system_info

    info = system_info(host, timeout)
    firmware = info.get("firmware", {}).get("active_image", {}).get("image_version", "?")
    return f"serial {info['serial']}, firmware {firmware}, ready {info.get('ready')}"


def probes(cfg: CellConfig) -> list[tuple[str, str, Callable[[float], str]]]:
    """(device, address, probe(timeout)) for every device the config names."""
    out = []
    ur = cfg.ur
    if ur.host:
        out.append((f"{ur.robot} arm (UR RTDE)", f"{ur.host}:{RTDE_PORT}", lambda t: probe_ur(ur.host, t)))
        if ur.gripper:
            out.append((f"{ur.robot} gripper (Robotiq 2F-85)", f"{ur.host}:{ur.gripper_port}",
                        lambda t: probe_robotiq(ur.host, ur.gripper_port, t)))
    for p in cfg.pandas:
        if p.host:
            out.append((f"{p.robot} arm (Franka FCI)", f"{p.host}:{FRANKA_COMMAND_PORT}",
                        lambda t, h=p.host: probe_panda(h, t)))
            if p.gripper:
                out.append((f"{p.robot} gripper (Franka Hand)", f"{p.host}:{FRANKA_GRIPPER_PORT}",
                            lambda t, h=p.host: probe_franka_hand(h, t)))
    rs = cfg.realsense
    if rs.serial:
        out.append((f"{rs.camera} camera (RealSense D435)", f"USB serial {rs.serial}",
                    lambda t: probe_realsense(rs.serial, t)))
    for g in cfg.gelsight:
        if g.device >= 0:
            out.append((f"{g.robot} ViTac (GelSight Mini)", f"/dev/video{g.device}",
                        lambda t, i=g.device: probe_gelsight(i, t)))
    b = cfg.bota
    if b.port:
        out.append((f"{b.robot} F/T (Bota SensONE)", b.port, lambda t: probe_bota(b.port, b.baud, t)))
    rc = cfg.rc_visard
    if rc.host:
        out.append((f"{rc.camera} camera (rc_visard)", f"http://{rc.host}/api", lambda t: probe_rc_visard(rc.host, t)))
    return out


def check_cell(cfg: CellConfig, timeout: float | None = None) -> list[DeviceStatus]:
    timeout = cfg.timeout if timeout is None else timeout
    todo = probes(cfg)
    results: list[DeviceStatus | None] = [None] * len(todo)

    def run(i: int, device: str, address: str, probe) -> None:
        try:
            results[i] = DeviceStatus(device, address, True, probe(timeout))
        except Exception as e:  # any failure of a probe is that device not answering, with its reason
            reason = str(e) if isinstance(e, DloError) else f"{type(e).__name__}: {e}"
            results[i] = DeviceStatus(device, address, False, reason)

    threads = [threading.Thread(target=run, args=(i, *t), daemon=True) for i, t in enumerate(todo)]
    for t in threads:
        t.start()
    deadline = time.monotonic() + timeout + 1.0  # the probes' own timeouts, plus their set-up
    for t in threads:
        t.join(max(0.0, deadline - time.monotonic()))
    return [r if r is not None else DeviceStatus(d, a, False, f"no answer within {timeout:g} s")
            for r, (d, a, _) in zip(results, todo)]
