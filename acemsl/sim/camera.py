"""Batched rendering of every drone's forward RGB camera (MuJoCo renderer, headless).

One GL context and one ``MjrContext`` serve all environments of a process: the environments
share the static geometry (one model template, one per-environment copy that differs only in
the target's size), each drone camera draws into its own tile of one large offscreen buffer,
and a single ``mjr_readPixels`` fetches all tiles. Per environment the scene is updated once
(``mjv_updateScene``), then only the camera changes per drone (``mjv_updateCamera``). Shadows,
reflections, skybox and multisampling are off (see ``shared/notes/measurements.md``).

Field of view: the Tello's camera has 82.6 deg diagonal on a 4:3 sensor (960x720); the
deployment crops the centre 720x720, so the square image spans the sensor's vertical field of
view, 2 atan(tan(41.3 deg) * 3/5) = 55.6 deg, in both directions (:data:`TELLO_FOVY_DEG`).
"""

from __future__ import annotations

import math
import os

import mujoco
import numpy as np

__all__ = ["TELLO_FOVY_DEG", "BatchRenderer", "tello_square_fov", "gl_context"]


def gl_context(width: int, height: int):
    """A headless OpenGL context of the backend chosen in ``acemsl.sim`` (EGL, else OSMesa).

    Built from the backend module directly, so that it works even when ``mujoco`` was imported
    before ``MUJOCO_GL`` was set (``mujoco.GLContext`` freezes the choice at import time).
    """
    from acemsl.sim import GL_BACKEND

    if GL_BACKEND == "egl":
        from mujoco.egl import GLContext
    elif GL_BACKEND == "osmesa":
        from mujoco.osmesa import GLContext
    else:
        GLContext = mujoco.GLContext
    try:
        return GLContext(width, height)
    except Exception as err:  # pragma: no cover - depends on the machine
        raise RuntimeError(
            f"cannot create a headless OpenGL context with MUJOCO_GL={GL_BACKEND!r}: {err}. "
            "Install the Debian packages libegl1 libgl1-mesa-dri (EGL), or libosmesa6 and set MUJOCO_GL=osmesa."
        ) from err


def tello_square_fov(diagonal_deg: float = 82.6, aspect: tuple[int, int] = (4, 3)) -> float:
    """Vertical (= square-crop) field of view in degrees from a diagonal FOV and sensor aspect."""
    w, h = aspect
    diag = math.hypot(w, h)
    return math.degrees(2 * math.atan(math.tan(math.radians(diagonal_deg) / 2) * h / diag))


TELLO_FOVY_DEG = tello_square_fov()


# Below this tile size llvmpipe renders fastest in the calling thread (LP_NUM_THREADS=0): its
# rasteriser threads cost more in hand-offs than they save on small viewports (docs/benchmarks.md).
SMALL_TILE = 128


_gl_started = False  # Mesa reads LP_NUM_THREADS once per process, at the first context


def _default_llvmpipe_threads(tile_size: int | None) -> None:
    """Choose Mesa llvmpipe's thread count before the first GL context of the process, unless the
    user set ``LP_NUM_THREADS``: 0 (render in the calling thread) for small tiles."""
    global _gl_started
    if not _gl_started and tile_size is not None and tile_size <= SMALL_TILE and "LP_NUM_THREADS" not in os.environ:
        os.environ["LP_NUM_THREADS"] = "0"
    _gl_started = True


def offscreen_scene(model: mujoco.MjModel, width: int, height: int, groups=(0, 1, 2), tile_size: int | None = None):
    """GL context, ``MjrContext`` (offscreen buffer), ``MjvScene`` without shadows, reflections,
    skybox, fog or haze, and an ``MjvOption`` drawing only geom ``groups`` (3 holds the invisible
    colliders, 2 the ceiling). Shared by every renderer of the package. ``tile_size``: the size of
    the viewports drawn (for the choice of llvmpipe threads, see :data:`SMALL_TILE`)."""
    _default_llvmpipe_threads(tile_size)
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    gl = gl_context(width, height)
    gl.make_current()
    con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_50)
    mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, con)
    scn = mujoco.MjvScene(model, maxgeom=max(200, model.ngeom + 50))
    for flag in ("mjRND_SHADOW", "mjRND_REFLECTION", "mjRND_SKYBOX", "mjRND_FOG", "mjRND_HAZE"):
        scn.flags[getattr(mujoco.mjtRndFlag, flag)] = 0
    opt = mujoco.MjvOption()
    opt.geomgroup[:] = 0
    for g in groups:
        opt.geomgroup[g] = 1
    return gl, con, scn, opt


