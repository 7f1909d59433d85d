"""GAE and the LSTM sequence cutting against hand computations (acemsl.algo.ppo)."""

import numpy as np
import pytest

from acemsl.algo.ppo import compute_gae, make_sequences

GAMMA, LAMBD = 0.9, 0.5  # gamma * lambda = 0.45

# One agent, three decision steps: rewards r, values V, bootstrap V(obs after the block) = 2.0.
R = [1.0, 0.0, 2.0]
V = [0.5, 1.0, 1.5]
LAST = 2.0


def _gae(reward=R, value=V, valid=(True, True, True), terminated=(False, False, False),
         truncated=(False, False, False), trunc_value=(0.0, 0.0, 0.0), last_value=LAST):
    col = lambda x, dtype=float: np.asarray(x, dtype)[:, None]  # noqa: E731  [T] -> [T, 1]
    adv, ret = compute_gae(col(reward), col(value), col(valid, bool), col(terminated, bool), col(truncated, bool),
                           col(trunc_value), np.array([last_value]), GAMMA, LAMBD)
    return adv[:, 0], ret[:, 0]


# Scenarios: keyword arguments of _gae, and the advantages and returns by hand
# (delta_t = r_t + gamma * V_next - V_t, A_t = delta_t + gamma * lambda * A_{t+1} inside a trajectory).
CASES = {
    # the block ends at t = 2: it bootstraps from last_value
    #   d2 = 2 + 0.9 * 2.0 - 1.5 = 2.3              A2 = 2.3
    #   d1 = 0 + 0.9 * 1.5 - 1.0 = 0.35             A1 = 0.35 + 0.45 * 2.3   = 1.385
    #   d0 = 1 + 0.9 * 1.0 - 0.5 = 1.4              A0 = 1.4  + 0.45 * 1.385 = 2.02325
    "block end": ({}, [2.02325, 1.385, 2.3], [2.52325, 2.385, 3.8]),
    # a terminal at t = 1 (crash or success): no bootstrap, no advantage flows back across it;
    # t = 2 starts the next episode
    #   A2 = 2.3   A1 = d1 = 0 + 0 - 1.0 = -1.0   A0 = 1.4 + 0.45 * (-1.0) = 0.95
    "terminal": ({"terminated": (False, True, False)}, [0.95, -1.0, 2.3], [1.45, 0.0, 3.8]),
    # a time-out at t = 1: bootstraps from V(final observation) = trunc_value = 3.0, not V_2
    #   A2 = 2.3   A1 = d1 = 0 + 0.9 * 3.0 - 1.0 = 1.7   A0 = 1.4 + 0.45 * 1.7 = 2.165
    "truncation": ({"truncated": (False, True, False), "trunc_value": (0.0, 3.0, 0.0)},
                   [2.165, 1.7, 2.3], [2.665, 2.7, 3.8]),
    # a terminal at the block's last step ignores last_value
    #   A2 = 2 - 1.5 = 0.5   A1 = 0.35 + 0.45 * 0.5 = 0.575   A0 = 1.4 + 0.45 * 0.575 = 1.65875
    "terminal at the block end": ({"terminated": (False, False, True)}, [1.65875, 0.575, 0.5], [2.15875, 1.575, 2.0]),
    # a time-out at the block's last step bootstraps from trunc_value = 4.0, not last_value
    #   A2 = 2 + 0.9 * 4.0 - 1.5 = 4.1   A1 = 0.35 + 0.45 * 4.1 = 2.195   A0 = 1.4 + 0.45 * 2.195 = 2.38775
    "truncation at the block end": ({"truncated": (False, False, True), "trunc_value": (0.0, 0.0, 4.0)},
                                    [2.38775, 2.195, 4.1], [2.88775, 3.195, 5.6]),
    # a drone crashes at t = 0 (r = -1, terminal), is dead at t = 1 (no action: its value 7.0 is
    # meaningless) and flies again at t = 2 in the next episode
    #   A0 = -1 + 0 - 0.5 = -1.5   A1 = 0 (not an agent step; its return is 0 too)   A2 = 2.3
    "dead agent step": ({"reward": (-1.0, 0.0, 2.0), "value": (0.5, 7.0, 1.5), "valid": (True, False, True),
                         "terminated": (True, False, False)}, [-1.5, 0.0, 2.3], [-1.0, 0.0, 3.8]),
}


@pytest.mark.parametrize("name", list(CASES))
def test_gae_against_hand_computation(name):
    kw, adv, ret = CASES[name]
    a, r = _gae(**kw)
    np.testing.assert_allclose(a, adv, rtol=0, atol=1e-12)
    np.testing.assert_allclose(r, ret, rtol=0, atol=1e-12)


