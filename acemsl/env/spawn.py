"""Target spawning by task difficulty level epsilon (paper eq. spawnpdf).

At each episode start r_seed ~ U[0, 1) is drawn; if r_seed > epsilon the target is uniform in
the sphere set B, otherwise uniform over the hidden set C. The world then draws the position
(uniform in B, or a uniform spot of C) and redraws it until the target overlaps nothing
(``World.sample_target``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["draw_hidden"]


def draw_hidden(rng: np.random.Generator, epsilon) -> np.ndarray:
    """For each epsilon, True when the target goes to the hidden set C (r_seed <= epsilon)."""
    eps = np.atleast_1d(np.asarray(epsilon, dtype=np.float64))
    if np.any((eps < 0) | (eps > 1)) or np.any(np.isnan(eps)):
        raise ValueError(f"epsilon must be in [0, 1], got {eps}")
    r_seed = rng.random(eps.shape)
    return r_seed <= eps
