"""PPO's collection (rendering, physics, the camera's effects, the policy's inference) in agent-steps
per second, for variants of the environment and of the torch threads, beside the plain set-up
measured in the same run, and what each variant makes of the training speed.

The fast path (a frozen encoder, as the grid's and the rooms' arms train), E = 18 environments, one
drone (PPO-AEC stage 1) or two (ACEMSL stage 2), 64x64 unless ``--sizes`` says otherwise. Variants:

* ``plain``: the paper's room, ``collect_threads = 1`` (the default): the baseline;
* ``threads``: ``collect_threads = 0`` (torch's threads while collecting: one per core);
* ``camera``: ``env.sim.randomise.camera=training`` (the camera's effects at their training ranges);
* ``appearance``: ``env.sim.randomise.appearance=training``;
* ``rooms``: a furniture layout per episode from the layout seeds 1-32 (``env.sim.layout_pool``);
* ``all``: the three together (``configs/experiments/rooms.yaml``'s environment).

Interleaved rounds of ``--steps`` decision steps (one warm-up round), medians and the range. The
fast path's update trains on stored features, so it costs the same in every variant: one update of
``ppo.buffer_size`` agent steps is timed on the plain set-up, and each variant's training speed is
``1 / (1 / collection + update seconds per agent step)``.

Usage: ``.venv/bin/python bench/collect.py [--sizes 64] [--drones 1 2] [--variants ...] [--rounds 4]``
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

VARIANTS = {
    "plain": [],
    "threads": ["collect_threads=0"],
    "camera": ["env.sim.randomise.camera=training"],
    "appearance": ["env.sim.randomise.appearance=training"],
    "rooms": ["env.sim.layout_pool=[1, 32]"],
    "all": ["env.sim.randomise.camera=training", "env.sim.randomise.appearance=training", "env.sim.layout_pool=[1, 32]"],
}


def _trainer(drones: int, size: int, envs: int, extra: list[str]) -> Trainer:
    method, stage = ("ppo-aec", 0) if drones == 1 else ("acemsl", 1)
    cfg = resolve_config(method, "cpu", 0, [f"env.sim.n_envs={envs}", f"env.sim.image_size={size}",
                                            "net.encoder.freeze=true", "ppo.max_steps=100000000", *extra])
    tr = Trainer(cfg, cfg.stages[stage], tempfile.mkdtemp(), 0, quiet=True)
    obs, _ = tr.env.reset(seed=0)
    tr.learner.start(tr.env, obs)
    return tr


def _collect(tr: Trainer, steps: int):
    """One block of ``steps`` decision steps with the trainer's collection threads; -> (block, seconds)."""
    threads = torch.get_num_threads()
    if tr.cfg.collect_threads:
        torch.set_num_threads(tr.cfg.collect_threads)
    t = time.perf_counter()
    block = tr.learner.collect(tr.env, steps)
    dt = time.perf_counter() - t
    torch.set_num_threads(threads)
    return block, dt


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", nargs="+", type=int, default=[64])
    ap.add_argument("--drones", nargs="+", type=int, default=[1, 2], choices=[1, 2])
    ap.add_argument("--envs", type=int, default=18)
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--steps", type=int, default=48, help="decision steps per round")
    args = ap.parse_args()
    variants = ["plain", *[v for v in args.variants if v != "plain"]]
    cores = os.cpu_count() or 1
    torch.set_num_threads(cores)
    print(f"# bench/collect.py: fast path, E = {args.envs}, {cores} CPUs, torch {torch.__version__}; medians of "
          f"{args.rounds} interleaved rounds of {args.steps} decision steps (one warm-up round)")
    print(f"{'size':>5} {'drones':>6} {'variant':>11} {'collection agent-steps/s':>32} {'vs plain':>9} "
          f"{'training agent-steps/s':>23} {'vs plain':>9}")
    for size in args.sizes:
        for drones in args.drones:
            trainers = {v: _trainer(drones, size, args.envs, VARIANTS[v]) for v in variants}
            rates: dict[str, list[float]] = {v: [] for v in variants}
            for r in range(args.rounds + 1):
                for v, tr in trainers.items():
                    block, dt = _collect(tr, args.steps)
                    if r:  # the first round warms up
                        rates[v].append(block.steps / dt)
            # one update on the plain set-up's blocks (the same cost in every variant: stored features)
            plain = trainers["plain"]
            blocks, buffered = [], 0
            while buffered < plain.cfg.ppo.buffer_size:
                block, _ = _collect(plain, plain.learner.cfg.time_horizon)
                blocks.append(block)
                buffered += block.steps
            t = time.perf_counter()
            plain.learner.update(blocks)
            per_step = (time.perf_counter() - t) / buffered
            for tr in trainers.values():
                tr.close()
            med = {v: float(np.median(x)) for v, x in rates.items()}
            train = {v: 1.0 / (1.0 / med[v] + per_step) for v in variants}
            for v in variants:
                col = f"{med[v]:.0f} ({min(rates[v]):.0f}-{max(rates[v]):.0f})"
                print(f"{size:>5} {drones:>6} {v:>11} {col:>32} {med[v] / med['plain']:>8.2f}x "
                      f"{train[v]:>23.0f} {train[v] / train['plain']:>8.2f}x", flush=True)
            print(f"# {size}x{size}, {drones} drone(s): one update {per_step * buffered:.1f} s for {buffered} agent steps")


if __name__ == "__main__":
    main()
