"""Per-episode furniture layouts (``SimConfig.layout_pool``): every layout of the pool in one model,
each environment colliding with, showing and drawing its targets in its own episode's room."""

from __future__ import annotations

import numpy as np
import pytest

from acemsl.config import EnvConfig, SimConfig, validate
from acemsl.sim import World
from acemsl.sim.model import HIDDEN_GROUP
from acemsl.sim.scene import make_layout

POOL = (3, 6)


def _pool_world(E=6, N=1, size=32, seed=0, **kw) -> World:
    return World(SimConfig(n_envs=E, n_drones=N, image_size=size, layout_pool=POOL, **kw), seed=seed)


def _same_scene(a: World, ea: int, b: World, eb: int) -> None:
    """Put environment ``eb`` of ``b`` in the state of environment ``ea`` of ``a`` (drones, target, light)."""
    b.set_target(eb, a.target_pos[ea], float(a.target_yaw[ea]), float(a.target_edge[ea]), int(a.target_spot[ea]))
    b.light[eb] = a.light[ea]
    b.place_drones(a.dynamics.pos[ea][None], a.dynamics.yaw[ea][None], [eb])


@pytest.mark.slow
def test_each_reset_draws_a_layout_of_the_pool_and_the_targets_lie_in_it():
    w = _pool_world(E=8)
    seen = set()
    for r in range(6):
        hidden = np.arange(8) % 2 == r % 2
        w.reset(hidden=hidden)
        assert set(w.layout_seeds) <= set(range(POOL[0], POOL[1] + 1))
        seen |= set(w.layout_seeds.tolist())
        for e in range(8):
            lay = w.layout_of(e)
            assert lay.name.endswith(f"seed{w.layout_seeds[e]}")
            assert not lay.cube_overlaps(w.target_pos[e], w.target_yaw[e], w.target_edge[e])
            if hidden[e]:  # resting on a hiding spot of this room, not of another
                spot = next(s for s in lay.hidden if s.number == w.target_spot[e])
                np.testing.assert_allclose(w.target_pos[e][:2], spot.position[:2])
            else:
                assert np.linalg.norm(w.target_pos[e] - lay.sphere_center) <= lay.sphere_radius + 1e-9
    assert seen == set(range(POOL[0], POOL[1] + 1))


def test_an_environment_shows_and_collides_with_its_own_layout_only():
    w = _pool_world(E=4)
    w.reset()
    ix = w.index
    for e in range(4):
        m, p = w.models[e], int(w.env_layout[e])
        for q, (col, shown) in enumerate(zip(ix.layout_colliders, ix.layout_shown)):
            assert (m.geom_contype[col] == (1 if q == p else 0)).all()
            assert ((m.geom_group[shown] == HIDDEN_GROUP) == (q != p)).all()


def test_a_pool_environment_renders_what_the_one_layout_world_renders():
    """Frame for frame, an environment of the pool in layout k looks as the world of layout_seed k
    (and the frames of different layouts differ)."""
    w = _pool_world(E=4, N=2, size=48, seed=1)
    w.reset()
    for e in range(4):
        k = int(w.layout_seeds[e])
        one = World(SimConfig(n_envs=1, n_drones=2, image_size=48, layout_seed=k), seed=0)
        one.reset()
        _same_scene(w, e, one, 0)
        a, b = w.render()["rgb"][e].astype(int), one.render()["rgb"][0].astype(int)
        # the same picture; rasterisation may round a pixel's edge differently by one level
        assert np.abs(a - b).max() <= 1 and (a != b).mean() < 1e-3
        one.close()
    frames = w.render()["rgb"]
    differ = [(i, j) for i in range(4) for j in range(i) if w.env_layout[i] != w.env_layout[j]]
    assert differ and all(np.abs(frames[i].astype(int) - frames[j]).mean() > 3 for i, j in differ)
    w.close()


