"""Gymnasium and PettingZoo views, exercised by the libraries' own checkers and by SB3."""

import numpy as np
import pytest

from acemsl.env.adapters import CTSGymEnv, CTSGymVectorEnv, CTSParallelEnv


def test_gymnasium_env_checker_passes():
    import gymnasium
    from gymnasium.utils.env_checker import check_env

    env = CTSGymEnv({"sim": {"image_size": 36}, "t_max": 40})
    check_env(env)
    assert env.observation_space["image"].shape == (3, 36, 36)
    assert env.observation_space["vector"].shape == (17,)
    env.close()
    made = gymnasium.make("acemsl/CTS-v0", config={"sim": {"image_size": 36}})
    obs, info = made.reset(seed=0)
    assert made.observation_space.contains(obs)
    made.close()


def test_gymnasium_episode_ends_and_resets():
    env = CTSGymEnv({"sim": {"image_size": 36}, "t_max": 5})
    obs, _ = env.reset(seed=3)
    for t in range(5):
        obs, r, term, trunc, info = env.step(np.zeros(4, np.float32))
    assert trunc and not term and info["episode_summary"]["end"] == "timeout"
    obs2, _ = env.reset()
    assert env.env.steps[0] == 0
    assert env.render().shape == (36, 36, 3)


def test_gymnasium_vector_env_same_step_autoreset():
    v = CTSGymVectorEnv(3, {"sim": {"image_size": 36}, "t_max": 4})
    obs, _ = v.reset(seed=0)
    assert obs["image"].shape == (3, 3, 36, 36) and v.observation_space.contains(obs)
    for t in range(4):
        obs, r, term, trunc, infos = v.step(np.zeros((3, 4), np.float32))
    assert trunc.all() and infos["_final_obs"].all()
    assert infos["final_info"][0]["end"] == "timeout"
    assert infos["final_obs"][1]["image"].shape == (3, 36, 36)
    assert (v.env.steps == 0).all()  # new episodes already started (SAME_STEP)
    v.close()


def test_pettingzoo_parallel_api_test_passes():
    from pettingzoo.test import parallel_api_test

    env = CTSParallelEnv({"sim": {"image_size": 36}, "t_max": 50}, n_drones=3)
    parallel_api_test(env, num_cycles=120)


def test_pettingzoo_crashed_drone_leaves_agents():
    env = CTSParallelEnv({"sim": {"image_size": 36}, "t_max": 100}, n_drones=2)
    env.reset(seed=0)
    env.env.world.place_drones(np.array([[[-1.0, 0.0, 0.15], [-1.0, 0.6, 1.0]]]), np.zeros((1, 2)))
    for _ in range(5):
        obs, r, term, trunc, info = env.step({a: np.array([0, 0, -1.0 if a == "drone_0" else 0, 0]) for a in env.agents})
        if "drone_0" not in env.agents:
            break
    assert env.agents == ["drone_1"] and term["drone_0"] and r["drone_0"] < -3
    with pytest.raises(ValueError, match="drone_0 is not an active agent"):
        env.step({"drone_0": np.zeros(4)})


@pytest.mark.slow
def test_stable_baselines3_ppo_runs_on_the_gym_view():
    import stable_baselines3 as sb3  # in the test extras: a real outside client
    env = CTSGymEnv({"sim": {"image_size": 36}, "t_max": 50})
    model = sb3.PPO("MultiInputPolicy", env, n_steps=128, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=256)
    assert model.num_timesteps >= 256
    action, _ = model.predict(env.reset(seed=1)[0], deterministic=True)
    assert env.action_space.contains(action.astype(np.float32))
