"""Why are hidden targets not found: never seen, or seen and not reached?

Usage: .venv/bin/python experiments/probes/probe_hidden.py MODEL [--drones 2] [--episodes 32] [--seed 5]
       [--min-pixels 6] [--snapshots DIR] [--near] [--start-near] [--deterministic]

Flies MODEL (checkpoint or ONNX, stochastic actions) in episodes whose target is always hidden
(TDL 1.0: a spot of the set C), and renders the segmentation of every drone's camera at every
decision step besides the RGB the policy sees. Per episode it records whether the target came
into any drone's view (at least MIN_PIXELS pixels), when first, for how many steps, and how close
any drone came to it. Prints the share of hidden-target episodes where the target was seen at
all, and of those, the share reached. Costs about twice an evaluation of the same episodes.
``--snapshots DIR`` writes, for every episode where the target was seen, the camera frame (4x
enlarged) in which it covered the most pixels. ``--near`` puts every target beside a hiding spot
instead, in the open (``SimConfig.near_spot.share = 1``; spots are printed as -k): can the policy reach
the places where the targets hide when it can see the target? ``--start-near`` keeps the targets
hidden and starts the drones near them instead (``SimConfig.start_near.share = 1``, 0.8-2 m away,
facing them): can the policy do the last metres of the approach?
"""

from __future__ import annotations

import argparse
import os
from collections import Counter

os.environ.setdefault("MUJOCO_GL", "egl")

from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from acemsl.evaluate import evaluate_cell, load_eval_policy  # noqa: E402


def save_frame(rgb: np.ndarray, path: Path) -> None:
    import cv2

    path.parent.mkdir(parents=True, exist_ok=True)
    big = cv2.resize(rgb, (rgb.shape[1] * 4, rgb.shape[0] * 4), interpolation=cv2.INTER_NEAREST)
    cv2.imwrite(str(path), big[..., ::-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("model")
    ap.add_argument("--drones", type=int, default=2)
    ap.add_argument("--episodes", type=int, default=32)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--min-pixels", type=int, default=6)
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--snapshots", default=None, metavar="DIR")
    ap.add_argument("--near", action="store_true", help="targets beside the hiding spots, in the open")
    ap.add_argument("--start-near", action="store_true", help="hidden targets, the drones starting 0.8-2 m from them")
    ap.add_argument("--deterministic", action="store_true", help="mean actions (a checkpoint or a mean export)")
    args = ap.parse_args()
    policy = load_eval_policy(args.model, deterministic=args.deterministic, seed=args.seed)
    E = max(1, min(args.envs, args.episodes))
    first_seen = np.full(E, -1)
    seen_steps = np.zeros(E, dtype=np.int64)
    nearest = np.full(E, np.inf)
    most = np.zeros(E, dtype=np.int64)
    best_frame: dict[int, np.ndarray] = {}
    per_episode: list[dict] = []

    def on_step(env, info):
        w = env.world
        views = w.render(segmentation=True)  # rgb [E, N, H, W, 3], segmentation [E, N, H, W]
        per_drone = (views["segmentation"] == w.index.target_geom).sum((2, 3))
        px = per_drone.max(1)
        if args.snapshots:
            for e in np.flatnonzero(px > most):
                best_frame[int(e)] = views["rgb"][e, int(per_drone[e].argmax())].copy()
        seen = px >= args.min_pixels
        new = seen & (first_seen < 0)
        first_seen[new] = env.steps[new]
        seen_steps[seen] += 1
        np.maximum(most, px, out=most)
        d = np.where(np.asarray(w.active), env._distances(), np.inf)
        np.minimum(nearest, d.min(1), out=nearest)
        for ep in info.get("episodes", []):
            e = ep["env"]
            if args.snapshots and e in best_frame and most[e] >= args.min_pixels:
                save_frame(best_frame.pop(e), Path(args.snapshots) / f"episode{len(per_episode):03d}_spot{int(w.target_spot[e])}.png")
            best_frame.pop(e, None)
            per_episode.append({"success": ep["success"], "hidden": ep["hidden"], "first_seen": int(first_seen[e]),
                                "seen_steps": int(seen_steps[e]), "nearest": float(nearest[e]),
                                "coverage": ep.get("coverage"), "spot": int(w.target_spot[e]), "pixels": int(most[e]),
                                "end": ep["end"], "crash_with": ep["crash_with"], "start_near": ep["start_near"]})
            first_seen[e], seen_steps[e], nearest[e], most[e] = -1, 0, np.inf, 0

    if args.near and args.start_near:
        ap.error("--near and --start-near are two different probes: choose one")
    tdl, sim, kind = ((0.0, {"near_spot": {"share": 1.0}}, "beside-a-hiding-spot") if args.near else
                      (1.0, {"start_near": {"share": 1.0}}, "hidden-target, start-near") if args.start_near else
                      (1.0, None, "hidden-target"))
    res = evaluate_cell(policy, tdl, drones=args.drones, episodes=args.episodes, seed=args.seed, n_envs=E,
                        on_step=on_step, sim=sim)
    eps = [r for r in per_episode if (r["spot"] < 0 if args.near else r["hidden"])][: args.episodes]
    seen = [r for r in eps if r["first_seen"] >= 0]
    reached = [r for r in seen if r["success"]]
    print(f"# {args.model}: {len(eps)} {kind} episodes, {args.drones} drone(s), {res.mode} actions, SR {res.sr:.1f} %, "
          f"seen = at least {args.min_pixels} target pixels in a camera")
    if args.start_near:
        print(f"drones started near the target in {sum(r['start_near'] for r in eps)} of {len(eps)} episodes "
              "(elsewhere no free placement was found: the start area)")
    print(f"target seen in {len(seen)} of {len(eps)} episodes ({100 * len(seen) / max(1, len(eps)):.0f} %); "
          f"reached in {len(reached)} of those; reached unseen: {sum(r['success'] for r in eps) - len(reached)}")
    if seen:
        fs = np.array([r["first_seen"] for r in seen])
        st = np.array([r["seen_steps"] for r in seen])
        print(f"first seen at step {np.median(fs):.0f} (median; {fs.min()}-{fs.max()}), in view for "
              f"{np.median(st):.0f} steps (median) of the episode")
    near = np.array([r["nearest"] for r in eps])
    print(f"nearest approach of any drone: median {np.median(near):.2f} m, under 1 m in "
          f"{int((near < 1.0).sum())} of {len(eps)} episodes; cubes visited: "
          f"{np.mean([r['coverage'] for r in eps]):.0f} (mean)")
    ends = {k: sum(r["end"] == k for r in eps) for k in ("timeout", "all_crashed", "success")}
    hits = Counter(c for r in eps for c in r["crash_with"])
    print("episode ends: " + ", ".join(f"{k} {v}" for k, v in ends.items()) + "; drones crashed into: "
          + (", ".join(f"{k} {v}" for k, v in hits.most_common()) or "nothing"))
    print(f"{'spot':>4} {'episodes':>8} {'seen':>5} {'most pixels (median)':>21} {'reached':>7} {'nearest (median, m)':>20}")
    for spot in sorted({r["spot"] for r in eps}):
        rs = [r for r in eps if r["spot"] == spot]
        print(f"{spot:>4} {len(rs):>8} {sum(r['first_seen'] >= 0 for r in rs):>5} "
              f"{np.median([r['pixels'] for r in rs]):>21.0f} {sum(r['success'] for r in rs):>7} "
              f"{np.median([r['nearest'] for r in rs]):>20.2f}")


if __name__ == "__main__":
    main()