@pytest.mark.parametrize("order", [(0, 1), (1, 0), (3, 1), (2, 3)])
def test_collisions_are_those_of_the_environments_own_room(order):
    """A drone inside a piece of furniture of one layout crashes there and flies on in a room
    where that point is free, whichever layouts of the pool the two environments show; and the
    floor of every layout stops a drone flying down."""
    w = _pool_world(E=2)
    w.reset()
    w.env_layout[:] = order
    w._show_layouts([0, 1])
    a, b = w.layouts[order[0]], w.layouts[order[1]]
    # a point inside a piece of layout a, 0.15 m clear of everything in layout b
    point = None
    for box in a.furniture_boxes():
        for dx, dy in ((0, 0), (0.5, 0), (-0.5, 0), (0, 0.5), (0, -0.5)):  # the box's centre, then towards its sides
            c = np.array(box.center) + np.array([dx * box.half[0], dy * box.half[1], 0.0])
            if c[2] > 0.2 and w.near_static(c, order[0]) and not b.cube_overlaps(c, 0.0, 0.3):  # 0.15 m > the drone's radius
                point = c
                break
        if point is not None:
            break
    assert point is not None
    w.place_drones(np.array([[point], [point]]), np.zeros((2, 1)))
    rep = w.step(np.zeros((2, 1, 4)))
    assert rep.collided[0, 0] and w.category_name(rep.contact_category[0, 0]) == "furniture"
    assert not rep.collided[1, 0] and w.active[1, 0]
    # down through a free point of both rooms: each stops at its own floor
    w.reset()
    w.env_layout[:] = order
    w._show_layouts([0, 1])
    free = np.array([-1.9, 0.0, 0.5])
    assert not w.near_static(free, order[0]) and not w.near_static(free, order[1])
    w.place_drones(np.array([[free], [free]]), np.zeros((2, 1)))
    hit = np.full(2, np.nan)  # the height of each crash's contact
    for _ in range(20):
        rep = w.step(np.tile([0.0, 0.0, -1.0, 0.0], (2, 1, 1)))
        for e in np.flatnonzero(rep.collided[:, 0]):
            assert w.category_name(rep.contact_category[e, 0]) == "floor"
            hit[e] = rep.contact_pos[e, 0, 2]
    np.testing.assert_allclose(hit, 0.0, atol=0.05)


def test_snapshot_restores_each_environments_room():
    w = _pool_world(E=4, size=32, seed=2)
    w.reset()
    state = w.get_state()
    frames = w.render()["rgb"]
    other = _pool_world(E=4, size=32, seed=9)
    other.reset()
    other.set_state(state)
    np.testing.assert_array_equal(other.env_layout, w.env_layout)
    np.testing.assert_array_equal(other.render()["rgb"], frames)
    w.reset(seed=3)
    other.reset(seed=3)
    np.testing.assert_array_equal(other.layout_seeds, w.layout_seeds)


def test_a_world_without_a_pool_draws_nothing_for_its_layout():
    """No pool: the random stream, the targets and the frames are those of one fixed room."""
    cfg = SimConfig(n_envs=3, n_drones=1, image_size=32)
    a, b = World(cfg, seed=4), World(cfg, seed=4, layout=make_layout("5x5x3", 0))
    for w in (a, b):
        w.reset()
    assert a.layout.name == b.layout.name and (a.env_layout == 0).all()
    np.testing.assert_array_equal(a.target_pos, b.target_pos)
    assert a.rng.bit_generator.state == b.rng.bit_generator.state
    with pytest.raises(RuntimeError, match="layout_of"):
        _pool_world(E=1).layout  # noqa: B018
    with pytest.raises(ValueError, match="pool of layouts"):
        _pool_world(E=1).near_static(np.zeros(3))


def test_the_env_reports_each_episodes_room():
    from acemsl.env.cts import CTSVecEnv

    cfg = validate(EnvConfig, {"sim": {"n_envs": 4, "n_drones": 1, "image_size": 32, "layout_pool": list(POOL)},
                               "t_max": 3})
    env = CTSVecEnv(cfg, seed=0)
    env.reset(seed=0)
    rooms = []
    for _ in range(9):
        _, _, _, _, info = env.step(np.zeros((4, 1, 4)))
        rooms += [ep["layout_seed"] for ep in info["episodes"]]
    assert len(rooms) >= 8 and set(rooms) <= set(range(POOL[0], POOL[1] + 1)) and len(set(rooms)) > 1


@pytest.mark.parametrize("sim,words", [
    ({"layout_pool": (5, 2)}, "layout_pool"),
    ({"layout_pool": (0, 64)}, "at most 64"),
    ({"layout_pool": (1, 3), "layout_seed": 2}, "set one of them"),
    ({"layout_pool": (1, 3), "backend": "warp"}, "backend"),
    ({"layout_pool": (1, 3), "n_envs": 2, "render_workers": 2}, "render_workers"),
])
def test_pool_config_is_validated(sim, words):
    from acemsl.config import ConfigError

    with pytest.raises(ConfigError, match=words):
        validate(SimConfig, sim)


def test_the_appearance_randomisation_recolours_every_room_of_a_pool():
    from acemsl.sim.appearance import TRAINING_APPEARANCE

    cfg = SimConfig(n_envs=4, n_drones=1, image_size=32, layout_pool=POOL, randomise={"appearance": TRAINING_APPEARANCE})
    a, b = World(cfg, seed=7), World(cfg, seed=7)
    plain = _pool_world(E=4, size=32, seed=7)
    for w in (a, b, plain):
        w.reset()
    np.testing.assert_array_equal(a.env_layout, plain.env_layout)  # appearance draws come after the room's
    fa, fp = a.render()["rgb"], plain.render()["rgb"]
    np.testing.assert_array_equal(fa, b.render()["rgb"])
    assert all(np.abs(fa[e].astype(int) - fp[e]).mean() > 2 for e in range(4))
