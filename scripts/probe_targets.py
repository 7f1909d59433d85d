"""Does a policy fly to what it sees, or to where targets usually are? SR with the target moved.

Usage: .venv/bin/python scripts/probe_targets.py MODEL [--drones 1] [--episodes 16] [--seed 3]

Every probe puts the target (still in plain view of the start area, never hidden) at the centre
of the sphere set B shifted by an offset, within 0.25 m, and flies ``--episodes`` episodes with
stochastic actions (the episodes of all probes start from the same seeded drone poses). A policy
that learned to approach the AprilTag box wherever it is keeps its SR across the probes; one that
learned a route to B loses it as soon as the box leaves B.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from acemsl.env.cts import CTSVecEnv  # noqa: E402
from acemsl.evaluate import _env_config, load_eval_policy  # noqa: E402

PROBES = {  # name: offset of the target from B's centre (m; the drones start facing +x)
    "in B (as trained)": (0.0, 0.0, 0.0),
    "0.8 m farther": (0.8, 0.0, 0.0),
    "0.8 m nearer": (-0.8, 0.0, 0.0),
    "1 m to the left": (0.0, 1.0, 0.0),
    "1 m to the right": (0.0, -1.0, 0.0),
    "0.8 m lower": (0.0, 0.0, -0.8),
    "0.8 m higher": (0.0, 0.0, 0.8),
    "1.5 m left, 0.8 m nearer": (-0.8, 1.5, 0.0),
    "1.5 m right, 0.8 m nearer": (-0.8, -1.5, 0.0),
}


def probe(policy, drones: int, offset, episodes: int, seed: int, t_max: int = 1000) -> dict:
    env = CTSVecEnv(_env_config(policy, drones, "5x5x3", 0.0, episodes, t_max), seed=seed)
    env.reset(seed=seed)
    w = env.world
    rng = np.random.default_rng(seed)
    centre = np.asarray(w.layout.sphere_center) + offset
    pos = []
    for e in range(episodes):
        for _ in range(1000):
            p = centre + rng.uniform(-0.25, 0.25, 3)
            if not w.target_overlaps(p, float(w.target_yaw[e]), float(w.target_edge[e])):
                break
        else:
            raise RuntimeError(f"no free target position near {centre}")
        pos.append(p)
    obs = env.place_target(np.arange(episodes), np.array(pos))
    B = episodes * drones
    memory = policy.initial_memory(B)
    done = np.zeros(episodes, bool)
    results = []
    while not done.all():
        vec = obs["vector"].reshape(B, -1) if "vector" in obs else None
        act, memory = policy(obs["image"].reshape(B, *obs["image"].shape[2:]), vec, memory)
        obs, _, _, _, info = env.step(act.reshape(episodes, drones, 4))
        for ep in info.get("episodes", []):
            if not done[ep["env"]]:
                results.append(ep)
        done |= info["episode_done"]
    env.close()
    won = [r["ttr_steps"] for r in results if r["success"]]
    return {"centre": centre.round(2).tolist(), "sr": 100.0 * len(won) / len(results),
            "ttr": float(np.mean(won)) if won else None, "episodes": len(results),
            "crashed": sum(r["end"] == "all_crashed" for r in results)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("model")
    ap.add_argument("--drones", type=int, default=1)
    ap.add_argument("--episodes", type=int, default=16)
    ap.add_argument("--seed", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(1)
    policy = load_eval_policy(args.model, seed=0)
    print(f"# {args.model}: {args.drones} drone(s), {args.episodes} episodes per probe, stochastic actions")
    print(f"| target | centre (m) | SR % | TTR steps | all crashed |\n|---|---|---|---|---|")
    for name, off in PROBES.items():
        r = probe(policy, args.drones, np.array(off), args.episodes, args.seed)
        ttr = "-" if r["ttr"] is None else f"{r['ttr']:.0f}"
        print(f"| {name} | {r['centre']} | {r['sr']:.0f} | {ttr} | {r['crashed']} |", flush=True)


if __name__ == "__main__":
    main()
