"""The observation vector is one function: the environment and the flight loop give the same
vector for the same poses and history."""

import numpy as np

from acemsl.config import EnvConfig, SimConfig
from acemsl.deploy.fly import build_vector
from acemsl.env.cts import CTSVecEnv
from acemsl.env.observation import observation_vector


def test_env_and_flight_loop_build_the_same_vector():
    env = CTSVecEnv(EnvConfig(sim=SimConfig(n_envs=2, n_drones=3, image_size=36)), seed=4)
    obs, _ = env.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(6):
        obs, *_ = env.step(rng.uniform(-1, 1, (2, 3, 4)))
    w = env.world
    env.world.active[1, 2] = False  # a crashed drone: zeros, and no teammate of the others
    vec = env._vector()
    for e in range(2):
        fly = build_vector(np.asarray(w.drone_pos)[e], np.asarray(w.drone_quat)[e], env.last_action[e],
                           np.asarray(w.active)[e], 17)
        np.testing.assert_allclose(fly, vec[e], rtol=1e-6, atol=1e-6)
    assert not vec[1, 2].any()
    # the teammate part points at the nearest active teammate
    p = np.asarray(w.drone_pos)[1]
    np.testing.assert_allclose(vec[1, 0, 14:], p[1] - p[0], atol=1e-5)
    env.close()


def test_layout_of_the_vector():
    pos = np.array([[[1.0, 2.0, 1.5], [2.0, 2.0, 1.5]]])
    yaw = np.pi / 2  # facing +y
    quat = np.tile([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)], (1, 2, 1))
    last = np.array([[[0.1, 0.2, 0.3, 0.4], [0.0, 0.0, 0.0, 0.0]]])
    vec = observation_vector(pos, quat, last, np.ones((1, 2), bool))
    assert vec.shape == (1, 2, 17)
    np.testing.assert_allclose(vec[0, 0, :3], [1.0, 2.0, 1.5])
    np.testing.assert_allclose(vec[0, 0, 7:10], [0.0, 1.0, 0.0], atol=1e-6)  # forward = +y
    np.testing.assert_allclose(vec[0, 0, 10:14], [0.1, 0.2, 0.3, 0.4], rtol=1e-6)
    np.testing.assert_allclose(vec[0, 0, 14:], [1.0, 0.0, 0.0])
    assert observation_vector(pos, quat, last, np.ones((1, 2), bool), teammate=False).shape == (1, 2, 14)
