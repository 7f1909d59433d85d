"""SAC-AEC agent-steps per second (collection with its inline gradient steps) for the cpu preset
(64x64), for both paths side by side in one run:

* ``end-to-end``: actor and twin Q train CNNs of their own; the replay stores frames;
* ``fast``: the shipped frozen encoder (``net.encoder.init=acemsl/models/encoder64.pt``,
  ``net.encoder.freeze=true``) shared by actor and twin Q; each frame is encoded once at
  collection, the replay stores features and the gradient steps never run a CNN.

E = 18 environments, one drone, the paper's SAC settings (one gradient step per 10 agent steps,
batch 128). Times ``--blocks`` collection blocks of ``time_horizon`` decisions after one warm-up
block (the replay's warm-up filled), with torch at ``--collect-threads`` threads (the trainer's
``collect_threads``, default 1: SAC learns inside its collection); the last line gives the fast
path's speed-up at the first thread count.

Usage: ``.venv/bin/python bench/sac.py [--paths end-to-end fast] [--blocks 3] [--envs 18] [--collect-threads 1 2]``
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import torch  # noqa: E402

from acemsl.train import Trainer, resolve_config  # noqa: E402

FAST = ["net.encoder.init=acemsl/models/encoder64.pt", "net.encoder.freeze=true"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--paths", nargs="+", default=["end-to-end", "fast"], choices=["end-to-end", "fast"])
    ap.add_argument("--blocks", type=int, default=3)
    ap.add_argument("--envs", type=int, default=18)
    ap.add_argument("--collect-threads", type=int, nargs="+", default=[1])
    args = ap.parse_args()
    print(f"# bench/sac.py: SAC-AEC stage 1, 64x64, E = {args.envs}, {os.cpu_count()} CPUs, torch {torch.__version__}")
    print(f"{'path':>10} {'threads':>8} {'agent-steps/s':>20} {'gradient steps/s':>17}")
    rates = {}
    for path, threads in [(p, t) for p in args.paths for t in args.collect_threads]:
        torch.set_num_threads(threads)
        cfg = resolve_config("sac-aec", "cpu", 0, [f"env.sim.n_envs={args.envs}", *(FAST if path == "fast" else [])])
        tr = Trainer(cfg, cfg.stages[0], tempfile.mkdtemp(), 0, quiet=True)
        if path == "fast":
            from acemsl.checkpoint import load_encoder

            tr.net.encoder.load_state_dict(load_encoder(FAST[0].split("=", 1)[1], 64, cfg.net.hidden_units))
        obs, _ = tr.env.reset(seed=0)
        tr.learner.start(tr.env, obs)
        tr.learner.collect(tr.env)  # warm-up: the replay's first steps, no timing
        steps = updates = 0
        u0, t0 = tr.learner.updates, time.perf_counter()
        for _ in range(args.blocks):
            steps += tr.learner.collect(tr.env).steps
        dt = time.perf_counter() - t0
        updates = tr.learner.updates - u0
        rates[path, threads] = steps / dt
        print(f"{path:>10} {threads:>8} {f'{steps / dt:.0f} agent-steps/s':>20} {updates / dt:>17.1f}", flush=True)
        tr.close()
    t = args.collect_threads[0]
    if ("fast", t) in rates and ("end-to-end", t) in rates:
        print(f"fast / end-to-end at {t} thread(s): {rates['fast', t] / rates['end-to-end', t]:.2f}x")


if __name__ == "__main__":
    main()
