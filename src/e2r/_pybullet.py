"""Import pybullet without its "pybullet build time" banner (printed by its C code at import)."""

from __future__ import annotations

import os
import sys


def _import_quietly():
    """Import pybullet with file descriptors 1 and 2 pointed at /dev/null, then restore them."""
    try:
        fds = [sys.stdout.fileno(), sys.stderr.fileno()]
    except (AttributeError, OSError, ValueError):  # streams replaced (pytest capture, notebooks)
        import pybullet

        return pybullet
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(fd) for fd in fds]
    try:
        with open(os.devnull, "w") as null:
            for fd in fds:
                os.dup2(null.fileno(), fd)
            import pybullet

            try:  # flush C's stdio buffers while they still point to /dev/null
                import ctypes

                ctypes.CDLL(None).fflush(None)
            except (OSError, AttributeError):
                pass
    finally:
        for fd, s in zip(fds, saved):
            os.dup2(s, fd)
            os.close(s)
    return pybullet


pb = _import_quietly()