class BatchRenderer:
    """Renders ``n_envs x n_cams`` square images per call into ``[E, N, H, W, 3]`` uint8."""

    def __init__(self, model: mujoco.MjModel, n_envs: int, cam_ids: np.ndarray, size: int, light_ids=None):
        self.n_envs = int(n_envs)
        self.cam_ids = np.asarray(cam_ids, dtype=np.int64)
        self.n_cams = len(self.cam_ids)
        self.size = int(size)
        n_tiles = self.n_envs * self.n_cams
        self.cols = int(math.ceil(math.sqrt(n_tiles)))
        self.rows = int(math.ceil(n_tiles / self.cols))
        self.width, self.height = self.cols * self.size, self.rows * self.size
        self.gl, self.con, self.scn, self.opt = offscreen_scene(model, self.width, self.height, tile_size=self.size)
        self.pert = mujoco.MjvPerturb()
        self.cam = mujoco.MjvCamera()
        self.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self.cam.fixedcamid = int(self.cam_ids[0])
        self.catmask = int(mujoco.mjtCatBit.mjCAT_ALL)
        self._rgb = np.empty((self.height, self.width, 3), dtype=np.uint8)
        self._depth = np.empty((self.height, self.width), dtype=np.float32)
        self._full = mujoco.MjrRect(0, 0, self.width, self.height)
        # tile k = e * n_cams + n; viewport row counted from the bottom of the GL buffer
        k = np.arange(n_tiles)
        self._rects = [
            mujoco.MjrRect(int(c * self.size), int((self.rows - 1 - r) * self.size), self.size, self.size)
            for r, c in zip(k // self.cols, k % self.cols)
        ]
        self.near = float(model.vis.map.znear * model.stat.extent)
        self.far = float(model.vis.map.zfar * model.stat.extent)
        self._base_light = None

    def _tiles(self, buf: np.ndarray, channels_first: bool = False) -> np.ndarray:
        """GL buffer (bottom-up) -> [E, N, H, W, ...] (or [E, N, C, H, W]) tiles in reading order, one copy."""
        s = self.size
        img = buf[::-1]
        tail = img.shape[2:]
        t = img.reshape(self.rows, s, self.cols, s, *tail)
        if channels_first and tail:
            t = np.ascontiguousarray(t.transpose(0, 2, 4, 1, 3)).reshape(self.rows * self.cols, tail[0], s, s)
            return t[: self.n_envs * self.n_cams].reshape(self.n_envs, self.n_cams, tail[0], s, s)
        t = np.ascontiguousarray(t.swapaxes(1, 2)).reshape(self.rows * self.cols, s, s, *tail)
        return t[: self.n_envs * self.n_cams].reshape(self.n_envs, self.n_cams, s, s, *tail)

    def render(
        self,
        models: list[mujoco.MjModel],
        datas: list[mujoco.MjData],
        active: np.ndarray,
        light: np.ndarray | None = None,
        depth: bool = False,
        segmentation: bool = False,
        channels_first: bool = False,
    ) -> dict[str, np.ndarray]:
        """Render the cameras where ``active[E, N]`` is True (others are black); ``light[E]``
        scales every light (I_v).

        Returns ``{"rgb": [E,N,H,W,3] uint8}`` (``[E,N,3,H,W]`` with ``channels_first``) plus ``"depth"`` ([E,N,H,W] float32 metres) and
        ``"segmentation"`` ([E,N,H,W] int32 geom id, -1 for background) when asked.
        """
        self.gl.make_current()
        out: dict[str, np.ndarray] = {}
        self._draw(models, datas, active, light, segment=False)
        mujoco.mjr_readPixels(self._rgb, self._depth if depth else None, self._full, self.con)
        rgb = self._tiles(self._rgb, channels_first)
        rgb[~active] = 0
        out["rgb"] = rgb
        if depth:
            d = self._tiles(self._depth)
            lin = self.near / (1.0 - d * (1.0 - self.near / self.far))
            lin[~active] = 0.0
            out["depth"] = lin.astype(np.float32)
        if segmentation:
            seg_maps = self._draw(models, datas, active, light, segment=True)
            mujoco.mjr_readPixels(self._rgb, None, self._full, self.con)
            code = self._tiles(self._rgb).astype(np.int64)
            sid = code[..., 0] + 256 * code[..., 1] + 65536 * code[..., 2] - 1
            seg = np.full(sid.shape, -1, dtype=np.int32)
            for e in range(self.n_envs):
                lut = seg_maps[e]
                s = sid[e]
                ok = (s >= 0) & (s < len(lut))
                seg[e][ok] = lut[s[ok]]
            seg[~active] = -1
            out["segmentation"] = seg
        return out

    def _draw(self, models, datas, active, light, segment: bool):
        scn = self.scn
        scn.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = int(segment)
        scn.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = int(segment)
        luts = []
        for e in range(self.n_envs):
            m, d = models[e], datas[e]
            if not active[e].any():
                luts.append(np.zeros(0, dtype=np.int32))
                continue
            mujoco.mjv_updateScene(m, d, self.opt, self.pert, self.cam, self.catmask, scn)
            if light is not None:
                for i in range(scn.nlight):
                    lt = scn.lights[i]
                    base = m.light_diffuse[i], m.light_ambient[i]
                    lt.diffuse[:] = base[0] * light[e]
                    lt.ambient[:] = base[1] * light[e]
            if segment:
                luts.append(np.array([scn.geoms[i].objid if scn.geoms[i].objtype == mujoco.mjtObj.mjOBJ_GEOM else -1 for i in range(scn.ngeom)], dtype=np.int32))
            for n in np.flatnonzero(active[e]):
                self.cam.fixedcamid = int(self.cam_ids[n])
                mujoco.mjv_updateCamera(m, d, self.cam, scn)
                mujoco.mjr_render(self._rects[e * self.n_cams + n], scn, self.con)
        return luts

    def close(self) -> None:
        if getattr(self, "gl", None) is not None:
            try:  # its own context current: MjrContext.free frees the GL objects of the current context
                self.gl.make_current()
                self.con.free()
            except Exception:  # pragma: no cover - best effort on teardown
                pass
            self.gl.free()
            self.gl = None

    def __del__(self):  # pragma: no cover
        try:
            self.close()
        except Exception:
            pass
