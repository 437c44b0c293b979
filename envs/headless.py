"""Pick a headless OpenGL backend for MuJoCo before it is imported (there is no X display)."""

from __future__ import annotations

import ctypes.util
import os


def choose_headless_gl() -> None:
    """EGL, else OSMesa, whichever library is installed; an explicit MUJOCO_GL wins.

    With neither, rendering (the hand's frame strips) fails with a warning; physics still runs.
    """
    if "MUJOCO_GL" in os.environ:
        return
    for backend, library in (("egl", "EGL"), ("osmesa", "OSMesa")):
        if ctypes.util.find_library(library):
            os.environ["MUJOCO_GL"] = backend
            return
