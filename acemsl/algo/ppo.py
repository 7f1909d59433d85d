"""PPO with ML-Agents semantics (paper "Training Algorithm", Table ppo-param).

* Collection: every drone of every environment acts with one shared policy (parameter
  sharing); each drone's trajectory is kept separately. Rollouts are gathered in blocks of
  ``time_horizon`` decision steps for all agents at once; a drone's trajectory is cut at its
  episode end and at the block end, which is ML-Agents' time-horizon cut: a cut bootstraps from
  V(next observation), a time-out (truncation) bootstraps from V(final observation), a true
  terminal (crash, success) does not.
* GAE(gamma, lambda) per trajectory; advantages normalised over the buffer; an update runs once
  the buffer holds at least ``buffer_size`` agent steps: ``num_epoch`` epochs over shuffled
  sequences, minibatches of ``batch_size`` steps.
* LSTM: trajectories are split into non-overlapping chunks of ``sequence_length`` (the last one
  zero-padded and masked); the memory stored at the first step of each chunk seeds it. Memory is
  zeroed when an episode ends.
* Loss: clipped surrogate + 0.5 * clipped value loss - beta * entropy, as ML-Agents 0.27's
  ``trust_region_policy_loss`` takes it (:func:`policy_loss`): the probability ratio and its clip
  per action dimension (the buffer keeps per-dimension log-probabilities; the advantage is
  broadcast over the 4 dimensions), the mean over steps and dimensions; the Gaussian entropy a
  mean over action dimensions (:func:`acemsl.nn.gaussian_entropy`). Adam, no gradient clipping; learning rate, clip epsilon and beta decay linearly over ``max_steps`` to 1e-10,
  0.1 and 1e-5.
* Fast path: with frozen image encoders (``NetworkConfig.encoder.freeze``) every frame is encoded
  once, at collection; the block keeps the encodings (``feat_pi``, ``feat_v``) instead of the
  images, and the update's epochs train the dense layers, LSTM and heads on them without running
  the CNN again. The gradients are the same as with the images (the encoder is constant).
* Actions sent to the environment are ``clamp(sample, -3, 3) / 3``; the buffer keeps the
  unclipped sample for the log-probabilities.
* Extension (``PPOConfig.aux_target`` set, not in the paper): the block also keeps the
  environment's privileged target labels (:meth:`~acemsl.env.cts.CTSVecEnv.target_label`) and the
  loss gains ``aux_target.weight`` times the masked mean squared error of the network's auxiliary head.
* Extension (``NetConfig.critic_extra > 0``, not in the paper): an asymmetric critic. The same
  labels go into the critic (and only the critic) at every step, including the value of a
  truncated episode's final state (``info["final_label"]``) and the bootstrap value.
* Extension (``PPOConfig.teacher`` set, not in the paper): with a scripted teacher attached
  (``PPO.teacher``, an :class:`acemsl.teacher.SearchTeacher` on the same environment), the block
  keeps the teacher's action for every collected state and the loss gains ``teacher.weight``
  (falling linearly to 0 with ``teacher.schedule = "linear"``) times the masked mean squared error
  between the policy's mean and ``3 x`` that action (ML-Agents' clip maps ``3 a`` back to ``a``),
  a behaviour-cloning term kept during reinforcement learning (DAPG, Rajeswaran et al. 2018).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from acemsl.config import PPOConfig
from acemsl.nn import ActorCritic, cloning_error, gaussian_entropy, gaussian_log_prob_per_dim, squash_action

__all__ = ["PPO", "Block", "compute_gae", "make_sequences", "policy_loss"]


@dataclass
class Block:
    """One rollout block, arrays ``[T, B, ...]`` (T decision steps, B = E x N agents)."""

    image: torch.Tensor | None  # uint8 [T, B, 3, H, W]; None when the encoders are frozen (see ``feat_pi``)
    vector: torch.Tensor | None  # float32 [T, B, V] (raw, unnormalised)
    action: torch.Tensor  # [T, B, A] unclipped samples
    logp: torch.Tensor  # [T, B, A] log-probability of each action dimension
    value: torch.Tensor  # [T, B]
    memory: torch.Tensor  # [T, B, 4, h] recurrent state before each step
    reward: np.ndarray  # [T, B]
    valid: np.ndarray  # [T, B] the agent acted
    terminated: np.ndarray  # [T, B]
    truncated: np.ndarray  # [T, B]
    trunc_value: np.ndarray  # [T, B] V(final obs) where truncated
    last_value: np.ndarray  # [B] V(obs after the block)
    advantage: np.ndarray | None = None
    returns: np.ndarray | None = None
    episodes: list = field(default_factory=list)
    aux: torch.Tensor | None = None  # [T, B, 4] privileged target labels (PPOConfig.aux_target, NetConfig.critic_extra)
    teacher: torch.Tensor | None = None  # [T, B, A] the scripted teacher's actions (PPOConfig.teacher)
    # frozen encoders (NetworkConfig.encoder.freeze): each frame encoded once, at collection, in place of the image
    feat_pi: torch.Tensor | None = None  # float32 [T, B, H] the policy encoder's output
    feat_v: torch.Tensor | None = None  # float32 [T, B, H] the critic's (None when it shares the policy's)

    @property
    def steps(self) -> int:
        return int(self.valid.sum())

    def to(self, device) -> "Block":
        """The same block with its tensors on ``device`` (blocks from Ray workers arrive on the CPU)."""
        for k in ("image", "vector", "action", "logp", "value", "memory", "aux", "teacher", "feat_pi", "feat_v"):
            v = getattr(self, k)
            if v is not None:
                setattr(self, k, v.to(device))
        return self


def compute_gae(reward, value, valid, terminated, truncated, trunc_value, last_value, gamma, lambd):
    """GAE per trajectory over a block (numpy, vectorised over agents). Returns (advantage, returns)."""
    T, B = reward.shape
    adv = np.zeros((T, B))
    last = np.zeros(B)
    ended = terminated | truncated
    for t in range(T - 1, -1, -1):
        nv = last_value if t == T - 1 else value[t + 1]
        nv = np.where(truncated[t], trunc_value[t], nv)
        nv = np.where(terminated[t], 0.0, nv)
        delta = reward[t] + gamma * nv - value[t]
        cont = (~ended[t]) & (t < T - 1)
        a = delta + gamma * lambd * np.where(cont, last, 0.0)
        adv[t] = np.where(valid[t], a, 0.0)
        last = adv[t]
    return adv, adv + np.where(valid, value, 0.0)


def make_sequences(valid: np.ndarray, ended: np.ndarray, length: int) -> list[tuple[int, int, int]]:
    """Chunks ``(t0, b, n)`` of at most ``length`` steps that never cross an episode boundary."""
    T, B = valid.shape
    prev_ok = np.zeros_like(valid)
    prev_ok[1:] = valid[:-1] & ~ended[:-1]
    start = valid & ~prev_ok  # first step of a trajectory piece in this block
    out = []
    for b in range(B):
        starts = np.flatnonzero(start[:, b])
        for s in starts:
            stop = s
            while stop < T and valid[stop, b]:
                stop += 1
                if ended[stop - 1, b]:
                    break
            for t0 in range(s, stop, length):
                out.append((int(t0), b, int(min(length, stop - t0))))
    return out


def policy_loss(logp: torch.Tensor, logp_old: torch.Tensor, advantage: torch.Tensor, mask: torch.Tensor,
                epsilon: float) -> torch.Tensor:
    """ML-Agents 0.27's clipped surrogate (``ModelUtils.trust_region_policy_loss``): per action
    dimension ``r_i = exp(logp_i - logp_old_i)``, the advantage broadcast over the dimensions,
    ``-mean(min(r_i A, clip(r_i, 1 - eps, 1 + eps) A))`` over the masked steps and the dimensions.

    ``logp``, ``logp_old``: ``[..., A]``; ``advantage``, ``mask``: ``[...]``."""
    ratio = torch.exp(logp - logp_old)
    A = advantage[..., None]
    surr = torch.min(ratio * A, torch.clamp(ratio, 1.0 - epsilon, 1.0 + epsilon) * A)
    m = mask[..., None].expand_as(surr)
    return -(surr * m).sum() / m.sum().clamp_min(1.0)


class PPO:
    def __init__(self, net: ActorCritic, cfg: PPOConfig, device: str | torch.device = "cpu", seed: int = 0):
        self.net = net.to(device)
        self.cfg = cfg
        self.device = torch.device(device)
        self.opt = torch.optim.Adam(self.net.parameters(), lr=cfg.learning_rate)
        self.gen = torch.Generator(device="cpu").manual_seed(seed)
        self.np_rng = np.random.default_rng(seed)
        self.steps = 0  # agent steps collected
        self.updates = 0
        self.obs = None
        self.mem = None
        self.teacher = None  # a SearchTeacher on the collection env (PPOConfig.teacher)

    # ------------------------------------------------------------------ schedules
    def progress(self) -> float:
        return min(1.0, self.steps / self.cfg.max_steps)

    def schedule(self) -> tuple[float, float, float]:
        """(learning rate, clip epsilon, beta) at the current step."""
        c = self.cfg
        if c.lr_schedule == "constant":
            return c.learning_rate, c.epsilon, c.beta
        p = self.progress()

        def lin(start: float, end: float) -> float:  # ML-Agents' linear decay, never below its end value
            return start if start <= end else start + (end - start) * p

        return lin(c.learning_rate, 1e-10), lin(c.epsilon, 0.1), lin(c.beta, 1e-5)

    def teacher_weight(self) -> float:
        """The behaviour-cloning weight at the current step (``teacher.weight``, its schedule; 0 without a teacher)."""
        t = self.cfg.teacher
        if t is None:
            return 0.0
        return t.weight * (1.0 - self.progress()) if t.schedule == "linear" else t.weight

    # ------------------------------------------------------------------ acting
    def _tensors(self, obs, B):
        """The observation as tensors ``[1, B, ...]`` on the learner's device (images that a device
        renderer keeps as tensors stay where they are: no copy through the host)."""
        def t(x):
            return torch.as_tensor(x if torch.is_tensor(x) else np.ascontiguousarray(x), device=self.device)

        img = t(obs["image"]).reshape(1, B, *obs["image"].shape[2:])
        vec = t(obs["vector"]).reshape(1, B, -1) if "vector" in obs else None
        return img, vec

    def start(self, env, obs) -> None:
        self.obs = obs
        self.mem = self.net.initial_state(env.E * env.N, self.device)

    @torch.no_grad()
    def collect(self, env, T: int | None = None) -> Block:
        """Run ``T`` (default ``time_horizon``) decision steps in every environment."""
        T = T or self.cfg.time_horizon
        E, N = env.E, env.N
        B = E * N
        net = self.net
        net.eval()
        imgs, vecs, acts, logps, vals, mems, auxs, teach, f_pis, f_vs = [], [], [], [], [], [], [], [], [], []
        frozen = net.encoders_frozen()  # the fast path: keep each frame's encoding, not the frame
        if self.cfg.teacher is not None and self.teacher is None:
            raise ValueError("ppo.teacher needs a teacher attached to the collector (PPO.teacher)")
        teacher = self.teacher if self.cfg.teacher is not None else None
        critic_labels = net.cfg.critic_extra > 0  # an asymmetric critic reads the labels too
        with_labels = self.cfg.aux_target is not None or critic_labels
        label = None
        rew = np.zeros((T, B))
        valid = np.zeros((T, B), bool)
        term = np.zeros((T, B), bool)
        trunc = np.zeros((T, B), bool)
        tval = np.zeros((T, B))
        episodes = []
        obs, mem = self.obs, self.mem
        for t in range(T):
            img, vec = self._tensors(obs, B)
            if with_labels:  # the labels of the state this observation shows
                label = torch.from_numpy(env.target_label().reshape(B, -1)).to(self.device)
            enc = net.encode(img) if frozen else None
            mu, log_std, v, new_mem = net(img, vec, mem, privileged=label[None] if critic_labels else None, encoded=enc)
            noise = torch.randn(mu.shape, generator=self.gen).to(self.device)
            sample = mu + log_std.exp() * noise
            if frozen:
                f_pis.append(enc[0][0])
                if enc[1] is not None:
                    f_vs.append(enc[1][0])
            else:
                imgs.append(img[0])
            vecs.append(vec[0] if vec is not None else None)
            acts.append(sample[0])
            logps.append(gaussian_log_prob_per_dim(sample, mu, log_std)[0])
            vals.append(v[0])
            mems.append(torch.stack(mem, 1))
            if with_labels:
                auxs.append(label)
            if teacher is not None:  # what the teacher would do in this state (labels only)
                teach.append(torch.from_numpy(teacher.act().reshape(B, -1)).to(self.device))
            a_env = squash_action(sample[0]).cpu().numpy().reshape(E, N, -1)
            obs, r, te, tr, info = env.step(a_env)
            if teacher is not None:
                teacher.observe_step(te, tr, info)
            rew[t] = r.reshape(B)
            valid[t] = info["alive"].reshape(B)
            term[t] = te.reshape(B)
            trunc[t] = tr.reshape(B)
            if trunc[t].any():
                idx = np.flatnonzero(trunc[t])
                f_img, f_vec = self._tensors(info["final_obs"], B)
                sel = torch.from_numpy(idx).to(self.device)
                f_lab = None
                if critic_labels:  # the labels of the final states, before the reset
                    f_lab = torch.from_numpy(info["final_label"].reshape(B, -1)).to(self.device)[None, sel]
                fv, _ = net.value(f_img[:, sel], None if f_vec is None else f_vec[:, sel], tuple(m[sel] for m in new_mem),
                                  privileged=f_lab)
                tval[t, idx] = fv[0].cpu().numpy()
            episodes += info["episodes"]
            reset = (te | tr).reshape(B) | np.repeat(info["episode_done"], N)
            if reset.any():
                keep = torch.from_numpy(~reset).to(self.device).float()[:, None]
                new_mem = tuple(m * keep for m in new_mem)
            mem = new_mem
        img, vec = self._tensors(obs, B)
        last_label = torch.from_numpy(env.target_label().reshape(1, B, -1)).to(self.device) if critic_labels else None
        last, _ = net.value(img, vec, mem, privileged=last_label)
        self.obs, self.mem = obs, mem
        block = Block(
            image=torch.stack(imgs) if imgs else None,
            feat_pi=torch.stack(f_pis) if f_pis else None,
            feat_v=torch.stack(f_vs) if f_vs else None,
            vector=torch.stack(vecs) if vecs[0] is not None else None,
            action=torch.stack(acts),
            logp=torch.stack(logps),
            value=torch.stack(vals),
            memory=torch.stack(mems),
            reward=rew,
            valid=valid,
            terminated=term,
            truncated=trunc,
            trunc_value=tval,
            last_value=last[0].cpu().numpy(),
            episodes=episodes,
            aux=torch.stack(auxs) if with_labels else None,
            teacher=torch.stack(teach) if teacher is not None else None,
        )
        block.advantage, block.returns = compute_gae(
            rew, block.value.cpu().numpy(), valid, term, trunc, tval, block.last_value, self.cfg.gamma, self.cfg.lambd
        )
        self.absorb(block)
        return block

    def absorb(self, block: Block) -> None:
        """Count a collected block and update the observation normaliser with its valid vectors
        (after every local block; the learner does it for blocks collected by Ray workers)."""
        if self.net.normalizer is not None and block.vector is not None:
            self.net.normalizer.update(block.vector[torch.tensor(block.valid, device=self.device)])
        self.steps += block.steps

    # ------------------------------------------------------------------ learning
    def update(self, blocks: list[Block]) -> dict[str, float]:
        """``num_epoch`` epochs of minibatch updates over the sequences of ``blocks``."""
        cfg, net, dev = self.cfg, self.net, self.device
        L = cfg.sequence_length
        seqs = []
        offset = 0
        for blk in blocks:
            T, B = blk.valid.shape
            for t0, b, n in make_sequences(blk.valid, blk.terminated | blk.truncated, L):
                seqs.append((offset + t0 * B + b, n, B))
            offset += T * B
        cat = lambda xs: torch.cat([x.reshape(-1, *x.shape[2:]) for x in xs])  # noqa: E731
        fast = blocks[0].feat_pi is not None
        if any((b.feat_pi is not None) != fast for b in blocks):
            raise ValueError("PPO.update: blocks mix stored images and stored encodings")
        if fast and not net.encoders_frozen():
            raise ValueError("PPO.update: blocks of encoded frames need frozen encoders (net.encoder.freeze)")
        image = None if fast else cat([b.image for b in blocks])
        f_pi = cat([b.feat_pi for b in blocks]) if fast else None
        f_v = cat([b.feat_v for b in blocks]) if fast and blocks[0].feat_v is not None else None
        vector = cat([b.vector for b in blocks]) if blocks[0].vector is not None else None
        action = cat([b.action for b in blocks])
        logp_old = cat([b.logp for b in blocks])
        v_old = cat([b.value for b in blocks])
        memory = cat([b.memory for b in blocks])
        with_aux = cfg.aux_target is not None
        critic_labels = net.cfg.critic_extra > 0
        if with_aux and net.aux_head is None:
            raise ValueError("ppo.aux_target needs a network with an auxiliary head")
        if with_aux or critic_labels:
            if any(b.aux is None for b in blocks):
                raise ValueError("ppo.aux_target and an asymmetric critic (net.critic_target) need blocks with target labels")
            aux = cat([b.aux for b in blocks])
        bc_w = self.teacher_weight()
        with_bc = self.cfg.teacher is not None
        if with_bc:
            if any(b.teacher is None for b in blocks):
                raise ValueError("ppo.teacher needs blocks with the teacher's actions")
            teacher_act = cat([b.teacher for b in blocks])
        adv = np.concatenate([b.advantage.reshape(-1) for b in blocks])
        ret = np.concatenate([b.returns.reshape(-1) for b in blocks])
        valid = np.concatenate([b.valid.reshape(-1) for b in blocks])
        a_valid = adv[valid]
        adv = (adv - a_valid.mean()) / (a_valid.std() + 1e-10)
        adv_t = torch.as_tensor(adv, dtype=torch.float32, device=dev)
        ret_t = torch.as_tensor(ret, dtype=torch.float32, device=dev)
        S = len(seqs)
        # index [L, S] into the flat buffer; padding points at step 0 and is masked out
        index = np.zeros((L, S), dtype=np.int64)
        mask = np.zeros((L, S), dtype=np.float32)
        for j, (start, n, B) in enumerate(seqs):
            index[:n, j] = start + B * np.arange(n)
            mask[:n, j] = 1.0
        index_t = torch.from_numpy(index).to(dev)
        mask_t = torch.from_numpy(mask).to(dev)
        lr, eps, beta = self.schedule()
        for g in self.opt.param_groups:
            g["lr"] = lr
        per_mb = max(1, cfg.batch_size // L)
        n_mb = max(1, S // per_mb)
        stats = {"policy_loss": 0.0, "value_loss": 0.0, "entropy": 0.0, "approx_kl": 0.0, "clip_fraction": 0.0}
        if with_aux:
            stats["aux_loss"] = 0.0
        if with_bc:
            stats["bc_loss"] = 0.0
        count = 0
        net.train()
        for _ in range(cfg.num_epoch):
            order = self.np_rng.permutation(S)
            for k in range(n_mb):
                cols = torch.from_numpy(order[k * per_mb:(k + 1) * per_mb]).to(dev)
                idx = index_t[:, cols]
                m = mask_t[:, cols]
                flat = idx.reshape(-1)
                shape = idx.shape
                img = None if fast else image[flat].reshape(*shape, *image.shape[1:])
                enc = None
                if fast:
                    enc = (f_pi[flat].reshape(*shape, -1), None if f_v is None else f_v[flat].reshape(*shape, -1))
                vec = vector[flat].reshape(*shape, -1) if vector is not None else None
                mem0 = memory[idx[0]]  # [S_mb, 4, h]
                state = tuple(mem0[:, i] for i in range(4))
                label = aux[flat].reshape(*shape, -1) if (with_aux or critic_labels) else None
                priv = label if critic_labels else None
                if with_aux:
                    mu, log_std, v, _, pred = net.forward_aux(img, vec, state, privileged=priv, encoded=enc)
                else:
                    mu, log_std, v, _ = net(img, vec, state, privileged=priv, encoded=enc)
                a = action[flat].reshape(*shape, -1)
                logp = gaussian_log_prob_per_dim(a, mu, log_std)  # [L, S, A]
                lp_old = logp_old[flat].reshape(*shape, -1)
                A = adv_t[flat].reshape(shape)
                pol_loss = policy_loss(logp, lp_old, A, m, eps)
                denom = m.sum().clamp_min(1.0)
                R = ret_t[flat].reshape(shape)
                vo = v_old[flat].reshape(shape)
                v_clip = vo + torch.clamp(v - vo, -eps, eps)
                value_loss = (torch.max((R - v) ** 2, (R - v_clip) ** 2) * m).sum() / denom
                entropy = gaussian_entropy(log_std)
                loss = pol_loss + 0.5 * value_loss - beta * entropy
                if with_aux:
                    aux_loss = (((pred - label) ** 2).sum(-1) * m).sum() / denom
                    loss = loss + cfg.aux_target.weight * aux_loss
                    stats["aux_loss"] += aux_loss.item()
                if with_bc:
                    tgt = teacher_act[flat].reshape(*shape, -1)
                    bc_loss = (cloning_error(mu, tgt).mean(-1) * m).sum() / denom
                    loss = loss + bc_w * bc_loss
                    stats["bc_loss"] += bc_loss.item()
                self.opt.zero_grad(set_to_none=True)
                loss.backward()
                self.opt.step()
                with torch.no_grad():
                    log_ratio = (logp - lp_old).sum(-1)  # of the joint action
                    ratio = log_ratio.exp()
                    kl = (((ratio - 1) - log_ratio) * m).sum() / denom
                    cf = ((((logp - lp_old).exp() - 1).abs() > eps).float().mean(-1) * m).sum() / denom
                stats["policy_loss"] += pol_loss.item()
                stats["value_loss"] += value_loss.item()
                stats["entropy"] += entropy.item()
                stats["approx_kl"] += float(kl)
                stats["clip_fraction"] += float(cf)
                count += 1
        self.updates += 1
        out = {"aux_loss": float("nan"), "bc_loss": float("nan")} | {k: v / max(count, 1) for k, v in stats.items()}
        out.update(learning_rate=lr, epsilon=eps, beta=beta, sequences=S, minibatches=count)
        if with_bc:
            out["bc_weight"] = bc_w
        return out

    # ------------------------------------------------------------------ checkpoint state
    def state_dict(self) -> dict:
        return {
            "net": self.net.state_dict(),
            "opt": self.opt.state_dict(),
            "steps": self.steps,
            "updates": self.updates,
            "torch_gen": self.gen.get_state(),
            "np_rng": self.np_rng.bit_generator.state,
        }

    def load_state_dict(self, d: dict) -> None:
        self.net.load_state_dict(d["net"])
        self.opt.load_state_dict(d["opt"])
        self.steps = int(d["steps"])
        self.updates = int(d["updates"])
        self.gen.set_state(d["torch_gen"])
        self.np_rng.bit_generator.state = d["np_rng"]
