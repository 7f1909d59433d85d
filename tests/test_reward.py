"""The step reward (env/reward.py: step_reward) against hand computations."""

import numpy as np
import pytest

from acemsl.config import RewardConfig
from acemsl.env.reward import step_reward


def test_the_papers_reward():
    cfg = RewardConfig()
    alive = np.array([[True, True, False]])  # drone 2 crashed before this step
    active_now = np.array([[True, False, False]])  # drone 1 crashes in it
    crashed = np.array([[False, True, False]])
    r_c = np.array([[np.nan, -3.5, np.nan]])
    r = step_reward(cfg, -1 / 1000, alive, active_now, np.array([True]), crashed, r_c)
    # drone 0: R_P + reach; drone 1: R_P + r_C (it is not flying when the team succeeds); drone 2: nothing
    assert r[0].tolist() == pytest.approx([-0.001 + 5.0, -0.001 - 3.5, 0.0])
    r = step_reward(cfg, -1 / 1000, alive, active_now, np.array([False]), np.zeros_like(crashed))
    assert r[0].tolist() == pytest.approx([-0.001, -0.001, 0.0])


def test_shaping_terms():
    alive = np.array([[True, True]])
    dist, prev = np.array([[1.5, 3.0]]), np.array([[2.0, 2.5]])
    by_drone = step_reward(RewardConfig(approach={"weight": 1.0}), 0.0, alive, alive, np.array([False]), ~alive, dist=dist, prev_dist=prev)
    assert by_drone[0].tolist() == pytest.approx([0.5, -0.5])
    # the team's nearest distance went from 2.0 to 1.5: +0.5 to both
    team = step_reward(RewardConfig(approach={"weight": 1.0, "by": "team"}), 0.0, alive, alive, np.array([False]), ~alive,
                       dist=dist, prev_dist=prev)
    assert team[0].tolist() == pytest.approx([0.5, 0.5])
    sep = step_reward(RewardConfig(separation={"weight": 0.05, "radius": 0.6}), 0.0, alive, alive, np.array([False]), ~alive,
                      gap=np.array([[0.3, 0.9]]))
    assert sep[0].tolist() == pytest.approx([-0.025, 0.0])  # 0.05 * (1 - 0.3 / 0.6)
    cov = step_reward(RewardConfig(coverage={"bonus": 0.01}), 0.0, alive, alive, np.array([False]), ~alive,
                      new_cells=np.array([[True, False]]))
    assert cov[0].tolist() == pytest.approx([0.01, 0.0])
