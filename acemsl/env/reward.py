"""Reward terms of the paper's "Reward Function": existential penalty R_P, terminal reward R_T.

* R_P: every active drone receives ``-existential / T_max`` per decision step, so the penalty
  accumulated by step t is ``-existential * t / T_max`` (paper: R_P = -t / T_max >= -1).
* R_T (eq. terminalReward): ``+reach`` (5) to *every* active drone when any drone reaches the
  target (equal credit assignment); r_C to a drone that crashes:

      r_C = -alpha |d_T| / |d_init| - (beta / pi) arccos(<d_T, d_W> / (|d_T| |d_W|)) - crash

  with d_T from the collision point to the target, d_init from the drone's start position to the
  target, d_W its forward direction (alpha = 1, beta = 0.1, crash = 3 by default).

:func:`step_reward` is the whole reward of one decision step, R_P + R_T (+ r_C), then the optional
shaping terms of the extensions (all off by default): a potential-based approach term, a
separation penalty between teammates, a bonus for each new cube of the room a drone enters.
"""

from __future__ import annotations

import numpy as np

from acemsl.config import RewardConfig

__all__ = ["existential_penalty", "crash_penalty", "step_reward"]

_EPS = 1e-9


def existential_penalty(cfg: RewardConfig, t_max: int) -> float:
    """Per-step penalty of one active drone (R_P increment)."""
    return -cfg.existential / float(t_max)


def crash_penalty(cfg: RewardConfig, contact_pos, target_pos, start_pos, forward) -> np.ndarray:
    """r_C for crashes at ``contact_pos`` (any batch shape ``[..., 3]``)."""
    d_t = np.asarray(target_pos, np.float64) - np.asarray(contact_pos, np.float64)
    d_init = np.asarray(target_pos, np.float64) - np.asarray(start_pos, np.float64)
    d_w = np.asarray(forward, np.float64)
    n_t = np.linalg.norm(d_t, axis=-1)
    n_init = np.maximum(np.linalg.norm(d_init, axis=-1), _EPS)
    cos = np.einsum("...i,...i->...", d_t, d_w) / np.maximum(n_t * np.linalg.norm(d_w, axis=-1), _EPS)
    angle = np.arccos(np.clip(cos, -1.0, 1.0))
    return -cfg.alpha * n_t / n_init - (cfg.beta / np.pi) * angle - cfg.crash


def step_reward(cfg: RewardConfig, r_exist: float, alive, active_now, success, crashed, crash_r=None,
                dist=None, prev_dist=None, gap=None, new_cells=None) -> np.ndarray:
    """The reward ``[E, N]`` of one decision step.

    ``alive``: the drones that flew this step; ``active_now``: those still flying after it;
    ``success [E]``: a drone of the team reached the target; ``crashed``: drones that crashed this
    step, ``crash_r`` their r_C (:func:`crash_penalty`; NaN elsewhere is ignored). The paper's reward
    is R_P to every drone that flew, r_C to a drone that crashed, ``reach`` to every drone still
    flying when the team succeeds. Shaping terms (extensions, where their sub-configs are set):
    ``approach`` (``dist`` and ``prev_dist`` [E, N]: distances to the target after and before the
    step), ``separation`` (``gap`` [E, N]: distance to the nearest teammate that flew), ``coverage``
    (``new_cells`` [E, N]: the drone entered a cube of the room its team had not visited)."""
    alive = np.asarray(alive, bool)
    reward = np.where(alive, r_exist, 0.0)
    if cfg.approach is not None:
        if cfg.approach.by == "team":  # the nearest of the drones that flew this step
            near = lambda d: np.where(alive, d, np.inf).min(1, keepdims=True)  # noqa: E731
            gain = np.where(alive, near(prev_dist) - near(dist), 0.0)
        else:
            gain = prev_dist - dist
        reward = reward + np.where(alive, cfg.approach.weight * gain, 0.0)
    sep = cfg.separation
    if sep is not None and gap is not None and alive.shape[1] > 1:
        close = alive & (alive.sum(1, keepdims=True) > 1) & (gap < sep.radius)
        reward = reward - np.where(close, sep.weight * (1.0 - gap / sep.radius), 0.0)
    if cfg.coverage is not None and new_cells is not None:
        reward = reward + np.where(new_cells, cfg.coverage.bonus, 0.0)
    if crash_r is not None:
        reward = reward + np.where(crashed, np.nan_to_num(crash_r), 0.0)
    return reward + np.where(np.asarray(active_now, bool) & np.asarray(success, bool)[:, None], cfg.reach, 0.0)
