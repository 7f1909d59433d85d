"""An oracle shield (privileged: the room's map): do the students search rooms never seen once they
cannot fly into the furniture? (an evaluation-time probe; it bounds what collision avoidance could give)

Usage: .venv/bin/python experiments/probes/map_shield.py MODEL [--ahead 0.3] [--drones 2] [--tdl 0.7]
       [--episodes 10] [--layout-seed K ...]

Each decision, where the policy's velocity held for ``ahead`` s would put the drone in a voxel of the
scripted teacher's map that is not free (within the drone's collision radius + 2 cm of anything static),
the shield drops the vertical part of the velocity, else the horizontal part, else all of it (the yaw
rate is kept). Flies MODEL with and without the shield on the same episodes (crashes.py's table).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

from acemsl.teacher import SearchTeacher  # noqa: E402
from crashes import Shield, cut_where_blocked, shield_main  # noqa: E402


class MapShielded(Shield):
    """``policy`` whose velocity is cut where it would take the drone into what the map says is not free."""

    def __init__(self, policy, ahead: float, voxel: float = 0.05):
        super().__init__(policy)
        self.ahead, self.voxel = ahead, voxel
        self.env = self.map = None

    def start(self, env, env_ids):
        if self.env is not env:
            self.env, self.map = env, SearchTeacher(env, voxel=self.voxel)
        return env.observation()

    def cut(self, act: np.ndarray, image=None) -> np.ndarray:
        """``act`` [B, 4] (normalised, body frame) with the shield's cuts."""
        m = self.map
        return cut_where_blocked(act, self.env.world, self.ahead,
                                 lambda p: ~m.free[tuple(np.moveaxis(m._index(p), -1, 0))])


def main() -> None:
    shield_main(__doc__, "ahead", 0.3, 0.01, 2.0, "seconds", MapShielded, lambda v: f"map shield: {v:g} s ahead")


if __name__ == "__main__":
    main()
