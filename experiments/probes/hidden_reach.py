"""Can a drone get within reach of each hidden spot at all?

Usage: .venv/bin/python experiments/probes/hidden_reach.py [--room 5x5x3] [--points 3000] [--reach 0.5] [--seed 0]

For every spot of the hidden set C and the smallest and largest target of Table domainR, puts the
target on the spot and the drone's collision sphere at POINTS uniform points of the ball of radius
REACH (the success distance, ``env.reach_distance``) around the target's centre, and asks MuJoCo
whether the drone would touch anything there (furniture, walls, floor, ceiling or the target).
Prints the free share of the ball and the nearest free point: a spot with no free point could
never be reached, and would cap the success rate. Free points are not checked for a free path
from the start area (a pocket under furniture could be closed); the probes of
``experiments/probes/probe_hidden.py`` measure what the policies actually reach.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from acemsl.config import SimConfig  # noqa: E402
from acemsl.sim.world import World  # noqa: E402


def free_points(world: World, points: np.ndarray) -> np.ndarray:
    """[P] bool: drone 0 of environment 0 at each point touches nothing."""
    m, d = world.models[0], world.datas[0]
    drone = world.index.drone_geom[0]
    free = np.zeros(len(points), dtype=bool)
    for i, p in enumerate(points):
        world.place_drones(p[None, None], np.zeros((1, 1)), [0])
        mujoco.mj_collision(m, d)
        g1, g2 = d.contact.geom1[: d.ncon], d.contact.geom2[: d.ncon]
        free[i] = not ((g1 == drone) | (g2 == drone)).any()
    return free


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--room", default="5x5x3")
    ap.add_argument("--points", type=int, default=3000)
    ap.add_argument("--reach", type=float, default=0.5)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    cfg = SimConfig(room=args.room, n_envs=1, n_drones=1, image_size=16)
    world = World(cfg, seed=args.seed)
    rng = np.random.default_rng(args.seed)
    print(f"# {args.room}: drone sphere r = {cfg.collision_radius} m at {args.points} points within {args.reach} m "
          "of each hidden target's centre")
    print(f"{'spot':>4} {'edge (m)':>8} {'free share':>10} {'nearest free (m)':>16}  where")
    for spot in world.layout.hidden:
        for edge in cfg.target_scale:
            x, y, z = spot.position
            centre = np.array([x, y, z + edge / 2 + 0.005])  # as World.sample_target rests it on the spot
            world.set_target(0, centre, 0.0, edge, spot.number)
            v = rng.normal(size=(args.points, 3))
            v /= np.linalg.norm(v, axis=1, keepdims=True)
            pts = centre + v * (args.reach * rng.random(args.points) ** (1 / 3))[:, None]
            r = cfg.collision_radius
            inside = (np.abs(pts[:, :2]) <= np.asarray(world.layout.size[:2]) / 2 - r).all(1)
            inside &= (pts[:, 2] >= r) & (pts[:, 2] <= world.layout.size[2] - r)
            ok = inside & free_points(world, pts)
            near = np.linalg.norm(pts[ok] - centre, axis=1).min() if ok.any() else float("nan")
            print(f"{spot.number:>4} {edge:>8.2f} {100 * ok.mean():>9.1f}% {near:>16.2f}  {spot.name}")


if __name__ == "__main__":
    main()
