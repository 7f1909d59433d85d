"""Which hiding spots a sweep can see: the share of the hidden set C in sight from a grid of viewpoints
turning all the way round (the geometry behind the teacher's ``route="sweep"``).

Usage: .venv/bin/python experiments/probes/sweep_visibility.py [--spacing 1.25] [--heights 0.4 1.2]
       [--layout-seed K ...] [--room 5x5x3]

A spot counts as seen when, from some viewpoint of the grid (``spacing`` m, centred in the room, at each of
``heights``, leaving out points within 0.25 m of furniture), a target on it is nearer than 3 m, within the
camera's vertical half angle (the teacher's margin of 8 degrees off), and no furniture is on the line of sight.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from acemsl.generalisation import HELD_OUT
from acemsl.sim.camera import TELLO_FOVY_DEG
from acemsl.sim.scene import box_distances, boxes_to_arrays, make_layout
from acemsl.teacher import segments_hit_boxes


def seen_share(room: str, seeds, spacing: float, heights, view: float = 3.0, clear: float = 0.25) -> tuple[int, int]:
    """(spots seen, spots) over the layouts ``seeds``."""
    half = math.radians(TELLO_FOVY_DEG / 2 - 8.0)
    seen = total = 0
    for s in seeds:
        lay = make_layout(room, s)
        boxes = boxes_to_arrays(lay.furniture_boxes())
        w, l, _ = lay.size
        nx, ny = max(1, round(w / spacing)), max(1, round(l / spacing))
        xs, ys = (np.arange(nx) - (nx - 1) / 2) * spacing, (np.arange(ny) - (ny - 1) / 2) * spacing
        vp = np.array([[x, y, z] for x in xs for y in ys for z in heights])
        vp = vp[box_distances(vp, *boxes).min(1) > clear]
        for x, y, z in (sp.position for sp in lay.hidden):
            p = np.array([x, y, z + 0.125])
            rel = p - vp
            ok = (np.linalg.norm(rel, axis=1) < view) & (np.abs(np.arctan2(rel[:, 2], np.hypot(rel[:, 0], rel[:, 1]))) < half)
            if ok.any():
                seen += int((~segments_hit_boxes(vp[ok], np.repeat(p[None], ok.sum(), 0), *boxes)).any())
            total += 1
    return seen, total


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--spacing", type=float, nargs="+", default=[1.0, 1.25, 1.66])
    ap.add_argument("--heights", type=float, nargs="+", default=[0.4, 1.2])
    ap.add_argument("--layout-seed", type=int, nargs="+", default=list(HELD_OUT))
    ap.add_argument("--room", default="5x5x3")
    a = ap.parse_args()
    print(f"| spacing (m) | heights (m) | spots seen ({a.room}, layouts {a.layout_seed[0]}-{a.layout_seed[-1]}) |\n|---|---|---|")
    for sp in a.spacing:
        k, n = seen_share(a.room, a.layout_seed, sp, a.heights)
        print(f"| {sp:g} | {' '.join(f'{h:g}' for h in a.heights)} | {k} of {n} ({100 * k / n:.0f} %) |")


if __name__ == "__main__":
    main()
