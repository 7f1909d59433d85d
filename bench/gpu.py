"""The MuJoCo Warp backend beside the CPU backend, in one run on one machine.

1. Rendered drone-frames per second, physics included (``step_render`` under random commands:
   dynamics, collision tests, kinematics, rendering, images as torch tensors on the device), at
   64x64 and 224x224 for E environments x 2 drones: E in 256, 1024, 4096 on a CUDA device, 16 and
   32 on Warp's CPU device (``--envs`` chooses). The CPU backend (``World``: MuJoCo's OpenGL
   renderer, EGL) runs at ``--cpu-envs`` environments beside it: its rate hardly depends on E.
2. PPO agent-steps per second end to end (collection + update, PPO-AEC stage 1) for the ``cpu``
   (64x64, shared encoder) and ``paper`` (224x224, ML-Agents' separate critic) presets, on both
   backends, with ``--ppo-envs`` environments (the presets' 18 on a CPU; 512, the most a config
   allows, on CUDA); the learner runs on CUDA when present.

Usage: ``.venv/bin/python bench/gpu.py [--quick] [--sizes 64 224] [--envs 256 1024 4096] [--skip-ppo]``
``--quick`` (seconds on a CPU, for tests): E = 16, 1 s per figure, a 256-step PPO buffer. It prints
the devices first, then one line per figure with the ratio of the warp backend to the CPU backend.
Warp compiles its kernels on first use (about a minute on a CPU, cached on disk).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from acemsl.config import SimConfig  # noqa: E402


def device_line() -> tuple[str, bool]:
    from acemsl.sim.warp import default_device, require_warp

    wp, mjw = require_warp()
    dev = default_device()
    cuda = dev.startswith("cuda")
    name = torch.cuda.get_device_name(0) if cuda and torch.cuda.is_available() else f"CPU, {os.cpu_count()} cores"
    return (f"# warp device {dev} ({name}); warp-lang {wp.__version__}, mujoco-warp {mjw.__version__}, "
            f"torch {torch.__version__} (learner on {'cuda' if torch.cuda.is_available() else 'cpu'})"), cuda


def _sync(cuda: bool) -> None:
    if cuda:
        torch.cuda.synchronize()


def frames_per_s(backend: str, E: int, N: int, size: int, seconds: float, cuda: bool, min_steps: int = 3) -> float:
    """Drone-frames rendered per second by ``step_render`` (active drones only, as both backends draw)."""
    cfg = SimConfig(n_drones=N, image_size=size, backend=backend).model_copy(update={"n_envs": E})  # E may pass 512
    if backend == "warp":
        from acemsl.sim.warp.world import WarpWorld

        world = WarpWorld(cfg, seed=0)
    else:
        from acemsl.sim.world import World

        world = World(cfg, seed=0)
    rng = np.random.default_rng(0)
    world.reset()

    def cmd():
        c = rng.uniform(-0.3, 0.3, (E, N, 4))
        c[..., 3] *= 2
        return c

    for _ in range(2):  # warm-up: compilation, render context, caches
        world.step_render(cmd(), channels_first=True)
    _sync(cuda)
    frames, steps = 0, 0
    t0 = time.perf_counter()
    while steps < min_steps or time.perf_counter() - t0 < seconds:
        rep, _ = world.step_render(cmd(), channels_first=True)
        frames += int(np.asarray(world.active).sum())
        steps += 1
        if rep.collided.any():
            world.reset(np.flatnonzero(~np.asarray(world.active).any(1)))
    _sync(cuda)
    rate = frames / (time.perf_counter() - t0)
    world.close()
    return rate


def ppo_steps_per_s(backend: str, preset: str, E: int, buffer: int, updates: int, cuda: bool) -> dict:
    """PPO-AEC stage 1 of ``preset``: agent-steps/s over ``updates`` updates after a warm-up update."""
    from acemsl.train import Trainer, resolve_config

    cfg = resolve_config("ppo-aec", preset, 0, [f"env.sim.backend={backend}", f"env.sim.n_envs={E}",
                                                f"ppo.buffer_size={buffer}", f"ppo.batch_size={min(buffer, 2048)}",
                                                "env.sim.render_workers=1", "ppo.max_steps=1000000000"])
    tr = Trainer(cfg, cfg.stages[0], tempfile.mkdtemp(), 0, quiet=True)
    obs, _ = tr.env.reset(seed=0)
    tr.learner.start(tr.env, obs)
    t_col = t_upd = 0.0
    steps = 0
    for u in range(updates + 1):
        blocks, buffered = [], 0
        _sync(cuda)
        a = time.perf_counter()
        while buffered < cfg.ppo.buffer_size:
            b = tr.learner.collect(tr.env)
            blocks.append(b)
            buffered += b.steps
        _sync(cuda)
        c = time.perf_counter()
        tr.learner.update(blocks)
        _sync(cuda)
        d = time.perf_counter()
        if u:  # the first update is warm-up
            t_col += c - a
            t_upd += d - c
            steps += buffered
    tr.env.close()
    return {"rate": steps / (t_col + t_upd), "collect_s": t_col, "update_s": t_upd, "size": cfg.env.sim.image_size}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small and short: E = 16, 1 s per figure, 256-step PPO buffer")
    ap.add_argument("--sizes", nargs="+", type=int, default=[64, 224])
    ap.add_argument("--envs", nargs="+", type=int, default=None, help="warp backend E (default: 256 1024 4096 on CUDA, 16 32 on CPU)")
    ap.add_argument("--cpu-envs", type=int, default=16, help="E of the CPU backend's reference figure")
    ap.add_argument("--drones", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=3.0, help="per figure")
    ap.add_argument("--presets", nargs="+", default=["cpu", "paper"], choices=["cpu", "paper"])
    ap.add_argument("--ppo-envs", type=int, default=None, help="default: 512 on CUDA, 18 on CPU")
    ap.add_argument("--buffer", type=int, default=None, help="PPO buffer (default 10240; 256 with --quick)")
    ap.add_argument("--updates", type=int, default=2)
    ap.add_argument("--skip-ppo", action="store_true")
    ap.add_argument("--skip-frames", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(os.cpu_count() or 1)
    line, cuda = device_line()
    print(line, flush=True)
    envs = args.envs or ([16] if args.quick else ([256, 1024, 4096] if cuda else [16, 32]))
    seconds = 1.0 if args.quick else args.seconds
    if not args.skip_frames:
        print(f"{'backend':>8} {'size':>8} {'E x N':>10} {'frames/s':>12} {'x CPU backend':>14}", flush=True)
        for size in args.sizes:
            ref = frames_per_s("mujoco", args.cpu_envs, args.drones, size, seconds, False)
            print(f"{'mujoco':>8} {f'{size}x{size}':>8} {f'{args.cpu_envs} x {args.drones}':>10} {ref:>12,.0f} {'1.00':>14}",
                  flush=True)
            for E in envs:
                r = frames_per_s("warp", E, args.drones, size, seconds, cuda)
                print(f"{'warp':>8} {f'{size}x{size}':>8} {f'{E} x {args.drones}':>10} {r:>12,.0f} {r / ref:>14.2f}",
                      flush=True)
    if not args.skip_ppo:
        E = args.ppo_envs or (512 if cuda else (4 if args.quick else 18))
        buffer = args.buffer or (256 if args.quick else 10240)
        updates = 1 if args.quick else args.updates
        print(f"# PPO-AEC stage 1, E = {E} x 1 drone, buffer {buffer}, {updates} timed update(s) after one warm-up")
        print(f"{'backend':>8} {'preset':>7} {'size':>8} {'agent-steps/s':>14} {'collect s':>10} {'update s':>9} {'x CPU backend':>14}",
              flush=True)
        for preset in args.presets:
            ref = None
            for backend in ("mujoco", "warp"):
                r = ppo_steps_per_s(backend, preset, E, buffer, updates, cuda)
                ref = ref or r["rate"]
                size = f"{r['size']}x{r['size']}"
                print(f"{backend:>8} {preset:>7} {size:>8} {r['rate']:>14,.0f} {r['collect_s']:>10.1f}"
                      f" {r['update_s']:>9.1f} {r['rate'] / ref:>14.2f}", flush=True)


if __name__ == "__main__":
    main()
