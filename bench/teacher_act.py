"""Milliseconds per decision step of the search teacher's ``act()`` beside the environment's own
``step()`` (the baseline, measured in the same run), with the teacher flying every environment, as
in cloning and in PPO with the teacher's loss (``ppo.teacher.weight``). One thread.

The first steps of a layout's goals compute their next-voxel pointers (once per goal and process):
the first ``--warmup`` steps are timed apart from the rest.

Usage: ``.venv/bin/python bench/teacher_act.py [--pool 1 8] [--envs 18] [--drones 2] [--steps 300]``
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")
for _v in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

import acemsl  # noqa: E402
from acemsl.teacher import SearchTeacher  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--pool", type=int, nargs=2, default=[1, 8], metavar=("FIRST", "LAST"), help="layout seeds")
    ap.add_argument("--envs", type=int, default=18)
    ap.add_argument("--drones", type=int, default=2)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--warmup", type=int, default=100)
    ap.add_argument("--image-size", type=int, default=64)
    args = ap.parse_args()
    env = acemsl.make_env({"sim": {"n_envs": args.envs, "n_drones": args.drones, "image_size": args.image_size,
                                   "layout_pool": list(args.pool)}}, seed=0)
    env.reset(seed=0)
    t0 = time.perf_counter()
    teacher = SearchTeacher(env, speed=1.0, lookahead=12, teammate_clearance=0.6)
    print(f"# layouts {args.pool[0]}-{args.pool[1]}, {args.envs} envs x {args.drones} drones, "
          f"{args.image_size}px; maps ready in {time.perf_counter() - t0:.1f} s")
    rng = np.random.default_rng(0)
    t_act, t_env = [], []
    for _ in range(args.warmup + args.steps):
        t0 = time.perf_counter()
        a = teacher.act()
        t1 = time.perf_counter()
        a = np.clip(a + 0.15 * rng.standard_normal(a.shape), -1, 1).astype(np.float32)
        _, _, te, tr, info = env.step(a)
        t2 = time.perf_counter()
        teacher.observe_step(te, tr, info)
        t_act.append(t1 - t0)
        t_env.append(t2 - t1)
    for name, sl in (("first", slice(0, args.warmup)), ("then", slice(args.warmup, None))):
        act, stp = 1e3 * np.mean(t_act[sl]), 1e3 * np.mean(t_env[sl])
        print(f"{name:>5} {len(t_act[sl]):4d} steps: teacher.act {act:7.2f} ms, env.step {stp:7.2f} ms "
              f"(act / step {act / stp:.2f})")
    env.close()


if __name__ == "__main__":
    main()
