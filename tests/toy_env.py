"""A tiny batched environment with the ``CTSVecEnv`` interface, for testing learners quickly.

``MemoryCueEnv``: a cue (+1 or -1) is shown in the vector observation at the first step only;
after ``delay`` blank steps the agent is rewarded +1 when the sign of its first action matches
the cue, -1 otherwise, and the episode terminates. A memoryless policy cannot beat an expected
return of 0; a recurrent one can reach 1.
"""

from __future__ import annotations

import numpy as np

__all__ = ["MemoryCueEnv"]


class MemoryCueEnv:
    def __init__(self, n_envs: int = 8, n_drones: int = 1, delay: int = 4, size: int = 36, seed: int = 0):
        self.E, self.N, self.delay, self.size = n_envs, n_drones, delay, size
        self.rng = np.random.default_rng(seed)
        self.t = np.zeros(n_envs, dtype=np.int64)
        self.cue = np.ones((n_envs, n_drones))
        self._img = np.zeros((n_envs, n_drones, 3, size, size), np.uint8)

    def _obs(self):
        vec = np.zeros((self.E, self.N, 2), np.float32)
        first = self.t == 0
        vec[first, :, 0] = self.cue[first]
        vec[:, :, 1] = (self.t == self.delay)[:, None]  # "answer now" flag
        return {"image": self._img, "vector": vec}

    def _new(self, ids):
        self.t[ids] = 0
        self.cue[ids] = self.rng.choice([-1.0, 1.0], size=(len(ids), 1))

    def reset(self, seed=None, options=None):
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self._new(np.arange(self.E))
        return self._obs(), {}

    def step(self, actions):
        answer = self.t == self.delay
        reward = np.where(answer[:, None], np.where(np.sign(actions[..., 0]) == self.cue, 1.0, -1.0), 0.0)
        term = np.repeat(answer[:, None], self.N, 1)
        self.t += 1
        done = answer
        info = {"alive": np.ones((self.E, self.N), bool), "episode_done": done, "episodes": [], "reached": term & (reward > 0)}
        if done.any():
            ids = np.flatnonzero(done)
            info["final_obs"] = self._obs()
            info["episodes"] = [{"env": int(e), "success": bool(reward[e, 0] > 0), "length": self.delay + 1, "returns": reward[e].tolist()} for e in ids]
            self._new(ids)
        return self._obs(), reward.astype(np.float32), term, np.zeros_like(term), info
