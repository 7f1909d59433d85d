"""Does a policy's memory know where the target is? A linear probe of its LSTM output.

Usage: .venv/bin/python experiments/probes/probe_features.py CHECKPOINT [CHECKPOINT ...] [--drones 1]
       [--envs 16] [--episodes 32] [--tdl 0.3] [--seed 5] [--t-max 1000]

Flies every PPO checkpoint through the evaluation's rollout (``acemsl.evaluate.evaluate_cell``: the
paper's 5x5x3 world, stochastic actions, TDL ``--tdl``) and records, for every active drone at
every decision step, the policy trunk's output (the LSTM features the action head reads) and the
privileged label of :meth:`acemsl.env.cts.CTSVecEnv.target_label` (the target's unit direction in
the camera frame and its distance / 5 m). A ridge regression is fitted on the first half of the
environments and scored on the other half (other episodes): R^2 per label dimension, 1 = the
features hold the label linearly, 0 = no better than its mean. A checkpoint trained with
``ppo.aux_target`` also reports the R^2 of its own auxiliary head.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from acemsl.encoder import r_squared  # noqa: E402
from ridge import ridge_fit, ridge_predict  # noqa: E402  (experiments/probes/ridge.py)
from acemsl.evaluate import evaluate_cell  # noqa: E402
from acemsl.export import load_policy_net  # noqa: E402
from acemsl.nn import squash_action  # noqa: E402

LABELS = ("dir x (forward)", "dir y (left)", "dir z (up)", "distance / 5 m")


class FeatureRecorder:
    """An evaluation policy (``evaluate_cell``'s interface) that samples the network's actions and
    records its features with the labels of the state each observation shows."""

    mode = "stochastic"

    def __init__(self, net, seed: int):
        if not hasattr(net, "pi_encoder"):
            raise SystemExit("probe_features: a PPO checkpoint is needed (this one holds a SAC network)")
        self.net = net.eval()
        self.image_size, self.vector_size, self.memory_size = net.cfg.image_size, net.cfg.vector_size, net.cfg.memory_size
        self.gen = torch.Generator().manual_seed(seed)
        self.env = None
        self.feats, self.labels, self.where, self.preds = [], [], [], []

    def attach(self, env, env_ids):
        """``evaluate_cell``'s ``start`` hook: keeps the environment, changes nothing."""
        self.env = env
        return env.reset_envs([])

    def initial_memory(self, batch: int) -> np.ndarray:
        return np.zeros((batch, 1, self.memory_size), np.float32)

    @torch.no_grad()
    def __call__(self, image, vector, memory):
        env, net = self.env, self.net
        B = len(image)
        h, c = torch.from_numpy(memory[:, 0]).split(self.memory_size // 2, -1)
        zeros = torch.zeros_like(h)  # the critic's memory: not used without the value
        vec = None if vector is None else torch.from_numpy(vector)[None]
        mu, log_std, _, (ph, pc, _, _), f = net.forward_features(torch.from_numpy(image)[None], vec,
                                                                 (h, c, zeros, zeros), with_value=False)
        # drones flying in a running episode (an environment that has done its episodes idles)
        active = (np.asarray(env.world.active) & ~env.done[:, None]).reshape(B)
        self.feats.append(f[0].numpy()[active])
        self.labels.append(env.target_label().reshape(B, -1)[active])
        self.where.append((np.arange(B) // env.N)[active])
        if net.aux_head is not None:
            self.preds.append(net.aux_head(f[0]).numpy()[active])
        action = squash_action(mu + log_std.exp() * torch.randn(mu.shape, generator=self.gen))[0]
        return action.numpy(), torch.cat([ph, pc], -1)[:, None].numpy()


def collect(path: str, drones: int, envs: int, episodes: int, tdl: float, seed: int, t_max: int = 1000):
    """-> features [M, F], labels [M, 4], environment index [M], head predictions [M, 4] or None."""
    rec = FeatureRecorder(load_policy_net(path), seed)
    evaluate_cell(rec, tdl, drones, "5x5x3", episodes=episodes, seed=seed, n_envs=envs, t_max=t_max, start=rec.attach)
    cat = np.concatenate
    return cat(rec.feats), cat(rec.labels), cat(rec.where), (cat(rec.preds) if rec.preds else None)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--drones", type=int, default=1)
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--episodes", type=int, default=32)
    ap.add_argument("--tdl", type=float, default=0.3)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--t-max", type=int, default=1000)
    ap.add_argument("--ridge", type=float, default=1.0)
    args = ap.parse_args(argv)
    envs = min(args.envs, args.episodes)  # as evaluate_cell runs them
    if envs < 2:
        ap.error("--envs, --episodes: at least 2 each (half of the environments fit the probe, the other half score it)")
    print(f"linear probe of the policy LSTM output, {args.episodes} episodes in {args.envs} environments, "
          f"{args.drones} drone(s), TDL {args.tdl}, "
          f"fit on environments 0-{envs // 2 - 1}, scored on the rest; R^2 per label: " + ", ".join(LABELS))
    for path in args.checkpoints:
        F, L, where, P = collect(path, args.drones, envs, args.episodes, args.tdl, args.seed, args.t_max)
        fit, test = where < envs // 2, where >= envs // 2
        w = ridge_fit(F[fit], L[fit], args.ridge)
        line = f"{path}: {int(test.sum())} test samples, probe R^2 " + " ".join(
            f"{v:+.2f}" for v in r_squared(ridge_predict(w, F[test]), L[test]))
        if P is not None:
            line += ", own head R^2 " + " ".join(f"{v:+.2f}" for v in r_squared(P[test], L[test]))
        print(line, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
