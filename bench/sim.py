"""Rendered drone-frames per second, physics included, for E x N = 16 x 2 on this machine.

Compares, in the same run:
  * ``plain``: MuJoCo's stock ``mujoco.Renderer``, one camera per call, on the same room built
    without merged meshes (one geom per furniture part), physics stepped the same way;
  * ``world``: ``acemsl.sim.World`` (merged static meshes, tiled viewports, one read-back);
  * ``sharded``: ``acemsl.sim.ShardedWorld`` with 2 worker processes (one GL thread each);
  * both again with ``collision_broadphase=False`` (MuJoCo's collision check in every environment
    at every substep), the A/B of the broad phase.

Usage: ``.venv/bin/python bench/sim.py [--sizes 64 224] [--seconds 4] [--envs 16 --drones 2]``
Prints one line per configuration and the ratios against ``plain``. Each size runs in its own
process with Mesa llvmpipe's thread count as the package chooses it (``LP_NUM_THREADS=0`` for
tiles up to 128 px, Mesa's default above; an ``LP_NUM_THREADS`` you set is kept), because Mesa
reads it once per process; every method of a size shares that setting.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from acemsl.config import SimConfig  # noqa: E402
from acemsl.sim import World  # noqa: E402


def _commands(rng, E, N):
    c = rng.uniform(-0.3, 0.3, (E, N, 4))
    c[..., 3] *= 2
    return c


class _Plain:
    """Stock ``mujoco.Renderer``, one camera per call, on the room without merged meshes."""

    def __init__(self, cfg: SimConfig):
        import mujoco

        from acemsl.sim.model import build_model

        self.mujoco = mujoco
        w = World(cfg.model_copy(update={"collision_broadphase": False}), seed=0)  # stock: MuJoCo checks all
        model, index = build_model(w.layout, cfg.n_drones, merge_static="none")
        w.models = [model.__copy__() for _ in range(cfg.n_envs)]
        w.datas = [mujoco.MjData(m) for m in w.models]
        w.index = index
        model.vis.global_.offwidth = model.vis.global_.offheight = max(cfg.image_size, 64)
        self.renderer = mujoco.Renderer(model, cfg.image_size, cfg.image_size)
        self.opt = mujoco.MjvOption()
        self.opt.geomgroup[3] = 0
        self.world, self.index = w, index
        self.E, self.N = w.E, w.N

    @property
    def active(self):
        return self.world.active

    def reset(self, *a, **k):
        return self.world.reset(*a, **k)

    def step(self, cmd):
        return self.world.step(cmd)

    def step_render(self, cmd):
        rep = self.world.step(cmd)
        mj, w = self.mujoco, self.world
        for e in range(w.E):
            mj.mj_camlight(w.models[e], w.datas[e])
            for n in np.flatnonzero(w.active[e]):
                self.renderer.update_scene(w.datas[e], camera=int(self.index.drone_cam[n]), scene_option=self.opt)
                self.renderer.render()
        return rep, None

    def close(self):
        self.renderer.close()


def _run(sim, seconds: float, render: bool, rng) -> tuple[float, int]:
    """Frames per second of step_render (or steps per second of step) for ``seconds``."""
    frames, steps, t0 = 0, 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        cmd = _commands(rng, sim.E, sim.N)
        if render:
            sim.step_render(cmd)
        else:
            sim.step(cmd)
        frames += int(sim.active.sum())
        steps += 1
        dead = ~sim.active.any(1)
        if dead.any():
            sim.reset(np.flatnonzero(dead))
    wall = time.perf_counter() - t0
    return frames / wall, steps


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", nargs="+", type=int, default=[64, 224])
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--drones", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=1.5, help="per method and round")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--dynamics", default="velocity")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if not args.child:
        from acemsl.sim.camera import SMALL_TILE

        for i, size in enumerate(args.sizes):
            env = dict(os.environ)
            if "LP_NUM_THREADS" not in os.environ and size <= SMALL_TILE:
                env["LP_NUM_THREADS"] = "0"
            cmd = [sys.executable, __file__, "--child", "--sizes", str(size), "--envs", str(args.envs),
                   "--drones", str(args.drones), "--seconds", str(args.seconds), "--rounds", str(args.rounds),
                   "--workers", str(args.workers), "--dynamics", args.dynamics]
            out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout.splitlines()
            print("\n".join(out if i == 0 else out[2:]), flush=True)
        return
    print(f"# bench/sim.py: E x N = {args.envs} x {args.drones}, {os.cpu_count()} CPUs, MUJOCO_GL={os.environ['MUJOCO_GL']}, "
          f"dynamics={args.dynamics}; medians of {args.rounds} interleaved rounds of {args.seconds} s")
    print(f"{'size':>5} {'method':>24} {'frames/s':>9} {'(min-max)':>13} {'physics-only frames/s':>22} {'vs plain':>9} {'LP_NUM_THREADS':>15}")
    for size in args.sizes:
        cfg = SimConfig(n_envs=args.envs, n_drones=args.drones, image_size=size, dynamics=args.dynamics)
        brute = cfg.model_copy(update={"collision_broadphase": False})
        sims = {"plain mujoco.Renderer": _Plain(cfg), "World (1 process)": World(cfg, seed=0),
                "World, no broad phase": World(brute, seed=0)}
        if args.workers > 1:
            from acemsl.sim.sharded import ShardedWorld

            sims[f"ShardedWorld ({args.workers} procs)"] = ShardedWorld(cfg.model_copy(update={"render_workers": args.workers}), seed=0)
            sims["Sharded, no broad phase"] = ShardedWorld(brute.model_copy(update={"render_workers": args.workers}), seed=0)
        fps = {k: [] for k in sims}
        phys = {k: [] for k in sims}
        rng = np.random.default_rng(0)
        for sim in sims.values():
            sim.reset(seed=0)
            _run(sim, 0.3, True, rng)  # warm-up
        for _ in range(args.rounds):
            for name, sim in sims.items():
                fps[name].append(_run(sim, args.seconds, True, rng)[0])
                phys[name].append(_run(sim, args.seconds / 3, False, rng)[0])
        base = float(np.median(fps["plain mujoco.Renderer"]))
        for name in sims:
            f = np.asarray(fps[name])
            print(f"{size:>5} {name:>24} {np.median(f):>9.0f} {f'({f.min():.0f}-{f.max():.0f})':>13} "
                  f"{np.median(phys[name]):>22.0f} {np.median(f) / base:>8.2f}x {os.environ.get('LP_NUM_THREADS', 'default'):>15}",
                  flush=True)
        for sim in sims.values():
            sim.close()


if __name__ == "__main__":
    main()
