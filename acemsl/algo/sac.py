"""Soft Actor-Critic: the paper's SAC-AEC baseline (Table ppo-param, SAC column).

Values from the paper's table: interpolation factor ``tau`` 0.005, "update steps" 10 (ML-Agents'
``steps_per_update``: one gradient step per 10 agent steps, fractional accounting), initial
entropy coefficient 0.5, replay size 1000; ML-Agents defaults otherwise: learning rate 3e-4
(constant), gamma 0.99, batch size 128, target entropy ``-action_dim`` (= -4).

* Network (:class:`SACNet`): feed-forward. ML-Agents' SAC can use an LSTM memory; this baseline
  does not (``SAC.mem`` is a tuple of empty tensors so the trainer can checkpoint it). Actor and
  each of the twin Q networks have their own ``NatureCNN`` encoder (uint8 ``[B, 3, H, W]``), its
  output concatenated with the running-mean-normalised vector observation (shared
  ``Normalizer``; size 0 = visual only), 2 dense layers with Swish, then a head. With a frozen
  pretrained encoder (``net.encoder.freeze``, an extension: the fast path), the three share that
  one ``SACNet.encoder`` instead, which never trains: every frame is encoded once, when it is
  collected, the replay stores the features (``feat``, ``next_feat``) and the gradient steps
  never run a CNN. The actor is a
  tanh-squashed Gaussian with state-dependent log sigma clamped to [-20, 2]; the environment
  receives the squashed sample in [-1, 1] (no ML-Agents /3 clip). Q heads take (obs, action).
  Targets are soft-updated copies of the twin Q networks (standard SAC; ML-Agents soft-updates a
  V network instead). The log entropy coefficient is learned, starting at ``log(init_entcoef)``.
* Replay: uniform ring buffer (numpy, images uint8) of the valid transitions (``info["alive"]``)
  of every drone of every environment. With same-step autoreset the next observation of a
  transition whose episode ended is taken from ``info["final_obs"]``. A terminated transition
  does not bootstrap; a truncated one (time-out) does.
* Learning happens inline in :meth:`SAC.collect` once ``warmup_steps`` transitions are stored;
  :meth:`SAC.update` only reports the averaged statistics (PPO's duck-typed interface).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from acemsl.config import SACTrainConfig
from acemsl.nn import NatureCNN, Normalizer, gaussian_log_prob

__all__ = ["SACConfig", "SACNet", "SAC", "SACBlock", "td_target"]

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0
STAT_KEYS = ("policy_loss", "value_loss", "entropy", "entcoef")


#: SAC's settings: the training config's own class (one class per concept)
SACConfig = SACTrainConfig


class _Body(nn.Module):
    """NatureCNN(image) ++ extra inputs -> 2 x (Linear(hidden) + Swish) -> Linear(out); with
    ``features`` (the width of a shared encoder's output) no CNN of its own: it reads features."""

    def __init__(self, image_size: int, extra: int, hidden: int, out: int, features: int | None = None):
        super().__init__()
        self.cnn = NatureCNN(image_size, hidden) if features is None else None
        width = hidden if features is None else features
        self.mlp = nn.Sequential(nn.Linear(width + extra, hidden), nn.SiLU(), nn.Linear(hidden, hidden), nn.SiLU(),
                                 nn.Linear(hidden, out))

    def forward(self, x: torch.Tensor, *extra: torch.Tensor) -> torch.Tensor:
        return self.mlp(torch.cat([x if self.cnn is None else self.cnn(x), *extra], -1))


class SACNet(nn.Module):
    """Actor, twin Q, target twin Q and log entropy coefficient (see the module docstring)."""

    def __init__(self, image_size: int = 64, vector_size: int = 17, action_dim: int = 4, hidden_units: int = 256,
                 normalize: bool = True, init_entcoef: float = 0.5, encoder_width: int | None = None):
        super().__init__()
        self.image_size, self.vector_size, self.action_dim = image_size, vector_size, action_dim
        self.normalizer = Normalizer(vector_size) if (normalize and vector_size) else None
        #: the frozen encoder the actor and the twin Q share (None: each has its own CNN, trained)
        self.encoder = None if encoder_width is None else NatureCNN(image_size, encoder_width).requires_grad_(False)
        self.actor = _Body(image_size, vector_size, hidden_units, 2 * action_dim, encoder_width)
        nn.init.orthogonal_(self.actor.mlp[-1].weight, gain=0.2)
        nn.init.zeros_(self.actor.mlp[-1].bias)
        self.q1 = _Body(image_size, vector_size + action_dim, hidden_units, 1, encoder_width)
        self.q2 = _Body(image_size, vector_size + action_dim, hidden_units, 1, encoder_width)
        self.q1_target = copy.deepcopy(self.q1).requires_grad_(False)
        self.q2_target = copy.deepcopy(self.q2).requires_grad_(False)
        self.log_entcoef = nn.Parameter(torch.tensor(math.log(init_entcoef)))

    @classmethod
    def from_config(cls, cfg, image_size: int, vector_size: int, action_dim: int = 4, normalize: bool = True,
                    encoder_width: int | None = None) -> "SACNet":
        return cls(image_size, vector_size, action_dim, cfg.hidden_units, normalize, cfg.init_entcoef, encoder_width)

    @classmethod
    def for_run(cls, cfg, env_cfg, sac_cfg=None) -> "SACNet":
        """The SAC network of a run's configuration (``TrainConfig``, the stage's ``EnvConfig``):
        with ``net.encoder.freeze`` one shared frozen encoder of ``net.hidden_units`` outputs."""
        frozen = cfg.net.encoder is not None and cfg.net.encoder.freeze
        return cls.from_config(sac_cfg or cfg.sac, env_cfg.sim.image_size, env_cfg.vector_size, normalize=cfg.net.normalize,
                               encoder_width=cfg.net.hidden_units if frozen else None)

    def encoders(self) -> list[NatureCNN]:
        """The shared frozen encoder, if there is one (what ``net.encoder.init`` loads)."""
        return [] if self.encoder is None else [self.encoder]

    def encode(self, image: torch.Tensor) -> torch.Tensor:
        """Frames ``[B, 3, H, W]`` -> the shared encoder's features ``[B, W]`` (frozen: no gradient)."""
        with torch.no_grad():
            return self.encoder(image)

    def _x(self, x: torch.Tensor) -> torch.Tensor:
        """What the bodies read: frames, or with a shared encoder its features (frames are encoded)."""
        return self.encode(x) if self.encoder is not None and x.dim() == 4 else x

    def vec(self, vector: torch.Tensor) -> torch.Tensor:
        """Normalised vector observation ``[B, V]`` (V may be 0)."""
        return self.normalizer(vector) if self.normalizer is not None else vector

    def policy(self, image, vector):
        """-> (mu, log_std), each ``[B, A]``; ``image``: frames, or a shared encoder's features."""
        mu, log_std = self.actor(self._x(image), self.vec(vector)).chunk(2, -1)
        return mu, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)

    def sample(self, image, vector, noise: torch.Tensor):
        """Reparameterised tanh-Gaussian sample: -> (action in [-1, 1], log-probability) ``[B, A]``, ``[B]``."""
        mu, log_std = self.policy(image, vector)
        u = mu + log_std.exp() * noise
        log_jac = 2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))  # log(1 - tanh(u)^2), stable
        return torch.tanh(u), gaussian_log_prob(u, mu, log_std) - log_jac.sum(-1)

    def q(self, image, vector, action, target: bool = False):
        """-> (Q1, Q2), each ``[B]``."""
        v, x = self.vec(vector), self._x(image)
        n1, n2 = (self.q1_target, self.q2_target) if target else (self.q1, self.q2)
        return n1(x, v, action).squeeze(-1), n2(x, v, action).squeeze(-1)


