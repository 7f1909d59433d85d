"""How close to the furniture must a drone fly to reach the hiding places? The scripted teacher's
hiding spots without a reach point when its map keeps a wider margin clear.

Usage: .venv/bin/python experiments/probes/reach_margin.py [--margin 0.02 0.06 0.1 0.15] [--layout-seed K ...]

For each margin (m beyond the drone's collision radius), builds the teacher's map of every layout and
counts the hiding spots it finds no reach point for (``SearchTeacher.skipped``).
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")

from acemsl.config import EnvConfig, SimConfig  # noqa: E402
from acemsl.env.cts import CTSVecEnv  # noqa: E402
from acemsl.generalisation import HELD_OUT  # noqa: E402
from acemsl.teacher import SearchTeacher  # noqa: E402


def unreached(layout_seed: int, margin: float, drones: int = 2) -> tuple[int, int]:
    """(hiding spots, spots without a reach point) of one layout at ``margin``."""
    env = CTSVecEnv(EnvConfig(sim=SimConfig(n_envs=1, n_drones=drones, image_size=32, layout_seed=layout_seed)), seed=0)
    try:
        return len(env.world.layout.hidden), len(SearchTeacher(env, margin=margin).skipped)
    finally:
        env.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--margin", type=float, nargs="+", default=[0.02, 0.06, 0.1, 0.15])
    ap.add_argument("--layout-seed", type=int, nargs="+", default=list(HELD_OUT))
    a = ap.parse_args()
    print(f"layouts {a.layout_seed}\n\n| teacher's margin (m) | hiding spots | without a reach point |\n|---|---|---|")
    for m in a.margin:
        counts = [unreached(k, m) for k in a.layout_seed]
        print(f"| {m:g} | {sum(c[0] for c in counts)} | {sum(c[1] for c in counts)} |", flush=True)


if __name__ == "__main__":
    main()
