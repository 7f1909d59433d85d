"""SAC baseline: learning on a one-step task, terminal vs truncated targets, replay of ended
transitions, exact checkpoint round trip, action bounds and shapes."""

from __future__ import annotations

import copy
import io

import numpy as np
import pytest
import torch

from acemsl.algo.sac import SAC, SACConfig, SACNet, td_target


@pytest.fixture(autouse=True)
def _one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


class TargetEnv:
    """One-step episodes: the vector observation holds x ~ U[-1, 1]; reward -(a0 - x)^2; terminated
    every step. A policy ignoring x earns about -1/3 with its mean action; the optimum is 0."""

    def __init__(self, E=32, N=2, size=36, seed=0, visual=False):
        self.E, self.N, self.visual = E, N, visual
        self.rng = np.random.default_rng(seed)
        self.img = np.zeros((E, N, 3, size, size), np.uint8)
        self.x = np.zeros((E, N, 1), np.float32)
        self.actions = []

    def _obs(self):
        return {"image": self.img} if self.visual else {"image": self.img, "vector": self.x.copy()}

    def reset(self, seed=None, options=None):
        self.x = self.rng.uniform(-1, 1, (self.E, self.N, 1)).astype(np.float32)
        return self._obs(), {}

    def step(self, a):
        self.actions.append(np.array(a))
        r = -(a[..., 0] - self.x[..., 0]) ** 2
        final = self._obs()
        self.x = self.rng.uniform(-1, 1, (self.E, self.N, 1)).astype(np.float32)
        term = np.ones((self.E, self.N), bool)
        info = {"alive": np.ones((self.E, self.N), bool), "episode_done": np.ones(self.E, bool),
                "episodes": [{"env": e, "success": False, "length": 1, "returns": r[e].tolist()} for e in range(self.E)],
                "final_obs": final, "_final_obs": np.ones(self.E, bool)}
        return self._obs(), r.astype(np.float32), term, np.zeros_like(term), info


class ScriptedEnv:
    """E=3 envs x N=2 drones, episodes of 3 steps; vector obs = [episode id, t]. At the last step env 0
    terminates (both drones), env 1 times out (truncated), env 2 times out for drone 0 while drone 1
    is dead after its first step (not alive). Same-step autoreset: the returned obs of an ended env
    is [id + 1, 0], its last obs [id, 3] is in final_obs."""

    E, N, L = 3, 2, 3

    def __init__(self):
        self.img = np.zeros((self.E, self.N, 3, 36, 36), np.uint8)

    def _obs(self):
        v = np.stack([self.ep, self.t], -1).astype(np.float32)
        return {"image": self.img, "vector": np.repeat(v[:, None], self.N, 1)}

    def reset(self, seed=None, options=None):
        self.t, self.ep = np.zeros(self.E), np.zeros(self.E)
        return self._obs(), {}

    def step(self, a):
        alive = np.ones((self.E, self.N), bool)
        alive[2, 1] = self.t[2] == 0
        self.t += 1
        last = self.t == self.L
        term = np.zeros((self.E, self.N), bool)
        term[0] = last[0]
        trunc = np.zeros((self.E, self.N), bool)
        trunc[1] = last[1]
        trunc[2, 0] = last[2]
        info = {"alive": alive, "episode_done": last, "episodes": []}
        if last.any():
            info["final_obs"], info["_final_obs"] = self._obs(), last.copy()
            info["episodes"] = [{"env": int(e), "success": e == 0, "length": 3, "returns": [0.0, 0.0]} for e in np.flatnonzero(last)]
            self.t[last], self.ep[last] = 0, self.ep[last] + 1
        reward = np.where(alive, 1.0, 0.0).astype(np.float32)
        return self._obs(), reward, term, trunc, info


def make_sac(env, seed=0, vector=1, **kw):
    cfg = SACConfig(**{"hidden_units": 16, "batch_size": 16, "warmup_steps": 32, "time_horizon": 8, **kw})
    torch.manual_seed(seed)
    net = SACNet.from_config(cfg, image_size=36, vector_size=vector)
    sac = SAC(net, cfg, seed=seed)
    obs, _ = env.reset()
    sac.start(env, obs)
    return sac


def mean_action_reward(sac, seed=123):
    env = TargetEnv(seed=seed)
    obs, _ = env.reset()
    out = []
    for _ in range(10):
        obs, r, *_ = env.step(sac.act(obs, deterministic=True))
        out.append(r.mean())
    return float(np.mean(out))


