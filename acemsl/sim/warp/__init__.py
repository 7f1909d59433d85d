"""The GPU backend: every environment stepped and drawn at once on a Warp device (MuJoCo Warp).

``SimConfig.backend = "warp"`` builds :class:`~acemsl.sim.warp.world.WarpWorld`, the same
interface as :class:`~acemsl.sim.world.World`: the same room, furniture, target (tag36h11 faces),
drones and cameras from ``sim/model.py``, as ONE MuJoCo Warp model batched over all E
environments, with per-world data for what differs between them (target size, pose and tag faces,
light intensity I_v, drone poses). Dynamics, collision tests and rendering run on the device for
all environments at once; images come back as torch tensors on that device, sharing memory with
Warp (no copy through the host); only the small per-drone state and the step report come back.

Install: ``pip install -e ".[gpu]"`` (``mujoco-warp`` and ``warp-lang``). Nothing imports Warp
unless this backend is chosen. Device: CUDA when present, else Warp's CPU device (slow, for tests);
``ACEMSL_WARP_DEVICE`` (e.g. ``cpu``, ``cuda:1``) overrides. The first use compiles Warp's
kernels (about a minute on a CPU), cached on disk (``~/.cache/warp``) for later runs;
``ACEMSL_WARP_VERBOSE=1`` shows Warp's messages (its banner and a line per compiled module).
"""

from __future__ import annotations

__all__ = ["WarpWorld", "require_warp", "default_device"]

INSTALL_HINT = 'the "warp" simulator backend needs MuJoCo Warp: pip install -e ".[gpu]" (mujoco-warp, warp-lang)'


def require_warp():
    """Import and return ``(warp, mujoco_warp)``, or raise ImportError saying how to install them."""
    import os

    try:
        import warp as wp
    except ImportError as err:
        raise ImportError(f"{INSTALL_HINT}: {err}") from err
    if not os.environ.get("ACEMSL_WARP_VERBOSE"):  # no banner nor a line per compiled module
        wp.config.log_level = max(wp.config.log_level, wp.LOG_WARNING)
    try:
        import mujoco_warp as mjw
    except ImportError as err:
        raise ImportError(f"{INSTALL_HINT}: {err}") from err
    return wp, mjw


def default_device(device: str | None = None) -> str:
    """The Warp device to use: ``device``, else ``$ACEMSL_WARP_DEVICE``, else ``cuda:0`` when present, else ``cpu``."""
    import os

    wp, _ = require_warp()
    device = device or os.environ.get("ACEMSL_WARP_DEVICE")
    if device:
        return str(wp.get_device(device))
    return "cuda:0" if wp.is_cuda_available() else "cpu"


def __getattr__(name: str):
    if name == "WarpWorld":
        from acemsl.sim.warp.world import WarpWorld

        return WarpWorld
    raise AttributeError(name)
