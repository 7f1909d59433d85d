"""The Tello's downward time-of-flight ranger (``tof`` in its state string), simulated.

One vertical ray from each drone's centre down to the first surface below it: the top of a piece of
furniture (every piece is a union of boxes rotated about z), the target's cube, or the floor. The
reading is the distance in metres, clipped to ``[min_range, max_range]`` (a Tello reports at least
10 cm). Vectorised over environments, drones and boxes: no Python loop per drone.

>>> from acemsl.sim.scene import base_layout
>>> r = DownwardRange([base_layout()])
>>> r(np.array([[[0.0, 0.0, 1.0]]]), np.zeros(1, int)).shape
(1, 1)
"""

from __future__ import annotations

import numpy as np

from acemsl.sim.scene import Layout, boxes_to_arrays


class DownwardRange:
    """Range to the first surface under each drone, for rooms of a pool of ``layouts``."""

    def __init__(self, layouts: list[Layout], min_range: float = 0.1, max_range: float = 3.0):
        if not 0 <= min_range < max_range:
            raise ValueError(f"DownwardRange: expected 0 <= min_range < max_range, got {min_range}, {max_range}")
        self.min_range, self.max_range = float(min_range), float(max_range)
        arrays = [boxes_to_arrays(lay.furniture_boxes()) for lay in layouts]
        k = max(1, max(len(c) for c, _, _ in arrays))
        P = len(layouts)
        self.centers = np.zeros((P, k, 3))
        self.halves = np.zeros((P, k, 3))
        self.yaws = np.zeros((P, k))
        self.tops = np.full((P, k), -np.inf)  # a padding box has no top: never hit
        for p, (c, h, y) in enumerate(arrays):
            n = len(c)
            self.centers[p, :n], self.halves[p, :n], self.yaws[p, :n] = c, h, y
            self.tops[p, :n] = c[:, 2] + h[:, 2]
        self._cos, self._sin = np.cos(self.yaws), np.sin(self.yaws)

    def surface(self, pos: np.ndarray, layout: np.ndarray, target=None) -> np.ndarray:
        """``[E, N]`` height of the first surface under each drone (``pos`` ``[E, N, 3]``; ``layout`` ``[E]``,
        the index into the pool of each environment's room). ``target``: ``(pos [E, 3], half edge [E],
        yaw [E])`` of the target's cube, which the ray can hit as well; the floor is at 0."""
        pos = np.asarray(pos, dtype=np.float64)
        layout = np.asarray(layout, dtype=np.intp)
        c, h = self.centers[layout][:, None], self.halves[layout][:, None]  # [E, 1, K, 3]
        cs, sn = self._cos[layout][:, None], self._sin[layout][:, None]  # [E, 1, K]
        tops = self.tops[layout][:, None]
        d = pos[:, :, None, :2] - c[..., :2]  # [E, N, K, 2]
        lx = cs * d[..., 0] + sn * d[..., 1]
        ly = -sn * d[..., 0] + cs * d[..., 1]
        under = (np.abs(lx) <= h[..., 0]) & (np.abs(ly) <= h[..., 1]) & (tops <= pos[:, :, None, 2] + 1e-9)
        floor = np.where(under, tops, 0.0).max(-1, initial=0.0)  # [E, N]
        if target is not None:
            tp, th, ty = (np.asarray(v, dtype=np.float64) for v in target)
            d = pos[..., :2] - tp[:, None, :2]
            tc, ts = np.cos(ty)[:, None], np.sin(ty)[:, None]
            lx, ly = tc * d[..., 0] + ts * d[..., 1], -ts * d[..., 0] + tc * d[..., 1]
            top = (tp[:, 2] + th)[:, None]
            hit = (np.abs(lx) <= th[:, None]) & (np.abs(ly) <= th[:, None]) & (top <= pos[..., 2] + 1e-9)
            floor = np.where(hit, np.maximum(floor, top), floor)
        return floor

    def __call__(self, pos: np.ndarray, layout: np.ndarray, target=None) -> np.ndarray:
        """``[E, N]`` the ranger's reading in metres (see :meth:`surface`)."""
        r = np.asarray(pos, dtype=np.float64)[..., 2] - self.surface(pos, layout, target)
        return np.clip(r, self.min_range, self.max_range)

    @classmethod
    def of_world(cls, world, **kw) -> "DownwardRange":
        """The ranger of a :class:`acemsl.sim.world.World`'s pool of layouts."""
        return cls(world.layouts, **kw)


def world_range(ranger: DownwardRange, world) -> np.ndarray:
    """``[E, N]`` the reading of every drone of ``world`` (its layouts, its target)."""
    return ranger(world.drone_pos, world.env_layout,
                  (world.target_pos, 0.5 * np.asarray(world.target_edge), world.target_yaw))
