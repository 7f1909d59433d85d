"""Domain randomisation of the paper's Table domainR, drawn from one ``numpy.random.Generator``.

Environment randomisation (per episode): light intensity I_v ~ U(0.2, 1.0), target scale
lambda_target ~ U(0.2 m, 0.3 m) (the edge of the cube), target yaw psi_target ~ U(0, 360 deg).
Agent randomisation: start position ci + U(B(0, 0.2 m)) (uniform in a closed ball, like Unity's
``Random.insideUnitSphere * ri``) and start yaw noise U(-30 deg, 30 deg).
"""

from __future__ import annotations

import math

import numpy as np

from acemsl.config import SimConfig

__all__ = ["uniform_in_ball", "DomainRandomizer"]


def uniform_in_ball(rng: np.random.Generator, shape: tuple[int, ...], radius: float) -> np.ndarray:
    """Points uniformly distributed in a closed 3-D ball of ``radius``: shape ``(*shape, 3)``."""
    v = rng.normal(size=(*shape, 3))
    v /= np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)
    r = radius * rng.random(size=(*shape, 1)) ** (1.0 / 3.0)
    return v * r


class DomainRandomizer:
    """Samples the randomised quantities of Table domainR for a batch of environments."""

    def __init__(self, cfg: SimConfig):
        self.cfg = cfg

    def light(self, rng: np.random.Generator, n: int) -> np.ndarray:
        lo, hi = self.cfg.light_intensity
        return rng.uniform(lo, hi, size=n)

    def target_edge(self, rng: np.random.Generator, n: int) -> np.ndarray:
        lo, hi = self.cfg.target_scale
        return rng.uniform(lo, hi, size=n)

    def target_yaw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        lo, hi = self.cfg.target_yaw_deg
        return np.radians(rng.uniform(lo, hi, size=n))

    def start(self, rng: np.random.Generator, nominal: np.ndarray, yaw0: float, n_envs: int) -> tuple[np.ndarray, np.ndarray]:
        """Start positions ``[E, N, 3]`` and yaws ``[E, N]`` around the nominal positions ``[N, 3]``."""
        n = nominal.shape[0]
        pos = nominal[None] + uniform_in_ball(rng, (n_envs, n), self.cfg.start_noise_radius)
        noise = math.radians(self.cfg.start_yaw_noise_deg)
        yaw = yaw0 + rng.uniform(-noise, noise, size=(n_envs, n))
        return pos, yaw