@pytest.mark.slow
def test_learns_one_step_continuous_task():
    # 64 agents; learning rate 3e-3 and batch 32 (not the paper's) so ~270 gradient steps suffice
    env = TargetEnv()
    sac = make_sac(env, hidden_units=32, batch_size=32, learning_rate=3e-3, steps_per_update=5.0, warmup_steps=128)
    untrained = mean_action_reward(sac)
    assert untrained < -0.25  # ~ -E[x^2] = -1/3: the untrained mean action ignores x
    blocks = []
    while sac.steps < 1536:
        blocks.append(sac.collect(env, T=4))
    # fractional accounting: one gradient step per 5 agent steps once the warm-up is stored
    assert sac.updates == int((sac.steps - 128) / 5.0)
    stats = sac.update(blocks)
    assert stats["approx_kl"] == 0.0 and stats["clip_fraction"] == 0.0 and stats["gradient_steps"] == sac.updates
    assert np.isfinite([stats[k] for k in ("policy_loss", "value_loss", "entropy", "entcoef")]).all()
    assert stats["entcoef"] < 0.5  # the coefficient is learned (entropy above target -4 at start)
    trained = mean_action_reward(sac)
    assert trained > -0.05, (untrained, trained)  # seeds 0-2 reach -0.004 to -0.01


def test_td_target_terminal_does_not_bootstrap_truncated_does():
    r = torch.tensor([1.0, 1.0, 0.5])
    term = torch.tensor([1.0, 0.0, 0.0])  # terminal; truncated (time-out) and ordinary are both 0
    y = td_target(r, term, torch.tensor([5.0, 5.0, -2.0]), torch.tensor([0.5, 0.5, 1.0]), 0.2, 0.9)
    assert torch.allclose(y, torch.tensor([1.0, 1.0 + 0.9 * (5.0 - 0.1), 0.5 + 0.9 * (-2.0 - 0.2)]))


def test_replay_stores_valid_transitions_with_final_obs_and_terminal_flags():
    env = ScriptedEnv()
    sac = make_sac(env, vector=2, warmup_steps=10_000)
    blk = sac.collect(env, T=6)  # two full episodes everywhere
    # 6 steps x 6 drones, minus env 2 drone 1 dead at steps t=1, 2 of both episodes
    assert blk.steps == sac.size == sac.steps == 36 - 4 and len(blk.episodes) == 6
    b = {k: v[: sac.size] for k, v in sac.buf.items()}
    # next obs is always the same episode's next step: ended ones come from final_obs, not the reset obs
    np.testing.assert_array_equal(b["next_vector"], b["vector"] + np.array([0.0, 1.0], np.float32))
    last = b["vector"][:, 1] == 2
    ended_env0 = last & (b["reward"] == 1.0) & (b["terminated"] == 1.0)
    assert ended_env0.sum() == 4  # env 0, both drones, both episodes
    assert b["terminated"][~last].sum() == 0 and b["terminated"].sum() == 4  # truncations stored as non-terminal
    assert sac.updates == 0


def _actions_and_params(sac, env, T):
    env.actions = []
    blk = sac.collect(env, T=T)
    return np.stack(env.actions), {k: v.clone() for k, v in sac.net.state_dict().items()}, blk.stats


@pytest.mark.slow
def test_state_dict_round_trip_reproduces_actions_and_updates():
    env = TargetEnv(E=4, N=2)
    sac = make_sac(env, seed=3, buffer_size=100)
    for _ in range(10):  # past warm-up, ring buffer wrapped
        sac.collect(env, T=8)
    assert sac.updates > 0 and sac.size == 100
    f = io.BytesIO()
    torch.save(sac.state_dict(), f)
    f.seek(0)
    data = torch.load(f, weights_only=True)
    env2 = copy.deepcopy(env)
    sac2 = make_sac(TargetEnv(E=4, N=2, seed=9), seed=99, buffer_size=100)  # different weights and RNGs
    sac2.load_state_dict(data)
    sac2.obs, sac2.mem = copy.deepcopy(sac.obs), tuple(m.clone() for m in sac.mem)
    assert (sac2.steps, sac2.updates, sac2.credit, sac2.ptr) == (sac.steps, sac.updates, sac.credit, sac.ptr)
    a1, p1, s1 = _actions_and_params(sac, env, 16)
    a2, p2, s2 = _actions_and_params(sac2, env2, 16)
    np.testing.assert_array_equal(a1, a2)
    assert s1["updates"] > 0 and s1 == s2
    for k in p1:
        assert torch.equal(p1[k], p2[k]), k
    for k in sac.buf:
        np.testing.assert_array_equal(sac.buf[k], sac2.buf[k])


