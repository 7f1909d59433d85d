"""From where can a drone see each hidden target? A map of the hiding places' visibility.

Usage: .venv/bin/python experiments/probes/hidden_visibility.py [--room 5x5x3] [--size 64] [--min-pixels 6]
       [--step 0.5] [--heights 0.4 1.0 1.6 2.2] [--yaws 8]

For every hidden spot of the room's set C (target of the mean edge, 0.25 m, yaw 0) it renders a
drone's camera at every pose of a grid over the free space (positions every STEP m at the given
heights, YAWS headings; poses within reach of furniture or walls are left out) and counts the
target's pixels in the segmentation image. Prints, per spot, the share of free poses that see the
target with at least MIN_PIXELS pixels, from which heights, and the distance of the nearest and
farthest such pose. Compare with the 0.5 m reach distance: a hidden target that is seldom
visible has to be searched for, not seen.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from acemsl.config import SimConfig  # noqa: E402
from acemsl.sim import World  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--room", default="5x5x3")
    ap.add_argument("--size", type=int, default=64)
    ap.add_argument("--min-pixels", type=int, default=6)
    ap.add_argument("--step", type=float, default=0.5)
    ap.add_argument("--heights", nargs="+", type=float, default=[0.4, 1.0, 1.6, 2.2])
    ap.add_argument("--yaws", type=int, default=8)
    args = ap.parse_args()
    E = 16
    w = World(SimConfig(n_envs=E, n_drones=1, image_size=args.size, room=args.room), seed=0)
    w.reset()
    sx, sy, _ = w.layout.size
    xs = np.arange(-sx / 2 + args.step / 2, sx / 2, args.step)
    ys = np.arange(-sy / 2 + args.step / 2, sy / 2, args.step)
    yaws = np.arange(args.yaws) * 2 * np.pi / args.yaws
    grid = np.stack(np.meshgrid(xs, ys, args.heights, yaws, indexing="ij"), -1).reshape(-1, 4)
    free = ~w.near_static(grid[:, :3])  # leave out poses within a step's reach of a wall or furniture
    poses = grid[free]
    tg = w.index.target_geom
    print(f"# {args.room}: {len(poses)} free poses ({len(xs)}x{len(ys)} positions x {len(args.heights)} heights x "
          f"{args.yaws} yaws), {args.size}x{args.size}, visible = at least {args.min_pixels} target pixels")
    print(f"{'spot':>4} {'where':<38} {'visible from':>12} {'by height (m): share':<34} {'nearest':>8} {'farthest':>9}")
    for spot in w.layout.hidden:
        x, y, z = spot.position
        centre = np.array([x, y, z + 0.125 + 0.005])
        seen = np.zeros(len(poses), bool)
        for i in range(0, len(poses), E):
            chunk = poses[i:i + E]
            k = len(chunk)
            for e in range(E):
                w.set_target(e, centre, 0.0, 0.25, spot.number)
            pos = np.zeros((E, 1, 3))
            yaw = np.zeros((E, 1))
            pos[:k, 0], yaw[:k, 0] = chunk[:, :3], chunk[:, 3]
            pos[k:, 0] = chunk[0, :3]
            w.active[:] = True
            w.place_drones(pos, yaw)
            seg = w.render(segmentation=True)["segmentation"][:k, 0]
            seen[i:i + k] = (seg == tg).sum((1, 2)) >= args.min_pixels
        dist = np.linalg.norm(poses[:, :3] - centre, axis=1)
        by_h = " ".join(f"{h:g}:{100 * seen[poses[:, 2] == h].mean():.0f}%" for h in args.heights)
        near = f"{dist[seen].min():.2f}" if seen.any() else "-"
        far = f"{dist[seen].max():.2f}" if seen.any() else "-"
        print(f"{spot.number:>4} {spot.name:<38} {100 * seen.mean():>11.1f}% {by_h:<34} {near:>8} {far:>9}", flush=True)
    w.close()


if __name__ == "__main__":
    main()
