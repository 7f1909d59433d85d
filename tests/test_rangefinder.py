"""The downward ranger (the Tello's ``tof``): boxes rotated about z, the target's cube, the floor, a pool
of layouts, and agreement with MuJoCo's own ray cast in the built room."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from acemsl.config import SimConfig
from acemsl.sim.rangefinder import DownwardRange, world_range
from acemsl.sim.scene import Box, Furniture, Layout, Placed, base_layout
from acemsl.sim.world import World


def _box(center, half, yaw: float = 0.0) -> Placed:
    """One box as a piece of furniture placed at ``center``'s x, y and turned by ``yaw``."""
    part = Box((0.0, 0.0, center[2]), half, (1.0, 1.0, 1.0, 1.0))
    return Placed(Furniture("test", (part,)), center[0], center[1], yaw)


def _room(*pieces: Placed) -> Layout:
    return Layout(size=(5.0, 5.0, 3.0), pieces=list(pieces), hidden=[], sphere_center=(0.0, 0.0, 1.0), sphere_radius=0.5,
                  start_center=(-2.0, 0.0, 0.5))


def test_a_rotated_top_a_lower_box_under_it_and_the_floor():
    # a 1 x 0.2 m plank rotated 90 degrees (so it runs along y), top at 0.8; a low box beside it, top at 0.3
    r = DownwardRange([_room(_box((0.0, 0.0, 0.75), (0.5, 0.1, 0.05), yaw=math.pi / 2), _box((1.0, 0.0, 0.15), (0.2, 0.2, 0.15)))])
    pos = np.array([[[0.0, 0.4, 2.0],    # over the plank (inside only because it is rotated)
                     [0.4, 0.0, 2.0],    # beside the rotated plank: the floor
                     [0.0, 0.0, 0.6],    # under the plank's top: the floor under it
                     [1.1, 0.1, 1.0],    # over the low box
                     [3.0, 0.0, 0.05]]])  # just over the floor: the Tello's least reading
    got = r(pos, np.zeros(1, int))
    np.testing.assert_allclose(got[0], [1.2, 2.0, 0.6, 0.7, 0.1], atol=1e-9)


def test_the_target_cube_and_the_largest_reading():
    r = DownwardRange([_room(_box((2.0, 2.0, 0.5), (0.1, 0.1, 0.5)))], max_range=1.5)
    pos = np.array([[[0.05, 0.05, 1.0], [-1.0, -1.0, 2.5]]])
    target = (np.array([[0.0, 0.0, 0.125]]), np.array([0.125]), np.array([math.pi / 4]))
    np.testing.assert_allclose(r(pos, np.zeros(1, int), target)[0], [0.75, 1.5])
    np.testing.assert_allclose(r(pos, np.zeros(1, int))[0], [1.0, 1.5])  # without the target: the floor


def test_each_environment_reads_its_own_layout_of_the_pool():
    a = _room(_box((0.0, 0.0, 0.5), (0.3, 0.3, 0.5)))
    b = _room(_box((2.0, 2.0, 0.2), (0.3, 0.3, 0.2)), _box((-2.0, 2.0, 0.2), (0.3, 0.3, 0.2)))
    r = DownwardRange([a, b])
    pos = np.array([[[0.0, 0.0, 1.5]], [[0.0, 0.0, 1.5]], [[2.0, 2.0, 1.5]]])
    np.testing.assert_allclose(r(pos, np.array([0, 1, 1]))[:, 0], [0.5, 1.5, 1.1])


def test_bad_ranges_are_refused():
    with pytest.raises(ValueError, match="min_range < max_range"):
        DownwardRange([base_layout()], min_range=2.0, max_range=1.0)


@pytest.mark.parametrize("layout_seed", [0, 1003], ids=["base room", "procedural 1003"])
def test_it_agrees_with_mujocos_ray_cast_in_the_built_room(layout_seed):
    w = World(SimConfig(n_envs=1, n_drones=1, image_size=32, layout_seed=layout_seed), seed=0)
    w.reset()
    ranger = DownwardRange.of_world(w, min_range=0.0, max_range=10.0)
    m, d = w.models[0], w.datas[0]
    rng = np.random.default_rng(layout_seed)
    sx, sy, sz = w.room_size
    n = 500
    pts = np.stack([rng.uniform(-sx / 2 + 0.2, sx / 2 - 0.2, n), rng.uniform(-sy / 2 + 0.2, sy / 2 - 0.2, n),
                    rng.uniform(0.15, sz - 0.2, n)], -1)
    geomid = np.zeros(1, np.int32)
    ref, ours, z = [], [], []
    for p in pts:  # the drone at each point, and MuJoCo's ray from there straight down (not through the drone)
        w.place_drones(p[None, None], np.zeros((1, 1)))
        dist = mujoco.mj_ray(m, d, p, np.array([0.0, 0.0, -1.0]), None, 1, int(w.index.drone_body[0]), geomid)
        if dist <= 0:  # the point is inside a piece: no reading a flying drone can take
            continue
        ref.append(dist)
        ours.append(world_range(ranger, w)[0, 0])
        z.append(p[2])
    ref, ours, z = np.array(ref), np.array(ours), np.array(z)
    assert len(ref) > 400
    # the same surface under nearly every point (a ray through the very edge of a box may differ)
    agree = np.abs(ref - ours) < 1e-6
    assert agree.mean() > 0.98, np.c_[ref, ours][~agree][:5]
    assert (ours < z - 0.01).sum() > 20  # and many of them read furniture, not the floor
