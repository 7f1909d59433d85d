"""Rendered drone-frames per second, physics included, for E x N = 16 x 2 on this machine.

Compares, in the same run:
  * ``plain``: MuJoCo's stock ``mujoco.Renderer``, one camera per call, on the same room built
    without merged meshes (one geom per furniture part), physics stepped the same way;
  * ``world``: ``acemsl.sim.World`` (merged static meshes, tiled viewports, one read-back);
  * ``sharded``: ``acemsl.sim.ShardedWorld`` with 2 worker processes (one GL thread each).

Usage: ``.venv/bin/python bench/sim.py [--sizes 64 224] [--seconds 4] [--envs 16 --drones 2]``
Prints one line per configuration and the ratios against ``plain``.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from acemsl.config import SimConfig  # noqa: E402
from acemsl.sim import World  # noqa: E402


def _commands(rng, E, N):
    c = rng.uniform(-0.3, 0.3, (E, N, 4))
    c[..., 3] *= 2
    return c


def _keep_alive(world, rng):
    dead = ~world.active.any(1)
    if dead.any():
        world.reset(np.flatnonzero(dead))


def bench_world(world, seconds: float) -> tuple[float, float]:
    rng = np.random.default_rng(0)
    world.reset(seed=0)
    world.render()  # warm-up
    frames, steps, t0 = 0, 0, time.perf_counter()
    t_phys = 0.0
    while time.perf_counter() - t0 < seconds:
        world.step_render(_commands(rng, world.E, world.N))
        frames += int(world.active.sum())
        _keep_alive(world, rng)
        steps += 1
    wall = time.perf_counter() - t0
    # physics share: the same loop without rendering
    world.reset(seed=0)
    tp = time.perf_counter()
    for _ in range(steps):
        world.step(_commands(rng, world.E, world.N))
        _keep_alive(world, rng)
    t_phys = time.perf_counter() - tp
    return frames / wall, t_phys / wall


def bench_plain(cfg: SimConfig, seconds: float) -> tuple[float, float]:
    import mujoco

    from acemsl.sim.model import build_model

    world = World(cfg, seed=0)
    model, index = build_model(world.layout, cfg.n_drones, merge_static=False)
    # same physics and poses as World; rendering through the stock renderer on unmerged geoms
    world.models = [model.__copy__() for _ in range(cfg.n_envs)]
    world.datas = [mujoco.MjData(m) for m in world.models]
    world.index = index
    model.vis.global_.offwidth = model.vis.global_.offheight = max(cfg.image_size, 64)
    renderer = mujoco.Renderer(model, cfg.image_size, cfg.image_size)
    opt = mujoco.MjvOption()
    opt.geomgroup[3] = 0
    rng = np.random.default_rng(0)
    world.reset(seed=0)
    frames, t0, t_phys = 0, time.perf_counter(), 0.0
    while time.perf_counter() - t0 < seconds:
        ts = time.perf_counter()
        world.step(_commands(rng, world.E, world.N))
        _keep_alive(world, rng)
        t_phys += time.perf_counter() - ts
        for e in range(world.E):
            mujoco.mj_camlight(world.models[e], world.datas[e])
            for n in np.flatnonzero(world.active[e]):
                renderer.update_scene(world.datas[e], camera=int(index.drone_cam[n]), scene_option=opt)
                renderer.render()
                frames += 1
    wall = time.perf_counter() - t0
    renderer.close()
    return frames / wall, t_phys / wall


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", nargs="+", type=int, default=[64, 224])
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--drones", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--dynamics", default="velocity")
    args = ap.parse_args()
    print(f"# bench/sim.py: E x N = {args.envs} x {args.drones}, {os.cpu_count()} CPUs, MUJOCO_GL={os.environ['MUJOCO_GL']}, dynamics={args.dynamics}")
    print(f"{'size':>5} {'method':>22} {'frames/s':>10} {'physics share':>14} {'vs plain':>9}")
    for size in args.sizes:
        cfg = SimConfig(n_envs=args.envs, n_drones=args.drones, image_size=size, dynamics=args.dynamics)
        plain, p_phys = bench_plain(cfg, args.seconds)
        print(f"{size:>5} {'plain mujoco.Renderer':>22} {plain:>10.0f} {p_phys:>13.0%} {1.0:>8.2f}x", flush=True)
        w = World(cfg, seed=0)
        fps, phys = bench_world(w, args.seconds)
        w.close()
        print(f"{size:>5} {'World (1 process)':>22} {fps:>10.0f} {phys:>13.0%} {fps / plain:>8.2f}x", flush=True)
        if args.workers > 1:
            from acemsl.sim.sharded import ShardedWorld

            sw = ShardedWorld(cfg.model_copy(update={"render_workers": args.workers}), seed=0)
            fps, phys = bench_world(sw, args.seconds)
            sw.close()
            print(f"{size:>5} {f'ShardedWorld ({args.workers} procs)':>22} {fps:>10.0f} {phys:>13.0%} {fps / plain:>8.2f}x", flush=True)


if __name__ == "__main__":
    main()
