"""Does rendering overlap with the policy's CNN when they run in two threads of one process?

E = 18 environments at 64x64 (a ``World`` built and stepped in a worker thread: the GL context is
that thread's), the NatureCNN on 18 frames in the main thread (one torch thread, as while
collecting). Prints ms per step of each alone, their sum (the baseline: one after the other), and
both at once.

Usage: ``.venv/bin/python bench/render_overlap.py [--steps 100]``
"""

from __future__ import annotations

import argparse
import os
import queue
import threading
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from acemsl.config import SimConfig  # noqa: E402
from acemsl.nn import NatureCNN  # noqa: E402
from acemsl.sim.world import World  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--envs", type=int, default=18)
    args = ap.parse_args()
    torch.set_num_threads(1)
    n, E = args.steps, args.envs
    cmd = np.zeros((E, 1, 4))
    cnn = NatureCNN(64).eval()
    frames = torch.randint(0, 255, (E, 3, 64, 64), dtype=torch.uint8)
    go, done = queue.Queue(), queue.Queue()

    def worker():
        world = World(SimConfig(n_envs=E, image_size=64), seed=0)
        world.reset()
        while (k := go.get()) is not None:
            t = time.perf_counter()
            for _ in range(k):
                world.step_render(cmd, channels_first=True)
            done.put(time.perf_counter() - t)

    def encode(k):
        with torch.no_grad():
            for _ in range(k):
                cnn(frames)

    th = threading.Thread(target=worker)
    th.start()
    go.put(5)
    done.get()
    encode(5)  # warm-up
    go.put(n)
    t_render = done.get()
    t = time.perf_counter()
    encode(n)
    t_cnn = time.perf_counter() - t
    t = time.perf_counter()
    go.put(n)
    encode(n)
    done.get()
    t_both = time.perf_counter() - t
    go.put(None)
    th.join()
    ms = 1e3 / n
    print(f"# bench/render_overlap.py: E = {E}, 64x64, {os.cpu_count()} CPUs")
    print(f"render + physics {t_render * ms:.2f} ms, CNN {t_cnn * ms:.2f} ms per step")
    print(f"baseline (one after the other) {(t_render + t_cnn) * ms:.2f} ms, two threads {t_both * ms:.2f} ms "
          f"({(t_render + t_cnn) / t_both:.2f}x)")


if __name__ == "__main__":
    main()
