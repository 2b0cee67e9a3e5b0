"""The real cell: vendor drivers behind the simulated cell's interfaces (dlo/model/cell.py).

One module per device, each importing its vendor package only inside the function that talks to
the device, so `dlo` and the simulated cell run without the `real` extra:

* ``ur.py``      UR10e over RTDE (``ur-rtde``) and its Robotiq 2F-85 through the controller's
                 URCap socket (port 63352, plain text: no package).
* ``franka.py``  the Pandas and their Franka Hands with ``panda-python`` (why not franky: there).
* ``realsense.py`` the inclined RealSense D435 with ``pyrealsense2``.
* ``gelsight.py`` the GelSight Mini ViTac fingers as UVC cameras through OpenCV (a core dependency).
* ``bota.py``    the Bota SensONE wrist F/T sensor over its serial protocol (``pyserial``).
* ``rc_visard.py`` the top rc_visard 65c: REST API (stdlib) and GenICam images (``harvesters``).
* ``check.py``   `dlo cell check`: which of them answer.

Every motion goes through ``safety.Gate``: it checks joint limits, the workspace box and the
speeds, and sends only with ``execute=True``; otherwise it prints what it would have sent. The
drivers get their transport (vendor module, socket, serial port) injected, which is how the
tests run them against recording fakes.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from dlo.errors import ActionError

EXTRA = "pip install -e '.[real]'"


class MissingPackage(ActionError):
    """A driver's vendor package is not installed: the message names the extra that brings it."""


def vendor(module: str, package: str) -> ModuleType:
    """Import a vendor module, or fail with the pip line that installs it."""
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as e:
        if e.name and module.split(".")[0] == e.name.split(".")[0]:
            raise MissingPackage(f"{package} is not installed; install the real-cell drivers with: {EXTRA}") from None
        raise MissingPackage(f"{package} does not import: it needs {e.name!r} ({EXTRA} installs the Python "
                             f"ones)") from None
    except ImportError as e:  # a compiled module whose system library is missing (pyrealsense2: libusb)
        raise MissingPackage(f"{package} is installed but does not import: {e}") from None
