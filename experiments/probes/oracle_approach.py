"""How far does a straight line get to the hidden targets? A privileged scripted baseline.

Usage: .venv/bin/python experiments/probes/oracle_approach.py [--start-near] [--random] [--drones 2]
       [--episodes 96] [--speed 0.5] [--t-max 400] [--seed 7]

Every drone knows the target's true position (which no policy observes) and flies straight at its
centre at SPEED m/s, turning to face it, with no obstacle avoidance, in episodes whose target is
always hidden (TDL 1.0). From the start area by default; ``--start-near`` starts the drones
0.8-2 m from the target as ``env.sim.start_near.share = 1`` does. Prints how the episodes end, what the
drones crashed into, and the ends per hiding spot: where a straight line succeeds, only the
approach has to be learned; where it crashes, the way around the furniture has to be learned too.
``--random`` flies uniform random actions instead (no privilege): what chance alone reaches.
"""

from __future__ import annotations

import argparse
import os
from collections import Counter, defaultdict

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

import acemsl  # noqa: E402


def straight_at_target(world, speed: float) -> np.ndarray:
    """[E, N, 4] normalised actions: the yaw-frame velocity of ``speed`` m/s toward the target's
    centre and a yaw rate that turns the drone to face it."""
    d = np.asarray(world.target_pos)[:, None] - np.asarray(world.drone_pos)  # world frame [E, N, 3]
    yaw = np.asarray(world.drone_yaw)
    c, s = np.cos(yaw), np.sin(yaw)
    v = np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1], d[..., 2]], -1)
    v *= speed / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-6)
    turn = np.clip(np.arctan2(v[..., 1], v[..., 0]), -1.0, 1.0)
    dyn = world.dynamics.params
    return np.concatenate([v / dyn.v_max, turn[..., None]], -1).astype(np.float32)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--start-near", action="store_true", help="the drones start 0.8-2 m from the target")
    ap.add_argument("--random", action="store_true", help="uniform random actions instead of the straight line")
    ap.add_argument("--drones", type=int, default=2)
    ap.add_argument("--episodes", type=int, default=96)
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--speed", type=float, default=0.5)
    ap.add_argument("--t-max", type=int, default=400)
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args()
    E = max(1, min(args.envs, args.episodes))
    env = acemsl.make_env({"sim": {"n_envs": E, "n_drones": args.drones, "image_size": 16,
                                   "start_near": {"share": 1.0} if args.start_near else None},
                           "t_max": args.t_max, "epsilon": 1.0}, seed=args.seed)
    env.reset(seed=args.seed)
    rng = np.random.default_rng(args.seed)
    episodes: list[dict] = []
    while len(episodes) < args.episodes:
        if args.random:
            act = rng.uniform(-1.0, 1.0, (E, args.drones, 4)).astype(np.float32)
        else:
            act = straight_at_target(env.world, args.speed)
        *_, info = env.step(act)
        episodes.extend(info["episodes"])
    episodes = episodes[: args.episodes]
    env.close()
    where = "0.8-2 m from the target" if args.start_near else "the start area"
    how = "uniform random actions" if args.random else f"straight line at {args.speed} m/s"
    print(f"# {how} to hidden targets from {where}: {len(episodes)} episodes, "
          f"{args.drones} drone(s), {args.t_max}-step limit")
    ends = Counter(ep["end"] for ep in episodes)
    print("episode ends: " + ", ".join(f"{k} {ends.get(k, 0)}" for k in ("success", "all_crashed", "timeout"))
          + f" (SR {100 * ends.get('success', 0) / len(episodes):.0f} %); drones crashed into: "
          + (", ".join(f"{k} {v}" for k, v in Counter(c for ep in episodes for c in ep["crash_with"]).most_common())
             or "nothing"))
    per_spot = defaultdict(list)
    for ep in episodes:
        per_spot[ep["spot"]].append(ep["success"])
    print(f"{'spot':>4} {'episodes':>8} {'reached':>7}")
    for spot in sorted(per_spot):
        print(f"{spot:>4} {len(per_spot[spot]):>8} {sum(per_spot[spot]):>7}")


if __name__ == "__main__":
    main()
