"""A shield from the Tello's own downward ranger (``tof``): does keeping a clearance over whatever is
below keep the students off the furniture? (an evaluation-time probe; the ranger is one a real Tello has)

Usage: .venv/bin/python experiments/probes/tof_shield.py MODEL [--clearance 0.3] [--drones 2] [--tdl 0.7]
       [--episodes 10] [--layout-seed K ...]

Each decision, where a drone's downward range (``acemsl.sim.rangefinder``: one ray from its centre to
the furniture, the target's cube or the floor below) is under ``clearance`` m, the shield drops a
commanded descent (v_z < 0 becomes 0); everything else the policy commands is kept. Flies MODEL with
and without the shield on the same episodes (crashes.py's table).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

from acemsl.sim.rangefinder import DownwardRange, world_range  # noqa: E402
from crashes import Shield, shield_main  # noqa: E402


class TofShielded(Shield):
    """``policy`` that may not descend where its downward range is under ``clearance``."""

    def __init__(self, policy, clearance: float):
        super().__init__(policy)
        self.clearance = clearance
        self.env = self.ranger = None

    def start(self, env, env_ids):
        if self.env is not env:
            self.env, self.ranger = env, DownwardRange.of_world(env.world)
        return env.observation()

    def cut(self, act: np.ndarray, image=None) -> np.ndarray:
        """``act`` [B, 4] (normalised, body frame; B = E x N in the world's order) with descents cut."""
        low = world_range(self.ranger, self.env.world).reshape(-1) < self.clearance
        act[:, 2] = np.where(low, np.maximum(act[:, 2], 0.0), act[:, 2])
        return act


def main() -> None:
    shield_main(__doc__, "clearance", 0.3, 0.1, 2.0, "metres", TofShielded, lambda v: f"tof shield: no descent under {v:g} m")


if __name__ == "__main__":
    main()
