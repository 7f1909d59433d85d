"""ShardedWorld: the World interface over worker processes sharing memory."""

import numpy as np
import pytest

from acemsl.config import SimConfig
from acemsl.sim.sharded import ShardedWorld, make_world
from acemsl.sim.world import World


@pytest.fixture(scope="module")
def sharded():
    w = ShardedWorld(SimConfig(n_envs=3, n_drones=2, image_size=32, render_workers=2), seed=11)
    yield w
    w.close()


@pytest.mark.slow
def test_shapes_and_slices(sharded):
    w = sharded
    assert [(s.start, s.stop) for s in w.slices] == [(0, 2), (2, 3)]
    w.reset(hidden=[False, True, True])
    assert w.active.shape == (3, 2) and w.active.all()
    assert (w.target_spot[1:] >= 1).all() and w.target_spot[0] == 0
    rep, out = w.step_render(np.zeros((3, 2, 4)))
    assert out["rgb"].shape == (3, 2, 32, 32, 3) and out["rgb"].mean() > 10
    assert rep.collided.shape == (3, 2) and not rep.collided.any()
    with pytest.raises(ValueError, match="shape"):
        w.step(np.zeros((2, 2, 4)))


@pytest.mark.slow
def test_crash_in_a_worker_is_reported_and_the_drone_leaves(sharded):
    w = sharded
    w.reset()
    w.place_drones(np.array([[[-1.5, -0.3, 1.0], [-1.5, 0.3, 1.0]]]), np.zeros((1, 2)), env_ids=[2])
    for _ in range(30):
        cmd = np.zeros((3, 2, 4))
        cmd[2, :, 0] = -1.0  # env 2 (second worker) flies backwards into the wall
        rep = w.step(cmd)
        if rep.collided[2].any():
            break
    assert rep.collided[2].all()
    assert [w.category_name(c) for c in rep.contact_category[2]] == ["wall", "wall"]
    assert not w.active[2].any() and w.active[:2].all()
    assert (w.render()["rgb"][2] == 0).all()


@pytest.mark.slow
def test_same_seed_same_run_for_the_same_worker_count():
    def run():
        w = ShardedWorld(SimConfig(n_envs=2, n_drones=1, image_size=16, render_workers=2), seed=3)
        try:
            w.reset(seed=5)
            rng = np.random.default_rng(0)
            imgs = [w.step_render(rng.uniform(-1, 1, (2, 1, 4)))[1]["rgb"] for _ in range(3)]
            return w.target_pos.copy(), w.drone_pos.copy(), np.stack(imgs)
        finally:
            w.close()

    a, b = run(), run()
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


def test_make_world_picks_the_implementation():
    w = make_world(SimConfig(n_envs=1, n_drones=1, image_size=16))
    assert isinstance(w, World)
    w.close()


@pytest.mark.slow
def test_start_near_is_published_by_the_workers():
    w = ShardedWorld(SimConfig(n_envs=3, n_drones=2, image_size=16, render_workers=2, start_near={"share": 1.0}), seed=2)
    try:
        w.reset(hidden=[False, False, True])  # env 2 lives in the second worker
        assert w.start_near.tolist() == [False, False, True]
        d = np.linalg.norm(w.drone_pos[2] - w.target_pos[2], axis=-1)
        assert (d <= 2.0 + 1e-9).all()
        np.testing.assert_allclose(w.start_pos[2], w.drone_pos[2])
    finally:
        w.close()


@pytest.mark.slow
def test_start_low_is_published_by_the_workers():
    w = ShardedWorld(SimConfig(n_envs=3, n_drones=2, image_size=16, render_workers=2, start_low={"share": 1.0}), seed=2)
    try:
        w.reset()
        assert w.start_low.tolist() == [True, True, True]
        assert (w.drone_pos[..., 2] <= 0.6 + 1e-9).all()
    finally:
        w.close()
