"""Ray scale-out: agent-steps/s of the Ray trainer against the single-machine trainer, and a model
of how it scales.

Four set-ups, each PPO-AEC stage 1 (cpu preset network, 64x64, E environments, one drone),
run for ``--updates`` PPO updates after one warm-up update, timing collection and updates:

- ``local x1``: the single-machine trainer, rendering in this process;
- ``local x2``: the single-machine trainer with ``render_workers = 2`` (2 rendering processes);
- ``ray x1`` / ``ray x2``: the Ray trainer with 1 / 2 rollout workers (a local instance, loopback).

Overhead = local / ray at the same number of rollout processes. The model: a round takes
``t_round(W) = t_collect(E/W) + t_comm`` (slowest worker's collection plus the measured
transfer and scheduling cost) and each update ``t_update`` per buffer of agent steps; on a
cluster with a core per worker, ``W`` workers of ``e`` environments give
``W e T / (t_collect(e) + t_comm + W e T t_update_per_step)`` agent-steps/s.

Usage: ``.venv/bin/python bench/ray_train.py [--envs 8] [--updates 2] [--buffer 4096]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import torch  # noqa: E402

from acemsl.train import Trainer, resolve_config  # noqa: E402


def run(cfg, updates: int, ray_opts=None) -> dict:
    tr = Trainer(cfg, cfg.stages[0], tempfile.mkdtemp(), 0, quiet=True, ray=ray_opts)
    if tr.ray is None:
        obs, _ = tr.env.reset(seed=0)
        tr.learner.start(tr.env, obs)
    n_threads = torch.get_num_threads()
    t_col = t_upd = 0.0
    steps = rounds = 0
    worker_collect = []
    for u in range(updates + 1):
        blocks, buffered = [], 0
        a = time.perf_counter()
        while buffered < cfg.ppo.buffer_size:
            if tr.ray is not None:
                new = tr.ray.collect(tr.net)
                worker_collect.append(max(tr.ray.collect_s))
            else:
                if cfg.collect_threads:
                    torch.set_num_threads(cfg.collect_threads)
                new = [tr.learner.collect(tr.env)]
                torch.set_num_threads(n_threads)
            blocks += new
            buffered += sum(b.steps for b in new)
            if u:
                rounds += 1
        c = time.perf_counter()
        tr.learner.update(blocks)
        d = time.perf_counter()
        if u:  # the first update is warm-up
            t_col += c - a
            t_upd += d - c
            steps += buffered
    tr.close()
    out = {"steps_per_s": steps / (t_col + t_upd), "collect_s": t_col, "update_s": t_upd, "steps": steps,
           "rounds": rounds}
    if worker_collect:
        w = worker_collect[-rounds:]
        out["worker_collect_round_s"] = statistics.median(w)
        out["round_s"] = t_col / rounds
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--envs", type=int, default=8)
    ap.add_argument("--updates", type=int, default=2)
    ap.add_argument("--buffer", type=int, default=4096)
    args = ap.parse_args()
    torch.set_num_threads(os.cpu_count() or 1)
    from acemsl.distributed import RayOptions, init_ray

    import ray

    init_ray(RayOptions(num_cpus=os.cpu_count()))
    print(f"# bench/ray_train.py: PPO-AEC stage 1, cpu preset net, 64x64, E = {args.envs}, buffer {args.buffer}, "
          f"{args.updates} timed updates, {os.cpu_count()} CPUs, ray {ray.__version__}")
    base = ["env.sim.image_size=64", f"env.sim.n_envs={args.envs}", f"ppo.buffer_size={args.buffer}",
            "ppo.max_steps=100000000"]
    res = {}
    for name, extra, opts in [
        ("local x1", [], None),
        ("ray x1", [], RayOptions(workers=1)),
        ("local x2", ["env.sim.render_workers=2"], None),
        ("ray x2", [], RayOptions(workers=2)),
    ]:
        cfg = resolve_config("ppo-aec", "cpu", 0, base + extra)
        res[name] = r = run(cfg, args.updates, opts)
        extra_cols = ""
        if "round_s" in r:
            extra_cols = f"  round {r['round_s']:.2f} s, slowest worker's collection {r['worker_collect_round_s']:.2f} s"
        print(f"{name:>9}: {r['steps_per_s']:7.1f} agent-steps/s  (collect {r['collect_s']:.1f} s, "
              f"update {r['update_s']:.1f} s, {r['steps']} steps){extra_cols}", flush=True)
    for w in ("1", "2"):
        print(f"overhead ray x{w} vs local x{w}: {res['local x' + w]['steps_per_s'] / res['ray x' + w]['steps_per_s'] - 1:+.1%}"
              " (goal < +15 %)")
    # scaling model from the 1-worker run: per-worker collection, transfer cost, learner time
    r1 = res["ray x1"]
    T = resolve_config("ppo-aec", "cpu").ppo.time_horizon
    e = args.envs
    t_c = r1["worker_collect_round_s"]
    t_comm = max(r1["round_s"] - t_c, 0.0)
    u = r1["update_s"] / r1["steps"]  # learner seconds per agent step (this CPU; a GPU learner is faster)
    print(f"model: per worker of {e} environments t_collect = {t_c:.2f} s per round of {e * T} steps, "
          f"t_comm = {t_comm:.2f} s, learner {u * 1e3:.3f} ms per agent step")
    print(f"{'workers':>8} {'projected agent-steps/s':>24} {'learner share':>14} {'collection-bound':>17}")
    for W in (1, 2, 4, 8, 16, 32):
        steps = W * e * T
        t = t_c + t_comm + steps * u
        print(f"{W:>8} {steps / t:24.0f} {steps * u / t:14.0%} {steps / (t_c + t_comm):17.0f}")
    print("(collection-bound: the ceiling when learner time vanishes, e.g. a GPU learner much faster than this CPU)")
    ray.shutdown()


if __name__ == "__main__":
    main()