def td_target(reward, terminated, next_q, next_logp, entcoef, gamma: float):
    """Soft TD target ``r + gamma * (1 - terminated) * (min Q'(s', a') - alpha * log pi(a'|s'))``.
    Truncated (time-out) transitions have ``terminated = 0`` and bootstrap from the final observation."""
    return reward + gamma * (1.0 - terminated) * (next_q - entcoef * next_logp)


@dataclass
class SACBlock:
    """What one :meth:`SAC.collect` call returns (the trainer reads ``steps`` and ``episodes``)."""

    steps: int
    episodes: list = field(default_factory=list)
    stats: dict = field(default_factory=dict)  # means over this block's gradient steps; "updates" = their count


class SAC:
    def __init__(self, net: SACNet, cfg: SACConfig, device: str | torch.device = "cpu", seed: int = 0):
        self.device = torch.device(device)
        self.net = net.to(self.device)
        self.cfg = cfg
        te = cfg.target_entropy
        self.target_entropy = float(-net.action_dim if te is None else te)
        lr = cfg.learning_rate
        self.pi_opt = torch.optim.Adam(net.actor.parameters(), lr=lr)
        self.q_opt = torch.optim.Adam([*net.q1.parameters(), *net.q2.parameters()], lr=lr)
        self.ent_opt = torch.optim.Adam([net.log_entcoef], lr=lr)
        self.gen = torch.Generator(device="cpu").manual_seed(seed)
        self.np_rng = np.random.default_rng(seed)
        self.steps = 0  # agent steps collected
        self.updates = 0  # gradient steps
        self.credit = 0.0  # fractional gradient steps owed
        self.buf: dict[str, np.ndarray] = {}
        self.ptr = self.size = 0
        self.obs = None
        self.mem = None

    # ------------------------------------------------------------------ acting
    def _noise(self, shape) -> torch.Tensor:
        return torch.randn(shape, generator=self.gen).to(self.device)

    def _tensors(self, obs: dict, B: int):
        x = obs["image"]  # a device renderer's tensor stays where it is
        img = torch.as_tensor(x if torch.is_tensor(x) else np.ascontiguousarray(x), device=self.device).reshape(B, *x.shape[2:])
        vec = obs["vector"].reshape(B, -1) if "vector" in obs else np.zeros((B, 0), np.float32)
        return img, torch.from_numpy(np.ascontiguousarray(vec, dtype=np.float32)).to(self.device)

    @torch.no_grad()
    def act(self, obs: dict, deterministic: bool = False, x: torch.Tensor | None = None) -> np.ndarray:
        """Actions ``[E, N, A]`` in [-1, 1] for a batched observation (``tanh(mu)`` if deterministic);
        ``x``: the frames already encoded by the shared encoder, ``[E * N, W]``."""
        E, N = obs["image"].shape[:2]
        img, vec = self._tensors(obs, E * N)
        x = img if x is None else x
        if deterministic:
            a = torch.tanh(self.net.policy(x, vec)[0])
        else:
            a = self.net.sample(x, vec, self._noise((E * N, self.net.action_dim)))[0]
        return a.cpu().numpy().reshape(E, N, -1)

    def _encoded(self, obs: dict, B: int) -> torch.Tensor:
        """The frames of ``obs`` through the shared frozen encoder: ``[B, W]``."""
        return self.net.encode(self._tensors(obs, B)[0])

    def start(self, env, obs) -> None:
        self.obs = obs
        self.mem = (torch.zeros(env.E * env.N, 0, device=self.device),)

    def collect(self, env, T: int | None = None) -> SACBlock:
        """Run ``T`` (default ``time_horizon``) decision steps in every environment, storing the valid
        transitions and taking ``steps_per_update``-spaced gradient steps inline. With a shared frozen
        encoder each frame is encoded once (the next observation's features serve the next step too)
        and the replay keeps features, not images."""
        T = T or self.cfg.time_horizon
        E, N = env.E, env.N
        B = E * N
        host = lambda x: x.cpu().numpy() if torch.is_tensor(x) else np.asarray(x)  # noqa: E731
        rows = lambda o, k, idx: host(o[k]).reshape(B, *o[k].shape[2:])[idx]  # noqa: E731
        frozen = self.net.encoder is not None
        vis = "feat" if frozen else "image"
        keys = (vis, "vector") if self.net.vector_size else (vis,)
        episodes, steps, sums, count = [], 0, dict.fromkeys(STAT_KEYS, 0.0), 0
        obs = self.obs
        x = self._encoded(obs, B) if frozen else None
        for _ in range(T):
            # copy to the host replay (the env may reuse its buffers; a device renderer's tensors come back)
            cur = {k: obs[k].cpu().numpy() if torch.is_tensor(obs[k]) else np.array(obs[k]) for k in keys if k != "feat"}
            if frozen:
                cur["feat"] = x.cpu().numpy().reshape(E, N, -1)
            action = self.act(obs, x=x)
            obs, r, te, tr, info = env.step(action)
            if frozen:
                x = self._encoded(obs, B)
            idx = np.flatnonzero(np.asarray(info["alive"]).reshape(B))
            episodes += info["episodes"]
            if idx.size == 0:
                continue
            nxt = {**obs, "feat": x.reshape(E, N, -1)} if frozen else obs
            new = {"next_" + k: rows(nxt, k, idx) for k in keys}
            ended = np.repeat(np.asarray(info["episode_done"]), N)[idx]
            if ended.any():
                final = info["final_obs"]
                for k in keys:
                    if k == "feat":
                        img = torch.as_tensor(rows(final, "image", idx)[ended], device=self.device)
                        new["next_feat"][ended] = self.net.encode(img).cpu().numpy()
                    else:
                        new["next_" + k][ended] = rows(final, k, idx)[ended]
            new.update({k: rows(cur, k, idx) for k in keys})
            new.update(action=action.reshape(B, -1)[idx].astype(np.float32),
                       reward=np.asarray(r, np.float32).reshape(B)[idx],
                       terminated=np.asarray(te, np.float32).reshape(B)[idx])
            self._store(new)
            if self.net.normalizer is not None:
                self.net.normalizer.update(torch.from_numpy(new["vector"]).to(self.device))
            steps += idx.size
            prev, self.steps = self.steps, self.steps + idx.size
            warm = min(self.cfg.warmup_steps, self.cfg.buffer_size)  # credit only for steps beyond the warm-up
            if self.steps > warm:
                self.credit += (self.steps - max(prev, warm)) / self.cfg.steps_per_update
                while self.credit >= 1.0:
                    self.credit -= 1.0
                    for k, v in self._learn().items():
                        sums[k] += v
                    count += 1
        self.obs = obs
        stats = {k: v / count for k, v in sums.items()} if count else {k: float("nan") for k in STAT_KEYS}
        return SACBlock(steps=steps, episodes=episodes, stats={**stats, "updates": count})

    # ------------------------------------------------------------------ replay
    def _store(self, new: dict[str, np.ndarray]) -> None:
        C = self.cfg.buffer_size
        if not self.buf:
            self.buf = {k: np.zeros((C, *v.shape[1:]), v.dtype) for k, v in new.items()}
        k = len(new["reward"])
        if k > C:
            new, k = {n: v[-C:] for n, v in new.items()}, C
        pos = (self.ptr + np.arange(k)) % C
        for n, v in new.items():
            self.buf[n][pos] = v
        self.ptr = int((self.ptr + k) % C)
        self.size = int(min(self.size + k, C))

    def _batch(self) -> dict[str, torch.Tensor]:
        idx = self.np_rng.integers(0, self.size, self.cfg.batch_size)
        b = {k: torch.from_numpy(v[idx]).to(self.device) for k, v in self.buf.items()}
        if "feat" in b:  # a shared frozen encoder's features stand where the frames would
            b["image"], b["next_image"] = b.pop("feat"), b.pop("next_feat")
        if "vector" not in b:
            b["vector"] = b["next_vector"] = torch.zeros(len(idx), 0, device=self.device)
        return b

    # ------------------------------------------------------------------ learning
    def _learn(self) -> dict[str, float]:
        """One gradient step on a uniform minibatch: twin Q, actor, entropy coefficient, soft target update."""
        cfg, net = self.cfg, self.net
        b = self._batch()
        A, n = net.action_dim, cfg.batch_size
        alpha = net.log_entcoef.exp().detach()
        with torch.no_grad():
            a2, logp2 = net.sample(b["next_image"], b["next_vector"], self._noise((n, A)))
            y = td_target(b["reward"], b["terminated"], torch.min(*net.q(b["next_image"], b["next_vector"], a2, target=True)),
                          logp2, alpha, cfg.gamma)
        q1, q2 = net.q(b["image"], b["vector"], b["action"])
        l1, l2 = 0.5 * F.mse_loss(q1, y), 0.5 * F.mse_loss(q2, y)
        self.q_opt.zero_grad(set_to_none=True)
        (l1 + l2).backward()
        self.q_opt.step()
        a, logp = net.sample(b["image"], b["vector"], self._noise((n, A)))
        net.q1.requires_grad_(False), net.q2.requires_grad_(False)
        policy_loss = (alpha * logp - torch.min(*net.q(b["image"], b["vector"], a))).mean()
        net.q1.requires_grad_(True), net.q2.requires_grad_(True)
        self.pi_opt.zero_grad(set_to_none=True)
        policy_loss.backward()
        self.pi_opt.step()
        ent_loss = -(net.log_entcoef * (logp.detach() + self.target_entropy)).mean()
        self.ent_opt.zero_grad(set_to_none=True)
        ent_loss.backward()
        self.ent_opt.step()
        with torch.no_grad():
            for src, dst in ((net.q1, net.q1_target), (net.q2, net.q2_target)):
                for p, pt in zip(src.parameters(), dst.parameters()):
                    pt.lerp_(p, cfg.tau)
        self.updates += 1
        return {"policy_loss": policy_loss.item(), "value_loss": 0.5 * (l1.item() + l2.item()),
                "entropy": -logp.mean().item(), "entcoef": float(alpha)}

    def update(self, blocks: list[SACBlock]) -> dict[str, float]:
        """Averaged statistics of the gradient steps taken while collecting ``blocks`` (no learning here)."""
        n = sum(b.stats.get("updates", 0) for b in blocks)
        out = {k: (sum(b.stats[k] * b.stats["updates"] for b in blocks if b.stats.get("updates")) / n if n else float("nan"))
               for k in STAT_KEYS}
        out.update(approx_kl=0.0, clip_fraction=0.0, learning_rate=float(self.cfg.learning_rate), gradient_steps=n,
                   buffer=self.size)
        return out

    # ------------------------------------------------------------------ checkpoint state
    def state_dict(self) -> dict:
        return {
            "net": self.net.state_dict(),
            "pi_opt": self.pi_opt.state_dict(),
            "q_opt": self.q_opt.state_dict(),
            "ent_opt": self.ent_opt.state_dict(),
            "steps": int(self.steps),
            "updates": int(self.updates),
            "credit": float(self.credit),
            "torch_gen": self.gen.get_state(),
            "np_rng": self.np_rng.bit_generator.state,
            "buffer": {k: torch.from_numpy(v[: self.size].copy()) for k, v in self.buf.items()},
            "buffer_ptr": int(self.ptr),
            "buffer_size": int(self.size),
        }

    def load_state_dict(self, d: dict) -> None:
        self.net.load_state_dict(d["net"])
        self.pi_opt.load_state_dict(d["pi_opt"])
        self.q_opt.load_state_dict(d["q_opt"])
        self.ent_opt.load_state_dict(d["ent_opt"])
        self.steps, self.updates, self.credit = int(d["steps"]), int(d["updates"]), float(d["credit"])
        self.gen.set_state(d["torch_gen"])
        self.np_rng.bit_generator.state = d["np_rng"]
        C, self.size, self.ptr = self.cfg.buffer_size, int(d["buffer_size"]), int(d["buffer_ptr"])
        self.buf = {}
        for k, v in d["buffer"].items():
            arr = v.cpu().numpy()
            self.buf[k] = np.zeros((C, *arr.shape[1:]), arr.dtype)
            self.buf[k][: len(arr)] = arr
