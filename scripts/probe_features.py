"""Does a policy's memory know where the target is? A linear probe of its LSTM output.

Usage: .venv/bin/python scripts/probe_features.py CHECKPOINT [CHECKPOINT ...] [--envs 16]
       [--steps 400] [--tdl 0.3] [--seed 5]

Flies every PPO checkpoint (stochastic actions, the training config's environment at TDL
``--tdl``) for ``--steps`` decision steps in ``--envs`` environments and records, for every
active drone at every step, the policy trunk's output (the LSTM features the action head reads)
and the privileged label of :meth:`acemsl.env.cts.CTSVecEnv.target_label` (the target's unit
direction in the camera frame and its distance / 5 m). A ridge regression is fitted on the
first half of the environments and scored on the other half (other episodes): R^2 per label
dimension, 1 = the features hold the label linearly, 0 = no better than its mean. A checkpoint
trained with ``ppo.aux_target`` also reports the R^2 of its own auxiliary head.
"""

from __future__ import annotations

import argparse
import json
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from acemsl.config import TrainConfig, validate  # noqa: E402
from acemsl.env.cts import CTSVecEnv  # noqa: E402
from acemsl.nn import squash_action  # noqa: E402
from acemsl.train import build_net, load_checkpoint, stage_env_config  # noqa: E402

LABELS = ("dir x (forward)", "dir y (left)", "dir z (up)", "distance / 5 m")


def collect(path: str, envs: int, steps: int, tdl: float, seed: int):
    """-> features [M, F], labels [M, 4], environment index [M], head predictions [M, 4] or None."""
    data = load_checkpoint(path)
    cfg = validate(TrainConfig, json.loads(data["config"]))
    stage = next(s for s in cfg.stages if s.name == data["stage"])
    if stage.algo != "ppo":
        raise SystemExit(f"{path}: a PPO checkpoint is needed (stage {stage.name!r} uses {stage.algo})")
    env_cfg = stage_env_config(cfg, stage)
    env_cfg = env_cfg.model_copy(update={"sim": env_cfg.sim.model_copy(update={"n_envs": envs}), "epsilon": tdl})
    net = build_net(cfg, stage, env_cfg)
    net.load_state_dict(data["net"] if "net" in data else data["ppo"]["net"])
    net.eval()
    env = CTSVecEnv(env_cfg, seed=seed)
    obs, _ = env.reset(seed=seed)
    E, N = env.E, env.N
    B = E * N
    mem = net.initial_state(B)
    gen = torch.Generator().manual_seed(seed)
    feats, labels, where, preds = [], [], [], []
    env_of = np.repeat(np.arange(E), N)
    with torch.no_grad():
        for _ in range(steps):
            img = torch.from_numpy(obs["image"]).reshape(1, B, *obs["image"].shape[2:])
            vec = torch.from_numpy(obs["vector"]).reshape(1, B, -1) if "vector" in obs else None
            mu, log_std, _, new, f = net._forward(img, vec, mem, True)
            active = np.asarray(env.world.active).reshape(B) & ~np.repeat(env.done, N)
            feats.append(f[0].numpy()[active])
            labels.append(env.target_label().reshape(B, -1)[active])
            where.append(env_of[active])
            if net.aux_head is not None:
                preds.append(net.aux_head(f[0]).numpy()[active])
            action = squash_action(mu + log_std.exp() * torch.randn(mu.shape, generator=gen))[0]
            obs, _, term, trunc, info = env.step(action.numpy().reshape(E, N, -1))
            reset = (term | trunc).reshape(B) | np.repeat(info["episode_done"], N)
            mem = tuple(m * torch.from_numpy(~reset).float()[:, None] for m in new)
    env.close()
    cat = np.concatenate
    return cat(feats), cat(labels), cat(where), (cat(preds) if preds else None)


def r2(pred: np.ndarray, label: np.ndarray) -> np.ndarray:
    return 1.0 - ((pred - label) ** 2).mean(0) / np.maximum(label.var(0), 1e-12)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--tdl", type=float, default=0.3)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--ridge", type=float, default=1.0)
    args = ap.parse_args(argv)
    if args.envs < 2:
        ap.error("--envs: at least 2 (half of them fit the probe, the other half score it)")
    print(f"linear probe of the policy LSTM output, {args.envs} environments x {args.steps} steps at TDL {args.tdl}, "
          f"fit on environments 0-{args.envs // 2 - 1}, scored on the rest; R^2 per label: " + ", ".join(LABELS))
    for path in args.checkpoints:
        F, L, where, P = collect(path, args.envs, args.steps, args.tdl, args.seed)
        fit, test = where < args.envs // 2, where >= args.envs // 2
        X = np.c_[F, np.ones(len(F))]
        w = np.linalg.solve(X[fit].T @ X[fit] + args.ridge * np.eye(X.shape[1]), X[fit].T @ L[fit])
        line = f"{path}: {int(test.sum())} test samples, probe R^2 " + " ".join(f"{v:+.2f}" for v in r2(X[test] @ w, L[test]))
        if P is not None:
            line += ", own head R^2 " + " ".join(f"{v:+.2f}" for v in r2(P[test], L[test]))
        print(line, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
