"""The observation vector o^n_t without the image, one function for the environment and for
flight (``acemsl.env.cts`` and ``acemsl.deploy.fly`` both call :func:`observation_vector`).

For drone n: position (3), quaternion w, x, y, z (4), the camera's unit forward direction (3),
the last action (4), and the relative position of the nearest active teammate (3; zeros when
alone) = 17 floats; 14 without the teammate (the authors' deployed single-drone model). Inactive
(crashed) drones get zeros.
"""

from __future__ import annotations

import numpy as np

from acemsl.sim.dynamics import quat_to_rotmat

__all__ = ["observation_vector", "nearest_teammate", "forward_direction"]


def forward_direction(quat: np.ndarray) -> np.ndarray:
    """The body x axis in the world frame, ``[..., 3]``, of unit quaternions ``[..., 4]`` (w, x, y, z)."""
    fwd = quat_to_rotmat(np.asarray(quat, dtype=np.float64))[..., :, 0]
    return fwd / np.maximum(np.linalg.norm(fwd, axis=-1, keepdims=True), 1e-9)


def nearest_teammate(pos: np.ndarray, active: np.ndarray) -> np.ndarray:
    """``p_j* - p_n`` for the nearest active teammate j* of every drone n, ``[E, N, 3]``; zeros when none."""
    E, N = active.shape
    if N == 1:
        return np.zeros((E, N, 3))
    diff = pos[:, None, :, :] - pos[:, :, None, :]  # [E, n, j, 3] = p_j - p_n
    dist = np.linalg.norm(diff, axis=-1)
    valid = active[:, None, :] & ~np.eye(N, dtype=bool)[None]
    dist = np.where(valid, dist, np.inf)
    j = dist.argmin(-1)  # [E, n]
    rel = np.take_along_axis(diff, j[..., None, None].repeat(3, -1), axis=2)[:, :, 0]
    return np.where(valid.any(-1)[..., None], rel, 0.0)


def observation_vector(pos, quat, last_action, active, teammate: bool = True, forward=None) -> np.ndarray:
    """``[E, N, 17]`` (``[E, N, 14]`` without ``teammate``) float32 from ``pos [E, N, 3]``, ``quat
    [E, N, 4]``, ``last_action [E, N, 4]``, ``active [E, N]``; ``forward [E, N, 3]`` is the camera's
    direction (default: the body x axis of ``quat``)."""
    pos = np.asarray(pos, dtype=np.float64)
    quat = np.asarray(quat, dtype=np.float64)
    active = np.asarray(active, dtype=bool)
    fwd = forward_direction(quat) if forward is None else np.asarray(forward, dtype=np.float64)
    parts = [pos, quat, fwd, np.asarray(last_action, dtype=np.float64)]
    if teammate:
        parts.append(nearest_teammate(pos, active))
    vec = np.concatenate(parts, -1).astype(np.float32)
    vec[~active] = 0.0
    return vec
