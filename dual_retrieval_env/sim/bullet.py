"""The pybullet import, silenced, and the pybullet helpers that need no client.

Sim layer (``docs/design.md``): with :mod:`dual_retrieval_env.sim.client` and
:mod:`dual_retrieval_env.sim.bodies`, the only modules that touch pybullet.
:func:`quiet_native_output` is the one place that silences pybullet's C-level
output (its build time and ``argv[0]`` on import and connect).
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator, Sequence

import numpy as np


@contextlib.contextmanager
def quiet_native_output() -> Iterator[None]:
    """Silence C-level stdout/stderr (pybullet prints its build time and argv[0])."""
    try:
        sys.stdout.flush(), sys.stderr.flush()
        saved = [os.dup(1), os.dup(2)]
    except (OSError, ValueError):  # no real file descriptors (e.g. captured streams)
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1), os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved[0], 1), os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)


with quiet_native_output():
    import pybullet
    import pybullet_data
    from pybullet_utils import bullet_client

__all__ = ["bullet_client", "display_available", "pybullet", "pybullet_data", "quiet_native_output"]


def display_available() -> bool:
    """Whether pybullet's GUI can open a window here.

    Why: on Linux pybullet's GUI connection opens an X11 display and, when there is
    none, exits the whole process with status 1 and no message. So before a GUI
    connect the X display named by ``DISPLAY`` is opened (and closed) through Xlib
    with ctypes; an unset ``DISPLAY``, a missing libX11 or a display that does not
    answer all mean no. Other platforms (macOS, Windows) have a window system.
    """
    if not sys.platform.startswith("linux"):
        return True
    name = os.environ.get("DISPLAY")
    if not name:
        return False
    import ctypes
    import ctypes.util

    lib = ctypes.util.find_library("X11")
    if lib is None:
        return False
    try:
        x11 = ctypes.CDLL(lib)
    except OSError:
        return False
    x11.XOpenDisplay.restype = ctypes.c_void_p
    x11.XOpenDisplay.argtypes = [ctypes.c_char_p]
    x11.XCloseDisplay.argtypes = [ctypes.c_void_p]
    handle = x11.XOpenDisplay(name.encode())
    if not handle:
        return False
    x11.XCloseDisplay(handle)
    return True


def connection_is_open(client_id: int) -> bool:
    """Whether the pybullet physics server ``client_id`` is still connected."""
    return bool(pybullet.getConnectionInfo(physicsClientId=client_id)["isConnected"])


def open_connections(max_id: int = 64) -> list[int]:
    """Ids of all pybullet connections currently open in this process (for tests)."""
    return [i for i in range(max_id) if connection_is_open(i)]


def multiply_transforms(p1, q1, p2, q2) -> tuple[np.ndarray, np.ndarray]:
    """Compose two rigid transforms (position, quaternion)."""
    pos, quat = pybullet.multiplyTransforms(list(p1), list(q1), list(p2), list(q2))
    return np.array(pos), np.array(quat)


def invert_transform(p1, q1) -> tuple[np.ndarray, np.ndarray]:
    """Invert a rigid transform (position, quaternion)."""
    pos, quat = pybullet.invertTransform(list(p1), list(q1))
    return np.array(pos), np.array(quat)


def quat_from_matrix(m: np.ndarray) -> np.ndarray:
    """Quaternion (x, y, z, w) of a 3x3 rotation matrix."""
    m = np.asarray(m, dtype=float)
    w = np.sqrt(max(0.0, 1 + m[0, 0] + m[1, 1] + m[2, 2])) / 2
    x = np.copysign(np.sqrt(max(0.0, 1 + m[0, 0] - m[1, 1] - m[2, 2])) / 2, m[2, 1] - m[1, 2])
    y = np.copysign(np.sqrt(max(0.0, 1 - m[0, 0] + m[1, 1] - m[2, 2])) / 2, m[0, 2] - m[2, 0])
    z = np.copysign(np.sqrt(max(0.0, 1 - m[0, 0] - m[1, 1] + m[2, 2])) / 2, m[1, 0] - m[0, 1])
    q = np.array([x, y, z, w])
    return q / np.linalg.norm(q)


def matrix_from_quat(q: Sequence[float]) -> np.ndarray:
    """3x3 rotation matrix of a quaternion (x, y, z, w)."""
    return np.array(pybullet.getMatrixFromQuaternion(list(q))).reshape(3, 3)
