"""Views of the CTS environment for other people's code: Gymnasium and PettingZoo.

* :class:`CTSGymEnv`: ``gymnasium.Env`` for one drone (N = 1), Dict observation space
  ``{"image": Box(0, 255, (3, H, W), uint8), "vector": Box(-inf, inf, (17,), float32)}``,
  Box(-1, 1, (4,)) actions. Passes ``gymnasium.utils.env_checker.check_env``.
* :class:`CTSGymVectorEnv`: ``gymnasium.vector.VectorEnv`` over E single-drone environments,
  autoreset mode ``SAME_STEP`` (``infos["final_obs"]``/``infos["final_info"]`` with ``_``-masks,
  as Gymnasium's own vector envs).
* :class:`CTSParallelEnv`: ``pettingzoo.ParallelEnv`` for any N, agents ``drone_0`` ...;
  crashed drones leave ``agents``; the episode ends for all on success or time-out. Passes
  ``pettingzoo.test.parallel_api_test``.
"""

from __future__ import annotations

import functools

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from acemsl.config import EnvConfig, validate
from acemsl.env.cts import CTSVecEnv

__all__ = ["CTSGymEnv", "CTSGymVectorEnv", "CTSParallelEnv", "single_spaces"]


def single_spaces(env: CTSVecEnv) -> tuple[spaces.Dict, spaces.Box]:
    shapes = env.single_observation_shapes()
    obs = {"image": spaces.Box(0, 255, shapes["image"], np.uint8)}
    if "vector" in shapes:
        # positions and relative positions stay inside the room; quaternion, direction, action in [-1, 1]
        bound = float(max(env.cfg.sim.room_size))
        obs["vector"] = spaces.Box(-bound, bound, shapes["vector"], np.float32)
    return spaces.Dict(obs), spaces.Box(-1.0, 1.0, (4,), np.float32)


def _config(config, **sim) -> EnvConfig:
    if isinstance(config, EnvConfig):
        data = config.model_dump()
    else:
        data = dict(config or {})
    data["sim"] = {**dict(data.get("sim", {})), **sim}
    data["autoreset"] = False
    return validate(EnvConfig, data)


