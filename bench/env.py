"""Environment steps per second of the CTS MDP against the bare world, E = 16, N = 2, and of the
MDP with the camera's effects on (``SimConfig.randomise.camera`` = the training ranges
``acemsl.sim.camera_effects.TRAINING_CAMERA``: exposure, white balance, gamma, brightness,
flicker, noise, motion blur, defocus, JPEG) and of the MDP with the room's appearance randomised
(``SimConfig.randomise.appearance`` = the training ranges ``acemsl.sim.appearance.TRAINING_APPEARANCE``:
surface colours, half the surfaces textured, the target's tint, the lights), of the MDP with a room
drawn per episode from a pool of 16 furniture layouts (``SimConfig.layout_pool``), and of all three
together (the training environment of ``configs/experiments/rooms.yaml``), as a training run
collects: one torch thread.

Both run random actions in [-1, 1] (the drones crash often, so both reset environments often);
the env includes action checks, rewards, observation assembly (vector + channels-first images)
and its own resets. Methods are interleaved in rounds; medians are printed with the overhead of
the MDP layer relative to ``World.step_render`` in the same run, and the cost of the camera's
effects relative to the plain MDP (``camera / env``: 0.87x means 13 % fewer steps per second), and the
same for the appearance, the layout pool and all of them (``appearance / env``, ...).

Usage: ``.venv/bin/python bench/env.py [--sizes 64 224] [--rounds 5] [--seconds 1.5] [--workers 1]
[--variants camera appearance rooms all]``
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import torch  # noqa: E402

import acemsl  # noqa: E402
from acemsl.config import EnvConfig, validate  # noqa: E402
from acemsl.sim.appearance import TRAINING_APPEARANCE  # noqa: E402
from acemsl.sim.camera_effects import TRAINING_CAMERA  # noqa: E402
from acemsl.sim.sharded import make_world  # noqa: E402


def run_world(world, seconds, rng, scale):
    agent_steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        alive = int(world.active.sum())
        world.step_render(rng.uniform(-1, 1, (world.E, world.N, 4)) * scale, channels_first=True)
        agent_steps += alive
        dead = ~world.active.any(1)
        if dead.any():
            world.reset(np.flatnonzero(dead))
            world.render(env_ids=np.flatnonzero(dead), channels_first=True)
    return agent_steps / (time.perf_counter() - t0)


def run_env(env, seconds, rng):
    agent_steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        _, _, _, _, info = env.step(rng.uniform(-1, 1, (env.E, env.N, 4)))
        agent_steps += int(info["alive"].sum())
    return agent_steps / (time.perf_counter() - t0)


#: the variants beside the plain MDP: name -> SimConfig fields
VARIANTS = {
    "camera": {"randomise": {"camera": TRAINING_CAMERA}},
    "appearance": {"randomise": {"appearance": TRAINING_APPEARANCE}},
    "rooms": {"layout_pool": (1, 16)},
    "all": {"layout_pool": (1, 16), "randomise": {"camera": TRAINING_CAMERA, "appearance": TRAINING_APPEARANCE}},
}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", nargs="+", type=int, default=[64, 224])
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--drones", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=1.5)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--variants", nargs="*", default=list(VARIANTS), choices=list(VARIANTS),
                    help="columns beside the plain MDP (default: all)")
    args = ap.parse_args()
    torch.set_num_threads(1)  # as TrainConfig.collect_threads while collecting
    print(f"# bench/env.py: E x N = {args.envs} x {args.drones}, render_workers={args.workers}, "
          f"medians of {args.rounds} interleaved rounds of {args.seconds} s; rooms: layout pool 1-16")
    print(f"{'size':>5} {'World.step_render agent-steps/s':>32} {'CTSVecEnv.step agent-steps/s':>29} {'env / world':>12}"
          + "".join(f" {'with ' + v:>16} {v + ' / env':>16}" for v in args.variants))
    for size in args.sizes:
        cfg = validate(EnvConfig, {"sim": {"n_envs": args.envs, "n_drones": args.drones, "image_size": size,
                                           "render_workers": args.workers}})
        env = acemsl.make_env(cfg, seed=0)
        env.reset(seed=0)

        def variant(sim):
            v = acemsl.make_env(validate(EnvConfig, cfg.model_dump(), sim={**cfg.sim.model_dump(), **sim}), seed=0)
            v.reset(seed=0)
            return v

        variants = {name: variant(VARIANTS[name]) for name in args.variants}
        world = make_world(cfg.sim, seed=1)
        world.reset()
        scale = env.action_scale
        rng = np.random.default_rng(0)
        run_world(world, 0.3, rng, scale)
        for v in (env, *variants.values()):
            run_env(v, 0.3, rng)
        w_rates, e_rates, v_rates = [], [], {name: [] for name in variants}
        for _ in range(args.rounds):
            w_rates.append(run_world(world, args.seconds, rng, scale))
            e_rates.append(run_env(env, args.seconds, rng))
            for name, v in variants.items():
                v_rates[name].append(run_env(v, args.seconds, rng))
        w, e = float(np.median(w_rates)), float(np.median(e_rates))
        row = f"{size:>5} {w:>32.0f} {e:>29.0f} {e / w:>11.2f}x"
        for name, v in variants.items():
            r = float(np.median(v_rates[name]))
            row += f" {r:>16.0f} {r / e:>15.2f}x"
            v.close()
        print(row, flush=True)
        env.close()
        world.close()


if __name__ == "__main__":
    main()
