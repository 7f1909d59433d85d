"""Does a policy fly to what it sees, or to where targets usually are? SR with the target moved.

Usage: .venv/bin/python experiments/probes/probe_targets.py MODEL [--drones 1] [--episodes 16] [--seed 3]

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

from acemsl.evaluate import evaluate_cell, load_eval_policy  # noqa: E402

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


def probe(policy, drones: int, offset, episodes: int, seed: int, t_max: int = 1000):
    """``evaluate_cell`` at eps = 0 with every target moved to within 0.25 m of B's centre + offset."""
    rng = np.random.default_rng(seed)

    def start(env, ids):
        w = env.world
        centre = np.asarray(w.layout.sphere_center) + offset
        pos = []
        for e in ids:
            for _ in range(1000):
                p = centre + rng.uniform(-0.25, 0.25, 3)
                if not w.target_overlaps(p, float(w.target_yaw[e]), float(w.target_edge[e])):
                    break
            else:
                raise RuntimeError(f"no free target position near {centre}")
            pos.append(p)
        return env.place_target(ids, np.array(pos))

    return evaluate_cell(policy, 0.0, drones=drones, episodes=episodes, seed=seed, n_envs=episodes, t_max=t_max,
                         start=start)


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
    print("| target | offset from B's centre (m) | SR % | TTR steps | crashes per episode |\n|---|---|---|---|---|")
    for name, off in PROBES.items():
        c = probe(policy, args.drones, np.array(off), args.episodes, args.seed)
        ttr = "-" if c.ttr_steps_mean is None else f"{c.ttr_steps_mean:.0f}"
        print(f"| {name} | {list(off)} | {c.sr:.0f} | {ttr} | {c.crashes_per_episode:.2f} |", flush=True)


if __name__ == "__main__":
    main()
