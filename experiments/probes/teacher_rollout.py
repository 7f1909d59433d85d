"""How well does the scripted search teacher (acemsl.teacher.SearchTeacher) find the targets?

Usage: .venv/bin/python experiments/probes/teacher_rollout.py [--tdl 1.0] [--drones 2] [--episodes 128]
       [--envs 16] [--t-max 1000] [--seed 3] [--voxel 0.05] [--margin 0.02] [--noise 0.0]
       [--speed 0.6] [--lookahead 6] [--teammate-clearance 0.0]

Flies the privileged teacher (it knows the room's map and the hiding spots, and sees the target
only when it is in a camera's view) in the default room and prints how the episodes end, what
the drones crashed into, and per spot (0 = in plain view, in B) the episodes, successes and mean
TTR. An upper reference for what a policy that searches the spots could reach in the episode
length, and the data source of behaviour cloning.
"""

from __future__ import annotations

import argparse
import os
import time
from collections import Counter, defaultdict

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

import acemsl  # noqa: E402
from acemsl.teacher import SearchTeacher  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--tdl", type=float, default=1.0)
    ap.add_argument("--drones", type=int, default=2)
    ap.add_argument("--episodes", type=int, default=128)
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--t-max", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--voxel", type=float, default=0.05)
    ap.add_argument("--margin", type=float, default=0.02)
    ap.add_argument("--noise", type=float, default=0.0, help="Gaussian noise (env units) on the executed actions")
    ap.add_argument("--speed", type=float, default=0.6, help="the teacher's top speed, m/s")
    ap.add_argument("--lookahead", type=int, default=6, help="voxels ahead on the path the teacher steers at")
    ap.add_argument("--teammate-clearance", type=float, default=0.0,
                    help="m: steer away from a teammate nearer than this (0: off)")
    args = ap.parse_args()
    E = max(1, min(args.envs, args.episodes))
    env = acemsl.make_env({"sim": {"n_envs": E, "n_drones": args.drones, "image_size": 16},
                           "t_max": args.t_max, "epsilon": args.tdl}, seed=args.seed)
    env.reset(seed=args.seed)
    t0 = time.time()
    teacher = SearchTeacher(env, voxel=args.voxel, margin=args.margin, speed=args.speed, lookahead=args.lookahead,
                            teammate_clearance=args.teammate_clearance)
    print(f"# teacher: {args.voxel} m grid, margin {args.margin} m, {args.speed} m/s, lookahead {args.lookahead}, "
          f"teammate clearance {args.teammate_clearance} m, built in {time.time() - t0:.1f} s; "
          f"spots without a reach point: {teacher.skipped or 'none'}")
    episodes: list[dict] = []
    rng = np.random.default_rng(args.seed)
    while len(episodes) < args.episodes:
        act = teacher.act()
        if args.noise:
            act = np.clip(act + args.noise * rng.standard_normal(act.shape), -1.0, 1.0).astype(np.float32)
        obs, r, te, tr, info = env.step(act)
        teacher.observe_step(te, tr, info)
        episodes += info["episodes"]
    episodes = episodes[: args.episodes]
    env.close()
    ends = Counter(e["end"] for e in episodes)
    n = len(episodes)
    print(f"# TDL {args.tdl}, {args.drones} drone(s), {n} episodes, {args.t_max}-step limit: "
          + ", ".join(f"{k} {ends.get(k, 0)}" for k in ("success", "all_crashed", "timeout"))
          + f" (SR {100 * ends.get('success', 0) / n:.1f} %); crashes: "
          + (", ".join(f"{k} {v}" for k, v in Counter(c for e in episodes for c in e["crash_with"]).most_common()) or "none"))
    per = defaultdict(list)
    for e in episodes:
        per[e["spot"]].append(e)
    print(f"{'spot':>4} {'episodes':>8} {'reached':>7} {'TTR steps':>12}")
    for k, eps in [*((k, per[k]) for k in sorted(per)), ("all", episodes)]:
        ok = [e["ttr_steps"] for e in eps if e["success"]]
        ttr = f"{np.mean(ok):.0f} +- {np.std(ok):.0f}" if ok else "-"
        print(f"{k:>4} {len(eps):>8} {len(ok):>7} {ttr:>12}")


if __name__ == "__main__":
    main()