@pytest.mark.parametrize("visual", [False, True])
def test_actions_bounded_with_batch_shape(visual):
    env = TargetEnv(E=3, N=2, visual=visual)
    sac = make_sac(env, vector=0 if visual else 1)
    assert sac.mem[0].shape == (6, 0)
    blk = sac.collect(env, T=40)
    a = np.stack(env.actions)
    assert a.shape == (40, 3, 2, 4) and a.dtype == np.float32
    assert np.abs(a).max() <= 1.0 and a.std() > 0.1  # stochastic, tanh-squashed
    assert blk.steps == 240 and sac.updates > 0
    assert sac.act(sac.obs, deterministic=True).shape == (3, 2, 4)


class FramedEnv(ScriptedEnv):
    """ScriptedEnv whose frames show the step: every pixel 16 * episode + 4 * t + 1, so a frame's
    features tell which observation it was."""

    def _obs(self):
        o = super()._obs()
        o["image"] = frames(o["vector"].reshape(-1, 2)).reshape(self.E, self.N, 3, 36, 36)
        return o


def frames(vector: np.ndarray) -> np.ndarray:
    value = (16 * vector[:, 0] + 4 * vector[:, 1] + 1).astype(np.uint8)
    return np.broadcast_to(value[:, None, None, None], (len(vector), 3, 36, 36)).copy()


def test_a_shared_frozen_encoder_encodes_each_frame_once_and_the_replay_keeps_features():
    env = FramedEnv()
    cfg = SACConfig(hidden_units=16, batch_size=8, warmup_steps=8, time_horizon=6, steps_per_update=2.0)
    torch.manual_seed(0)
    net = SACNet.from_config(cfg, image_size=36, vector_size=2, encoder_width=24)
    assert net.actor.cnn is None and net.q1.cnn is None and net.q1_target.cnn is None  # no CNN of their own
    before = {k: v.clone() for k, v in net.encoder.state_dict().items()}
    calls = []
    net.encoder.register_forward_hook(lambda m, i, o: calls.append(len(i[0])))
    sac = SAC(net, cfg, seed=0)
    obs, _ = env.reset()
    sac.start(env, obs)
    sac.collect(env, T=6)  # two episodes everywhere: ends at steps 3 and 6
    assert sac.updates > 0
    # once at the start (6 frames), once per step for the next frames (6), and at the two steps with ended
    # episodes once more for the last frames of the stored rows (5: env 2's drone 1 is dead); never in an update
    assert calls == [6, 6, 6, 6, 5, 6, 6, 6, 5], calls
    b = {k: v[: sac.size] for k, v in sac.buf.items()}
    assert "image" not in b and b["feat"].shape == (sac.size, 24)
    with torch.no_grad():
        want = net.encoder(torch.from_numpy(frames(b["vector"]))).numpy()
        want_next = net.encoder(torch.from_numpy(frames(b["next_vector"]))).numpy()
    np.testing.assert_allclose(b["feat"], want, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(b["next_feat"], want_next, rtol=1e-5, atol=1e-6)  # ended: the last frame, not the reset one
    for k, v in net.encoder.state_dict().items():
        assert torch.equal(v, before[k]), k  # the gradient steps never touch it
    # frames or their features give the same actions
    img = torch.from_numpy(frames(np.array([[0.0, 1.0], [2.0, 0.0]], np.float32)))
    vec = torch.zeros(2, 2)
    for x, y in zip(net.policy(img, vec), net.policy(net.encode(img), vec)):
        assert torch.equal(x, y)


def test_a_visual_only_sac_on_a_frozen_encoder_learns_from_features_alone():
    env = TargetEnv(E=3, N=2, visual=True)
    cfg = SACConfig(hidden_units=16, batch_size=8, warmup_steps=8, time_horizon=8)
    torch.manual_seed(0)
    net = SACNet.from_config(cfg, image_size=36, vector_size=0, encoder_width=24)
    sac = SAC(net, cfg, seed=0)
    obs, _ = env.reset()
    sac.start(env, obs)
    sac.collect(env, T=8)
    assert sac.updates > 0 and set(sac.buf) == {"feat", "next_feat", "action", "reward", "terminated"}
    assert sac.buf["feat"].shape == (cfg.buffer_size, 24)
    assert sac.act(sac.obs, deterministic=True).shape == (3, 2, 4)
