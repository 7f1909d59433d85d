"""Seconds to build the search teacher's map (free-space grid, reach points, distance fields to
every goal, next-voxel pointers, routes) per furniture layout, one thread.

Each layout is built twice in the same process: the first build of a (room, layout seed) computes
the map, the second finds it in the per-process cache. Environment construction (MuJoCo model,
renderer) is not timed.

Usage: ``.venv/bin/python bench/teacher_map.py [--room 5x5x3] [--seeds 1 2 3] [--drones 2] [--voxel V]``
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")
for _v in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import acemsl  # noqa: E402
from acemsl.teacher import SearchTeacher  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--room", default="5x5x3")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--drones", type=int, default=2)
    ap.add_argument("--voxel", type=float, default=None, help="m (default: the teacher's)")
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    kw = {} if args.voxel is None else {"voxel": args.voxel}
    print(f"# {args.room}, {args.drones} drones, teacher {kw or 'defaults'}")
    print(f"{'layout seed':>11} {'build (s)':>20} {'goals':>5} {'free voxels':>11}  spots without a reach point")
    for seed in args.seeds:
        env = acemsl.make_env({"sim": {"n_envs": 1, "n_drones": args.drones, "image_size": 16, "room": args.room,
                                       "layout_seed": seed}}, seed=0)
        env.reset(seed=0)
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            teacher = SearchTeacher(env, **kw)
            times.append(time.perf_counter() - t0)
        print(f"{seed:>11} {' / '.join(f'{t:.3f}' for t in times):>20} {len(teacher.goal_points):>5} "
              f"{int(teacher.free.sum()):>11}  {teacher.skipped or 'none'}", flush=True)
        env.close()


if __name__ == "__main__":
    main()