def test_gae_agents_are_independent():
    """All scenarios side by side as the columns of one block give each column's own result."""
    cols = [dict(reward=R, value=V, valid=(True,) * 3, terminated=(False,) * 3, truncated=(False,) * 3,
                 trunc_value=(0.0,) * 3) | kw for kw, _, _ in CASES.values()]
    stack = lambda key, dtype=float: np.stack([np.asarray(c[key], dtype) for c in cols], 1)  # noqa: E731
    adv, ret = compute_gae(stack("reward"), stack("value"), stack("valid", bool), stack("terminated", bool),
                           stack("truncated", bool), stack("trunc_value"), np.full(len(cols), LAST), GAMMA, LAMBD)
    np.testing.assert_allclose(adv, np.array([a for _, a, _ in CASES.values()]).T, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ret, np.array([r for _, _, r in CASES.values()]).T, rtol=0, atol=1e-12)


def test_gae_with_lambda_one_is_the_discounted_return():
    """lambda = 1: A_t + V_t = r_t + gamma r_{t+1} + gamma^2 r_{t+2} + gamma^3 last_value
    = 1 + 0 + 0.81 * 2 + 0.729 * 2.0 = 4.078 at t = 0; 0 + 0.9 * 2 + 0.81 * 2.0 = 3.42; 2 + 0.9 * 2.0 = 3.8."""
    col = lambda x, dtype=float: np.asarray(x, dtype)[:, None]  # noqa: E731
    no = col([False] * 3, bool)
    _, ret = compute_gae(col(R), col(V), col([True] * 3, bool), no, no, col([0.0] * 3), np.array([LAST]), GAMMA, 1.0)
    np.testing.assert_allclose(ret[:, 0], [4.078, 3.42, 3.8], rtol=0, atol=1e-12)


def _seq(valid, ended, length):
    return sorted(make_sequences(np.asarray(valid, bool), np.asarray(ended, bool), length))


def _col(*flags):
    return [[bool(f)] for f in flags]


def test_sequences_cut_at_the_length():
    # 7 steps of one trajectory, L = 3: steps 0-2, 3-5 and 6 (the last chunk short, padded later)
    assert _seq(_col(1, 1, 1, 1, 1, 1, 1), _col(0, 0, 0, 0, 0, 0, 0), 3) == [(0, 0, 3), (3, 0, 3), (6, 0, 1)]
    # exactly two chunks: no empty third one
    assert _seq(_col(1, 1, 1, 1, 1, 1), _col(0, 0, 0, 0, 0, 0), 3) == [(0, 0, 3), (3, 0, 3)]


def test_sequences_cut_at_episode_ends():
    # an episode ends at t = 1 (its last step); the next runs 2-6 and is cut at L = 3 from its own start
    assert _seq(_col(1, 1, 1, 1, 1, 1, 1), _col(0, 1, 0, 0, 0, 0, 0), 3) == [(0, 0, 2), (2, 0, 3), (5, 0, 2)]
    # ends at t = 2 and t = 3: a chunk of one step between them; a trajectory ending at the block's last step
    assert _seq(_col(1, 1, 1, 1, 1), _col(0, 0, 1, 1, 1), 4) == [(0, 0, 3), (3, 0, 1), (4, 0, 1)]


def test_sequences_skip_dead_agent_steps():
    # the drone crashes at t = 1 (terminal), is dead at t = 2-3, and flies a new episode from t = 4
    assert _seq(_col(1, 1, 0, 0, 1, 1), _col(0, 1, 0, 0, 0, 0), 4) == [(0, 0, 2), (4, 0, 2)]
    # dead from the block's start: the first chunk starts at its first live step
    assert _seq(_col(0, 0, 1, 1, 1), _col(0, 0, 0, 0, 0), 2) == [(2, 0, 2), (4, 0, 1)]


def test_sequences_per_agent_cover_every_live_step_once():
    valid = [[1, 1, 0], [1, 1, 1], [1, 0, 1], [1, 0, 1], [1, 1, 1]]
    ended = [[0, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, 0], [0, 0, 0]]
    # agent 0: one trajectory 0-4 -> (0, 2), (2, 2), (4, 1)
    # agent 1: 0-1 ends at 1; dead 2-3; 4 -> (0, 2), (4, 1)
    # agent 2: dead at 0; 1-2 ends at 2; 3-4 -> (1, 2), (3, 2)
    seqs = _seq(valid, ended, 2)
    assert seqs == sorted([(0, 0, 2), (2, 0, 2), (4, 0, 1), (0, 1, 2), (4, 1, 1), (1, 2, 2), (3, 2, 2)])
    covered = np.zeros((5, 3), int)
    for t0, b, n in seqs:
        covered[t0:t0 + n, b] += 1
        assert not np.asarray(ended, bool)[t0:t0 + n - 1, b].any()  # an episode end only as a chunk's last step
    np.testing.assert_array_equal(covered, valid)
