"""A depth shield from the camera alone: does slowing a drone that the encoder's depth says is about to
hit something ahead cut the crashes in rooms never seen? (an evaluation-time probe)

Usage: .venv/bin/python experiments/probes/depth_shield.py MODEL --head WORK/training.pt [--stop 0.4]
       [--slow 0.9] [--drones 2] [--tdl 0.7] [--episodes 10] [--layout-seed K ...]

``--head``: the checkpoint of ``acemsl pretrain-encoder --depth-grid 4 --work-dir WORK`` (its CNN and its
linear head, whose last 16 outputs are the frame's depth on a 4 x 4 grid, in units of 3 m). Each
decision, the nearest predicted depth d of the grid's central 2 x 2 cells scales the policy's forward
velocity (body x) by clip((d - stop) / (slow - stop), 0, 1) when it is positive; nothing else changes.
Flies MODEL with and without the shield on the same episodes (experiments/probes/crashes.py's table).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from acemsl.encoder import DEPTH_MAX  # noqa: E402
from acemsl.evaluate import load_eval_policy  # noqa: E402
from crashes import Shield, episode_options, load_depth_head, with_and_without  # noqa: E402

CENTRE = [5, 6, 9, 10]  # the central 2 x 2 cells of the 4 x 4 grid, row-major


class Shielded(Shield):
    """``policy`` with its forward velocity scaled down where the predicted depth ahead is short."""

    def __init__(self, policy, enc: torch.nn.Module, head: torch.nn.Linear, stop: float, slow: float):
        super().__init__(policy)
        self.enc, self.head, self.stop, self.slow = enc, head, stop, slow

    def cut(self, act: np.ndarray, image) -> np.ndarray:
        with torch.no_grad():
            out = self.head(self.enc(torch.as_tensor(np.asarray(image))))
        depth = out[:, -16:].numpy()[:, CENTRE].min(1) * DEPTH_MAX
        scale = np.clip((depth - self.stop) / (self.slow - self.stop), 0.0, 1.0)
        act[:, 0] = np.where(act[:, 0] > 0, act[:, 0] * scale, act[:, 0])
        return act


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("model")
    ap.add_argument("--head", required=True)
    ap.add_argument("--stop", type=float, default=0.4)
    ap.add_argument("--slow", type=float, default=0.9)
    episode_options(ap)
    a = ap.parse_args()
    if not 0 <= a.stop < a.slow:
        ap.error(f"--stop {a.stop} must be >= 0 and below --slow {a.slow}")
    enc, head, grid = load_depth_head(a.head, load_eval_policy(a.model, seed=a.seed).image_size)
    if grid != 4:
        sys.exit(f"{a.head}: its depth head has a {grid} x {grid} grid; this shield reads a 4 x 4 one (--depth-grid 4)")
    with_and_without(a, lambda p: Shielded(p, enc, head, a.stop, a.slow),
                     f"depth shield: stop {a.stop:g} m, slow {a.slow:g} m")


if __name__ == "__main__":
    main()
