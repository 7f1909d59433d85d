"""Reward terms of the paper's "Reward Function": existential penalty R_P, terminal reward R_T.

* R_P: every active drone receives ``-existential / T_max`` per decision step, so the penalty
  accumulated by step t is ``-existential * t / T_max`` (paper: R_P = -t / T_max >= -1).
* R_T (eq. terminalReward): ``+reach`` (5) to *every* active drone when any drone reaches the
  target (equal credit assignment); r_C to a drone that crashes:

      r_C = -alpha |d_T| / |d_init| - (beta / pi) arccos(<d_T, d_W> / (|d_T| |d_W|)) - crash

  with d_T from the collision point to the target, d_init from the drone's start position to the
  target, d_W its forward direction (alpha = 1, beta = 0.1, crash = 3 by default).
"""

from __future__ import annotations

import numpy as np

from acemsl.config import RewardConfig

__all__ = ["existential_penalty", "crash_penalty"]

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
