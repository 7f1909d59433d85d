"""The physical world: room, furniture, target, drones, dynamics, cameras. No RL words here.

Conventions (said once, converted at the edges):

* World frame: x forward (away from the start wall), y left, z up; metres, seconds, radians.
  The room is centred on the origin in x and y, the floor is z = 0.
* Quaternions are (w, x, y, z), as MuJoCo.
* Arrays are batched ``[E, N, ...]``: E environments, N drones.
* Images are uint8 ``[E, N, H, W, 3]`` as rendered (``World.render``); the env layer transposes
  to channels-first. The MuJoCo Warp backend (``SimConfig.backend = "warp"``, :mod:`acemsl.sim.warp`)
  returns them as torch tensors on its device.

Headless rendering backend: ``MUJOCO_GL`` is honoured when set; otherwise EGL is chosen when
libEGL is installed (Mesa llvmpipe on CPU, the NVIDIA driver on GPU), else OSMesa. This must
happen before the first ``import mujoco``, which is why it lives here.
"""

from __future__ import annotations

import ctypes.util
import os


def _choose_gl_backend() -> str:
    if os.environ.get("MUJOCO_GL"):
        return os.environ["MUJOCO_GL"]
    if ctypes.util.find_library("EGL"):
        backend = "egl"
    elif ctypes.util.find_library("OSMesa"):
        backend = "osmesa"
    else:  # let MuJoCo report a clear error when a renderer is first created
        backend = "egl"
    os.environ["MUJOCO_GL"] = backend
    if backend == "osmesa":
        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    return backend


GL_BACKEND = _choose_gl_backend()


def __getattr__(name: str):  # lazy: importing the geometry must not open a GL context
    if name == "World":
        from acemsl.sim.world import World

        return World
    raise AttributeError(name)


__all__ = ["World", "GL_BACKEND"]
