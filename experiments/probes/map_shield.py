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

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

from acemsl.evaluate import load_eval_policy, one_torch_thread  # noqa: E402
from acemsl.generalisation import HELD_OUT  # noqa: E402
from acemsl.teacher import SearchTeacher  # noqa: E402
from crashes import crash_counts, print_header, print_rows  # noqa: E402


class MapShielded:
    """``policy`` whose velocity is cut where it would take the drone into what the map says is not free."""

    def __init__(self, policy, ahead: float, voxel: float = 0.05):
        self.policy, self.ahead, self.voxel = policy, ahead, voxel
        for k in ("mode", "image_size", "vector_size", "name"):
            if hasattr(policy, k):
                setattr(self, k, getattr(policy, k))
        self.initial_memory = policy.initial_memory
        self.env = self.map = None

    def start(self, env, env_ids):
        if self.env is not env:
            self.env, self.map = env, SearchTeacher(env, voxel=self.voxel)
        return env.observation()

    def safe(self, act: np.ndarray) -> np.ndarray:
        """``act`` [B, 4] (normalised, body frame) with the shield's cuts."""
        w, m = self.env.world, self.map
        pos = np.asarray(w.drone_pos).reshape(-1, 3)
        yaw = np.asarray(w.drone_yaw).reshape(-1)
        vmax = w.dynamics.params.v_max
        c, s = np.cos(yaw), np.sin(yaw)
        out = act.copy()
        for keep in (np.array([1.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0]), np.zeros(3)):
            a = out[:, :3]
            v = np.stack([c * a[:, 0] - s * a[:, 1], s * a[:, 0] + c * a[:, 1], a[:, 2]], -1) * vmax
            ahead = pos + v * self.ahead
            blocked = ~m.free[tuple(np.moveaxis(m._index(ahead), -1, 0))] & (np.linalg.norm(v, axis=1) > 0)
            if not blocked.any():
                break
            out[blocked, :3] = act[blocked, :3] * keep
        return out

    def __call__(self, image, vector, memory):
        act, memory = self.policy(image, vector, memory)
        return self.safe(np.array(act, dtype=np.float32, copy=True)), memory


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("model")
    ap.add_argument("--ahead", type=float, default=0.3)
    ap.add_argument("--drones", type=int, default=2)
    ap.add_argument("--tdl", type=float, default=0.7)
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--layout-seed", type=int, nargs="+", default=list(HELD_OUT))
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    if not 0 < a.ahead <= 2:
        ap.error(f"--ahead {a.ahead}: expected seconds in (0, 2]")
    print(f"{a.model}; layouts {a.layout_seed}, {a.episodes} episodes each, eps {a.tdl:g}, {a.drones} drones; "
          f"map shield {a.ahead:g} s ahead\n")
    print_header("policy")
    with one_torch_thread():
        for name, make in (("as trained", lambda: load_eval_policy(a.model, seed=a.seed)),
                           ("with the map shield", lambda: MapShielded(load_eval_policy(a.model, seed=a.seed), a.ahead))):
            print_rows(name, crash_counts(make, a.drones, a.tdl, a.episodes, a.layout_seed, "5x5x3", a.seed))


if __name__ == "__main__":
    main()
