"""PPO's collection alone (rendering, physics, the policy's inference; no update), in agent-steps per
second, with one torch thread (``TrainConfig.collect_threads = 1``, the default) against one per core
(``collect_threads = 0``).

The fast path (a frozen encoder, as the grid's arms train), E = 18 environments, one drone (PPO-AEC
stage 1) and two (ACEMSL stage 2); interleaved rounds of ``--steps`` decision steps, medians and
the range. Usage: ``.venv/bin/python bench/collect.py [--sizes 64 224] [--drones 1 2] [--rounds 4]``
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from acemsl.train import Trainer, resolve_config  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", nargs="+", type=int, default=[64, 224])
    ap.add_argument("--drones", nargs="+", type=int, default=[1, 2], choices=[1, 2])
    ap.add_argument("--envs", type=int, default=18)
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--steps", type=int, default=48, help="decision steps per round")
    args = ap.parse_args()
    cores = os.cpu_count() or 1
    print(f"# bench/collect.py: E = {args.envs}, {cores} CPUs, torch {torch.__version__}; medians of "
          f"{args.rounds} interleaved rounds of {args.steps} decision steps (one warm-up round)")
    print(f"{'size':>5} {'drones':>6} {'1 thread':>28} {f'{cores} threads':>28} {'gain':>6}")
    for size in args.sizes:
        for drones in args.drones:
            method, stage = ("ppo-aec", 0) if drones == 1 else ("acemsl", 1)
            cfg = resolve_config(method, "cpu", 0, [f"env.sim.n_envs={args.envs}", f"env.sim.image_size={size}",
                                                    "net.encoder.freeze=true", "ppo.max_steps=100000000"])
            tr = Trainer(cfg, cfg.stages[stage], tempfile.mkdtemp(), 0, quiet=True)
            obs, _ = tr.env.reset(seed=0)
            tr.learner.start(tr.env, obs)
            rates: dict[int, list[float]] = {1: [], cores: []}
            for r in range(args.rounds + 1):
                for threads in rates:
                    torch.set_num_threads(threads)
                    t = time.perf_counter()
                    block = tr.learner.collect(tr.env, args.steps)
                    if r:  # the first round warms up
                        rates[threads].append(block.steps / (time.perf_counter() - t))
            tr.close()
            med = {k: float(np.median(v)) for k, v in rates.items()}
            cells = [f"{med[k]:.0f} agent-steps/s ({min(v):.0f}-{max(v):.0f})" for k, v in rates.items()]
            print(f"{size:>5} {drones:>6} {cells[0]:>28} {cells[1]:>28} {med[cores] / med[1]:>5.2f}x", flush=True)
    torch.set_num_threads(cores)


if __name__ == "__main__":
    main()