class CTSGymEnv(gym.Env):
    """One environment, one drone (paper stage 1), as a standard ``gymnasium.Env``."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, config: EnvConfig | dict | None = None, render_mode: str | None = None):
        cfg = _config(config, n_envs=1, n_drones=1, render_workers=1)
        self.env = CTSVecEnv(cfg)
        self.observation_space, self.action_space = single_spaces(self.env)
        self.render_mode = render_mode
        self._last = None

    def _one(self, obs):
        return {k: v[0, 0].copy() for k, v in obs.items()}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is None and self._last is None:
            seed = int(self.np_random.integers(2**31))
        if seed is not None or self._last is None:
            obs, info = self.env.reset(seed=seed, options=options)
        else:
            if options and "epsilon" in options:
                self.env.set_epsilon(options["epsilon"])
            obs = self.env.reset_envs([0])
        self._last = obs
        return self._one(obs), {"epsilon": float(self.env.episode_epsilon[0]), "hidden": bool(self.env.hidden[0])}

    def step(self, action):
        a = np.asarray(action, dtype=np.float64).reshape(1, 1, 4)
        obs, r, term, trunc, info = self.env.step(a)
        self._last = obs
        out = {"reached": bool(info["reached"][0, 0]), "crashed": bool(info["crashed"][0, 0])}
        if info["episodes"]:
            out["episode_summary"] = info["episodes"][0]
        return self._one(obs), float(r[0, 0]), bool(term[0, 0]), bool(trunc[0, 0]), out

    def render(self):
        if self._last is None:
            return None
        return np.ascontiguousarray(self._last["image"][0, 0].transpose(1, 2, 0))

    def close(self):
        self.env.close()


class CTSGymVectorEnv(gym.vector.VectorEnv):
    """E single-drone environments batched by :class:`CTSVecEnv` (no subprocess per environment)."""

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int, config: EnvConfig | dict | None = None, render_workers: int = 1):
        cfg = _config(config, n_envs=num_envs, n_drones=1, render_workers=render_workers)
        self.env = CTSVecEnv(cfg)
        self.num_envs = num_envs
        self.single_observation_space, self.single_action_space = single_spaces(self.env)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)

    @staticmethod
    def _flat(obs):
        return {k: v[:, 0] for k, v in obs.items()}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        return self._flat(obs), info

    def step(self, actions):
        a = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, 1, 4)
        obs, r, term, trunc, info = self.env.step(a)
        done = info["episode_done"]
        infos: dict = {}
        if done.any():
            final = self._flat(info["final_obs"])
            ids = np.flatnonzero(done)
            fo = np.empty(self.num_envs, dtype=object)
            fi = np.empty(self.num_envs, dtype=object)
            for e, summary in zip(ids, info["episodes"]):
                fo[e] = {k: v[e] for k, v in final.items()}
                fi[e] = summary
            infos = {"final_obs": fo, "_final_obs": done.copy(), "final_info": fi, "_final_info": done.copy()}
            obs = self.env.reset_envs(ids)
        return self._flat(obs), r[:, 0], term[:, 0], trunc[:, 0], infos

    def close_extras(self, **kwargs):
        self.env.close()


class CTSParallelEnv(ParallelEnv):
    """PettingZoo ``ParallelEnv`` over one environment with N drones (agents ``drone_i``)."""

    metadata = {"name": "acemsl_cts_v0", "render_modes": ["rgb_array"], "is_parallelizable": True}

    def __init__(self, config: EnvConfig | dict | None = None, n_drones: int | None = None, render_mode: str | None = None):
        extra = {"n_envs": 1, "render_workers": 1}
        if n_drones is not None:
            extra["n_drones"] = n_drones
        cfg = _config(config, **extra)
        self.env = CTSVecEnv(cfg)
        self.possible_agents = [f"drone_{i}" for i in range(self.env.N)]
        self.agents: list[str] = []
        self.render_mode = render_mode
        self._obs_space, self._act_space = single_spaces(self.env)
        self._last = None

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        return self._obs_space

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        return self._act_space

    def _split(self, obs, agents):
        idx = {a: self.possible_agents.index(a) for a in agents}
        return {a: {k: v[0, i].copy() for k, v in obs.items()} for a, i in idx.items()}

    def reset(self, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.agents = list(self.possible_agents)
        self._last = obs
        base = {"epsilon": float(self.env.episode_epsilon[0]), "hidden": bool(self.env.hidden[0])}
        return self._split(obs, self.agents), {a: dict(base) for a in self.agents}

    def step(self, actions: dict):
        a = np.zeros((1, self.env.N, 4))
        for agent, act in actions.items():
            if agent not in self.agents:
                raise ValueError(f"{agent} is not an active agent (active: {self.agents})")
            a[0, self.possible_agents.index(agent)] = act
        acting = list(self.agents)
        obs, r, term, trunc, info = self.env.step(a)
        self._last = obs
        idx = {ag: self.possible_agents.index(ag) for ag in acting}
        done = bool(info["episode_done"][0])
        final = info["final_obs"] if done else obs
        observations = self._split(final, acting)
        rewards = {ag: float(r[0, i]) for ag, i in idx.items()}
        terminations = {ag: bool(term[0, i]) or (done and not bool(trunc[0, i])) for ag, i in idx.items()}
        truncations = {ag: bool(trunc[0, i]) for ag, i in idx.items()}
        infos = {ag: {"reached": bool(info["reached"][0, i]), "crashed": bool(info["crashed"][0, i])} for ag, i in idx.items()}
        if done:
            for ag in acting:
                infos[ag]["episode_summary"] = info["episodes"][0]
            self.agents = []
        else:
            self.agents = [ag for ag in acting if not (terminations[ag] or truncations[ag])]
        return observations, rewards, terminations, truncations, infos

    def render(self):
        if self._last is None:
            return None
        imgs = self._last["image"][0].transpose(0, 2, 3, 1)
        return np.ascontiguousarray(np.concatenate(list(imgs), 1))

    def close(self):
        self.env.close()

    def state(self):
        raise NotImplementedError("CTS is decentralised: there is no global state observation")
