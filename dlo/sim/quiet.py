"""pybullet prints its build time and URDF warnings from C straight to the terminal, which would
corrupt the output of shell pipelines; this silences file descriptors 1 and 2 around such calls
(Python exceptions still propagate and are reported once the descriptors are back)."""

from __future__ import annotations

import contextlib
import os
import sys


@contextlib.contextmanager
def c_stdout_silenced():
    sys.stdout.flush()
    sys.stderr.flush()
    saved = {fd: os.dup(fd) for fd in (1, 2)}
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        for fd in saved:
            os.dup2(devnull, fd)
        yield
    finally:
        for fd, copy in saved.items():
            os.dup2(copy, fd)
            os.close(copy)
        os.close(devnull)
