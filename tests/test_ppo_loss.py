"""PPO's loss as ML-Agents 0.27 computes it, and the paper's step budgets, against hand computations."""

import math

import pytest
import torch

from acemsl.algo.ppo import policy_loss
from acemsl.nn import gaussian_entropy, gaussian_log_prob, gaussian_log_prob_per_dim
from acemsl.train import resolve_config


def test_policy_loss_clips_each_action_dimension():
    # ratios per dimension: step 0 (1.5, 0.9) with A = +1, step 1 (0.5, 1.1) with A = -2, step 2 masked.
    ratio = torch.tensor([[1.5, 0.9], [0.5, 1.1], [3.0, 3.0]])
    logp_old = torch.tensor([[-1.0, -2.0], [-0.5, -1.5], [-1.0, -1.0]])
    logp = logp_old + ratio.log()
    adv = torch.tensor([1.0, -2.0, 5.0])
    mask = torch.tensor([1.0, 1.0, 0.0])
    # eps 0.2: step 0: min(1.5, 1.2) = 1.2, min(0.9, 0.9) = 0.9; step 1: min(-1.0, 0.8 * -2) = -1.6,
    # min(-2.2, -2.2) = -2.2. Mean over the 4 dimension-steps: -1.7 / 4; the loss is its negative.
    assert policy_loss(logp, logp_old, adv, mask, 0.2).item() == pytest.approx(0.425)
    # the joint ratio (product over dimensions) would give 1.35 -> 1.2 and 0.55 -> -1.6: a loss of 0.2,
    # which is not what ML-Agents computes
    assert policy_loss(logp, logp_old, adv, mask, 0.2).item() != pytest.approx(0.2)


def test_policy_loss_batched_shapes():
    # [L, S, A] log-probabilities with [L, S] advantages and masks, as the update uses them
    lp = torch.zeros(3, 2, 4)
    adv = torch.tensor([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    mask = torch.tensor([[1.0, 1.0], [1.0, 0.0], [0.0, 0.0]])
    # ratio 1 everywhere: the loss is minus the masked mean advantage, (1 + 2 + 3) / 3
    assert policy_loss(lp, lp, adv, mask, 0.2).item() == pytest.approx(-2.0)


def test_entropy_is_a_mean_over_action_dimensions():
    log_std = torch.tensor([0.0, math.log(2.0)])
    # 0.5 log(2 pi e) + mean(log sigma) = 1.4189385 + ln(2) / 2
    assert gaussian_entropy(log_std).item() == pytest.approx(0.5 * math.log(2 * math.pi * math.e) + 0.5 * math.log(2.0))


def test_log_prob_per_dimension_sums_to_the_joint():
    x, mu, log_std = torch.tensor([0.5, -1.0]), torch.tensor([0.0, 0.0]), torch.tensor([0.0, math.log(2.0)])
    per = gaussian_log_prob_per_dim(x, mu, log_std)
    # N(0.5; 0, 1): -0.125 - 0.9189385; N(-1; 0, 4): -0.125 - ln 2 - 0.9189385
    assert per.tolist() == pytest.approx([-1.0439385, -1.0439385 - math.log(2.0)])
    assert gaussian_log_prob(x, mu, log_std).item() == pytest.approx(per.sum().item())


@pytest.mark.parametrize("method, budgets", [
    ("ppo-aec", [12_000_000]), ("ppo-aec-sw", [12_000_000]), ("ppo-no-aec", [12_000_000]), ("td-a3c", [12_000_000]),
    ("acemsl", [3_000_000, 12_000_000]), ("cm3", [3_000_000, 12_000_000]), ("direct", [12_000_000]),
    ("sac-aec", [3_000_000]),
])
def test_method_files_carry_the_papers_budgets(method, budgets):
    for preset in ("cpu", "paper"):
        cfg = resolve_config(method, preset)
        assert [s.max_steps for s in cfg.stages] == budgets
        assert cfg.env.t_max == 1000  # the paper's 5000 Unity steps, a decision every 5


def test_budget_overrides():
    assert [s.max_steps for s in resolve_config("acemsl", "cpu", overrides=["ppo.max_steps=100"]).stages] == [None, None]
    assert [s.max_steps for s in resolve_config("acemsl", "cpu", overrides=["stages.1.max_steps=100"]).stages] == [3_000_000, 100]
    assert [s.max_steps for s in resolve_config("acemsl", "smoke").stages] == [None, None]  # the smoke preset's ppo.max_steps
