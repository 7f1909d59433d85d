"""PPO agent-steps per second (collection + update) for the cpu preset (64x64) and at 224x224,
for both training paths side by side in one run:

* ``end-to-end``: the CNN trains (the ``paper`` and ``cpu`` presets' path, and the one a GPU runs);
* ``fast``: a frozen image encoder (``net.encoder.freeze=true``, as with the shipped pretrained
  encoder): each frame is encoded once at collection and PPO's epochs train on the stored features.

E = 18 environments, one drone (stage 1 of PPO-AEC). Runs ``--updates`` PPO updates of
``buffer_size`` agent steps after one warm-up update and reports where the time goes; the last
line gives the fast path's speed-up over the end-to-end path at each size.

Usage: ``.venv/bin/python bench/train.py [--sizes 64 224] [--paths end-to-end fast] [--updates 2]``
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import torch  # noqa: E402

from acemsl.train import Trainer, resolve_config  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", nargs="+", type=int, default=[64, 224])
    ap.add_argument("--updates", type=int, default=2)
    ap.add_argument("--envs", type=int, default=18)
    ap.add_argument("--separate-critic", action="store_true", help="ML-Agents' separate critic instead of the cpu preset's shared encoder")
    ap.add_argument("--buffer", type=int, default=10240)
    ap.add_argument("--collect-threads", type=int, default=1, help="torch threads while collecting (0: as updates)")
    ap.add_argument("--render-workers", type=int, default=1, help="renderer processes (env.sim.render_workers)")
    ap.add_argument("--paths", nargs="+", default=["end-to-end", "fast"], choices=["end-to-end", "fast"])
    args = ap.parse_args()
    torch.set_num_threads(os.cpu_count() or 1)
    print(f"# bench/train.py: PPO-AEC stage 1, E = {args.envs}, buffer {args.buffer}, {os.cpu_count()} CPUs, "
          f"torch {torch.__version__}, critic {'separate' if args.separate_critic else 'shared encoder'}")
    print(f"{'path':>10} {'size':>7} {'agent-steps/s':>20} {'collect s':>10} {'update s':>9} {'collect share':>14}")
    rates: dict[tuple[str, int], float] = {}
    for size, path in [(s, p) for s in args.sizes for p in args.paths]:
        cfg = resolve_config("ppo-aec", "cpu", 0, [f"env.sim.image_size={size}", f"env.sim.n_envs={args.envs}",
                                                  f"net.shared_encoder={not args.separate_critic}",
                                                  f"net.encoder.freeze={path == 'fast'}",
                                                  f"env.sim.render_workers={args.render_workers}",
                                                  f"ppo.buffer_size={args.buffer}", "ppo.max_steps=100000000"])
        import tempfile

        tr = Trainer(cfg, cfg.stages[0], tempfile.mkdtemp(), 0, quiet=True)
        obs, _ = tr.env.reset(seed=0)
        tr.learner.start(tr.env, obs)
        t_col = t_upd = 0.0
        steps0 = 0
        for u in range(args.updates + 1):
            blocks, buffered = [], 0
            a = time.perf_counter()
            n_threads = torch.get_num_threads()
            if args.collect_threads:
                torch.set_num_threads(args.collect_threads)
            while buffered < cfg.ppo.buffer_size:
                b = tr.learner.collect(tr.env)
                blocks.append(b)
                buffered += b.steps
            torch.set_num_threads(n_threads)
            c = time.perf_counter()
            tr.learner.update(blocks)
            d = time.perf_counter()
            if u == 0:
                steps0 = tr.learner.steps
                continue
            t_col += c - a
            t_upd += d - c
        steps = tr.learner.steps - steps0
        total = t_col + t_upd
        rates[(path, size)] = steps / total
        print(f"{path:>10} {f'{size}x{size}':>7} {f'{steps / total:.0f} agent-steps/s':>20} {t_col:>10.1f} {t_upd:>9.1f}"
              f" {t_col / total:>13.0%}", flush=True)
        tr.env.close()
    for size in args.sizes:
        if ("fast", size) in rates and ("end-to-end", size) in rates:
            print(f"# {size}x{size}: fast / end-to-end = {rates[('fast', size)] / rates[('end-to-end', size)]:.2f}x")


if __name__ == "__main__":
    main()
