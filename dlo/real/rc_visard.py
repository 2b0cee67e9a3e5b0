"""The top camera over the bin: a Roboception rc_visard 65c, through its two documented interfaces.

* REST API (stdlib HTTP): ``GET http://<host>/api/v2/system`` (``/api/v1`` on old firmware) returns
  the device's serial, host name, firmware and ``ready`` (rc_visard manual, "REST-API interface",
  "System and logs"). That is what `dlo cell check` asks.
* Images over GigE Vision 2.0 / GenICam with ``harvesters`` and a GenTL producer (.cti: e.g. the one
  that Roboception's rc_genicam_api ships; it is not on PyPI, so the cell config names its path).
  GenICam features (rc_visard manual, "GigE Vision 2.0/GenICam image interface"):
  ``ComponentSelector``/``ComponentEnable`` choose the stream (``Intensity``: the rectified left
  image, ``Disparity``: Coord3D_C16); ``DepthQuality`` its resolution; with the Disparity component
  selected, ``Scan3dFocalLength`` (px), ``Scan3dPrinciplePointU/V`` (px), ``Scan3dBaseline`` (m) and
  ``Scan3dCoordinateScale`` (0.0625 px per count) give depth Z = f t / (d scale); d = 0 is invalid.
  The two components are grabbed one after the other (the bin is still while captured); the
  intensity image is resized to the disparity's resolution, so both share one set of intrinsics.
"""

from __future__ import annotations

import json
import urllib.error
import urllib.request

import numpy as np

from dlo.errors import ActionError
from dlo.geometry import Intrinsics
from dlo.real import vendor
from dlo.real.config import RcVisardConfig
from dlo.schema import Frame


def system_info(host: str, timeout: float, urlopen=urllib.request.urlopen) -> dict:
    """The device's answer to GET /api/v2/system (or v1); an ActionError if it does not answer."""
    last = ""
    for version in ("v2", "v1"):
        url = f"http://{host}/api/{version}/system"
        try:
            with urlopen(url, timeout=timeout) as reply:
                info = json.loads(reply.read().decode("utf-8"))
        except urllib.error.HTTPError as e:
            last = f"{url}: HTTP {e.code}"
            if e.code == 404:
                continue
            break
        except (urllib.error.URLError, OSError) as e:
            raise ActionError(f"rc_visard at {host}: {getattr(e, 'reason', e)}") from None
        except ValueError:
            raise ActionError(f"rc_visard at {host}: {url} did not answer JSON") from None
        if not isinstance(info, dict) or "serial" not in info:
            raise ActionError(f"rc_visard at {host}: {url} answered without a serial number")
        return info
    raise ActionError(f"rc_visard at {host}: {last}")


def depth_from_disparity(raw: np.ndarray, focal: float, baseline: float, scale: float) -> np.ndarray:
    d = raw.astype(np.float64) * scale
    with np.errstate(divide="ignore"):
        z = np.where(raw > 0, focal * baseline / np.where(raw > 0, d, 1.0), np.nan)
    return z.astype(np.float32)


class RcVisard:
    def __init__(self, spec, cfg: RcVisardConfig, timeout: float = 3.0, harvesters=None, urlopen=None):
        if not cfg.host:
            raise ActionError(f"camera {spec.name!r}: no rc_visard host in the cell config")
        self.spec, self.cfg, self.timeout = spec, cfg, timeout
        self._harvesters = harvesters
        self._urlopen = urlopen or urllib.request.urlopen

    def info(self) -> dict:
        return system_info(self.cfg.host, self.timeout, self._urlopen)

    def _grab(self, ia, component: str) -> tuple[np.ndarray, str]:
        nm = ia.remote_device.node_map
        for name in ("Intensity", "Disparity"):
            nm.ComponentSelector.value = name
            nm.ComponentEnable.value = name == component
        nm.ComponentSelector.value = component
        ia.start()
        try:
            with ia.fetch(timeout=self.timeout) as buffer:
                c = buffer.payload.components[0]
                data = np.array(c.data, copy=True).reshape(c.height, c.width, -1)
                fmt = c.data_format
        finally:
            ia.stop()
        return data, fmt

    def capture(self) -> Frame:
        if not self.cfg.cti:
            raise ActionError("rc_visard: image capture needs a GenTL producer: set rc_visard.cti in the cell config")
        serial = str(self.info()["serial"])
        harvesters = self._harvesters or vendor("harvesters.core", "harvesters")
        h = harvesters.Harvester()
        try:
            h.add_file(self.cfg.cti)
            h.update()
            try:
                ia = h.create({"serial_number": serial})
            except (ValueError, IndexError) as e:
                raise ActionError(f"rc_visard {serial}: not found through {self.cfg.cti} ({e})") from None
            try:
                nm = ia.remote_device.node_map
                nm.DepthQuality.value = self.cfg.depth_quality
                raw, _ = self._grab(ia, "Disparity")
                nm.ComponentSelector.value = "Disparity"
                f, baseline = float(nm.Scan3dFocalLength.value), float(nm.Scan3dBaseline.value)
                u, v = float(nm.Scan3dPrinciplePointU.value), float(nm.Scan3dPrinciplePointV.value)
                scale = float(nm.Scan3dCoordinateScale.value)
                nm.ComponentSelector.value = "Intensity"
                try:
                    nm.PixelFormat.value = "RGB8"
                except Exception:  # a monochrome rc_visard has no RGB8
                    nm.PixelFormat.value = "Mono8"
                image, fmt = self._grab(ia, "Intensity")
            finally:
                ia.destroy()
        except ActionError:
            raise
        except Exception as e:  # genicam / harvesters raise their own exception types
            raise ActionError(f"rc_visard {serial}: {type(e).__name__}: {e}") from None
        finally:
            h.reset()
        return self.frame(raw[:, :, 0], image, fmt, f, baseline, u, v, scale)

    def frame(self, disparity, image, fmt: str, focal, baseline, u, v, scale) -> Frame:
        import cv2

        height, width = disparity.shape
        if fmt == "Mono8":
            image = np.repeat(image[:, :, :1], 3, axis=2)
        elif fmt != "RGB8":
            raise ActionError(f"rc_visard: intensity pixel format {fmt!r} (expected RGB8 or Mono8)")
        rgb = cv2.resize(np.ascontiguousarray(image, np.uint8), (width, height), interpolation=cv2.INTER_AREA)
        return Frame(camera=self.spec.name, model=self.spec.model,
                     intrinsics=Intrinsics(width, height, focal, focal, u, v),
                     T_world_camera=[list(map(float, r)) for r in self.spec.T_world_camera], source="real",
                     rgb=rgb, depth=depth_from_disparity(disparity, focal, baseline, scale))
