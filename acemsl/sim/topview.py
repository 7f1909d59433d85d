"""Bird's-eye pictures of a room (like the paper's Fig. 1), with hidden spots and trajectories.

An orthographic camera looks straight down with world +x pointing up in the image and +y to
the left; the ceiling (geom group 2) is not drawn. World points map to pixels linearly
(:meth:`TopView.to_pixels`), so numbers, the sphere set B and trajectories are drawn with OpenCV.
"""

from __future__ import annotations

import copy

import cv2
import mujoco
import numpy as np

from acemsl.sim.camera import offscreen_scene
from acemsl.sim.scene import DRONE_COLOURS

__all__ = ["TopView"]


class TopView:
    def __init__(self, world, pixels_per_metre: int = 120, margin: float = 0.15):
        self.world = world
        w, l, _ = world.layout.size
        self.half_x, self.half_y = w / 2 + margin, l / 2 + margin
        self.height = int(round(2 * self.half_x * pixels_per_metre))
        self.width = int(round(2 * self.half_y * pixels_per_metre))
        self.ppm = pixels_per_metre
        m = copy.copy(world.model)
        self.model = m
        # groups 0 and 1: no ceiling (2) and no invisible colliders (3)
        self.gl, self.con, self.scn, self.opt = offscreen_scene(m, self.width, self.height, groups=(0, 1))
        self._rgb = np.empty((self.height, self.width, 3), dtype=np.uint8)
        self.cam = mujoco.MjvCamera()
        self.cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.cam.lookat[:] = (0.0, 0.0, 0.0)
        self.cam.distance = 10.0
        self.cam.elevation = -90.0
        self.cam.azimuth = 0.0

    def to_pixels(self, xy: np.ndarray) -> np.ndarray:
        """World (x, y) -> image (column, row) as float pixels."""
        xy = np.asarray(xy, dtype=np.float64)
        col = (self.half_y - xy[..., 1]) * self.ppm
        row = (self.half_x - xy[..., 0]) * self.ppm
        return np.stack([col, row], -1)

    def render(self, env: int = 0, annotate: bool = True, trajectories=None, show_drones: bool = True) -> np.ndarray:
        """RGB image of environment ``env``; ``trajectories``: list of ``[T, 3]`` per drone (any count)."""
        w = self.world
        m = self.model
        g = w.index.target_geom
        m.geom_size[g] = w.models[env].geom_size[g]
        d = w.datas[env]
        if not show_drones:
            d = copy.copy(d)
            for n in range(w.N):
                d.qpos[w._q_pos[n]] = w._park[n]
            mujoco.mj_kinematics(m, d)
        mujoco.mj_camlight(m, d)
        self.gl.make_current()
        mujoco.mjv_updateScene(m, d, self.opt, mujoco.MjvPerturb(), self.cam, int(mujoco.mjtCatBit.mjCAT_ALL), self.scn)
        for c in self.scn.camera:  # orthographic, metres: frustum_width is the half-width
            c.orthographic = 1
            c.frustum_top, c.frustum_bottom, c.frustum_center = self.half_x, -self.half_x, 0.0
            c.frustum_width = self.half_y
            c.frustum_near, c.frustum_far = 0.1, 30.0
        rect = mujoco.MjrRect(0, 0, self.width, self.height)
        mujoco.mjr_render(rect, self.scn, self.con)
        mujoco.mjr_readPixels(self._rgb, None, rect, self.con)
        img = np.ascontiguousarray(self._rgb[::-1])
        if trajectories is not None:
            for i, tr in enumerate(trajectories):
                tr = np.asarray(tr)
                if len(tr) < 2:
                    continue
                pts = self.to_pixels(tr[:, :2]).round().astype(np.int32)
                col = tuple(int(255 * c) for c in DRONE_COLOURS[i % len(DRONE_COLOURS)][:3])
                cv2.polylines(img, [pts.reshape(-1, 1, 2)], False, col, 2, cv2.LINE_AA)
                cv2.circle(img, tuple(int(v) for v in pts[0]), 5, col, -1, cv2.LINE_AA)
        if annotate:
            lay = w.layout
            c = self.to_pixels(np.asarray(lay.sphere_center[:2])).round().astype(int)
            cv2.circle(img, tuple(int(v) for v in c), int(lay.sphere_radius * self.ppm), (20, 160, 20), 2, cv2.LINE_AA)
            cv2.putText(img, "B", (int(c[0]) - 8, int(c[1]) + 8), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (20, 160, 20), 2, cv2.LINE_AA)
            for spot in lay.hidden:
                p = self.to_pixels(np.asarray(spot.position[:2])).round().astype(int)
                cv2.circle(img, tuple(int(v) for v in p), 13, (200, 30, 30), -1, cv2.LINE_AA)
                txt = str(spot.number)
                cv2.putText(img, txt, (int(p[0]) - 7, int(p[1]) + 7), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 2, cv2.LINE_AA)
            for n, ci in enumerate(w.nominal_start):
                p = self.to_pixels(ci[:2]).round().astype(int)
                cv2.drawMarker(img, tuple(int(v) for v in p), (40, 40, 40), cv2.MARKER_TILTED_CROSS, 12, 2)
        return img

    def close(self) -> None:
        if self.gl is not None:
            self.gl.make_current()  # MjrContext.free frees the GL objects of the current context
            self.con.free()
            self.gl.free()
            self.gl = None
