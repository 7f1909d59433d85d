"""A shield from a map of what the team's cameras have seen: does remembering the furniture in view
keep the students off it in rooms never seen? (an evaluation-time probe, between the oracle map shield
and none)

Usage: .venv/bin/python experiments/probes/seen_map_shield.py MODEL [--ahead 0.3] [--range 3.0]
       [--stride 4] [--head WORK/training.pt | --grid G] [--hits 1] [--shielded-only] [--drones 2] [--tdl 0.7] [--episodes 10] [--layout-seed K ...]

Each decision, every active drone's camera adds to its environment's map (5 cm voxels, shared by the
team, emptied when the episode starts) the surfaces it shows within ``range`` m: by default from the
renderer's depth image (one ray every ``stride`` pixels: a depth camera the Tello does not have; this
bounds what a map from the camera can give), or with ``--head`` from the G x G depth grid that the
encoder checkpoint of ``acemsl pretrain-encoder --depth-grid G --work-dir WORK`` predicts from the
frame (one ray through each cell's centre at the cell's predicted nearest depth: the camera alone),
or with ``--grid G`` from the same rays at the rendered depth's nearest surface per cell (the head's
labels: what the head would give if it were exact). With ``--hits K`` a voxel counts as a surface once
rays of K decisions have ended in it. Surfaces within 0.2 m of a drone of the team are left out (its poses are known). The room's
box (walls, floor, ceiling) is known, as a flight volume is. Where the policy's velocity held
for ``ahead`` s would put the drone within its collision radius + 2 cm (+ half a voxel's diagonal, as
the oracle map's) of a seen surface or of the box, the shield drops the vertical part of the velocity,
else the horizontal part, else all of it (the yaw rate is kept) - map_shield.py's cuts on this map
instead of the teacher's. Flies MODEL with and without the shield on the same episodes (crashes.py's
table).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from acemsl.encoder import DEPTH_MAX, coarse_depth  # noqa: E402
from acemsl.evaluate import load_eval_policy  # noqa: E402
from acemsl.sim.camera_effects import focal_px  # noqa: E402
from crashes import HEAD_LABELS, Shield, cut_where_blocked, episode_options, load_depth_head, with_and_without  # noqa: E402

VOXEL = 0.05
TEAMMATE = 0.2  # m: surfaces this near a drone of the team are its body, not the room


def camera_rays(size: int, fovy_deg: float, stride: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixel rows and columns sampled every ``stride`` pixels of a ``size`` x ``size`` frame, and their
    rays in the camera's frame (MuJoCo's: x right, y up, looking along -z), scaled so that the ray's
    z is -1 (the depth image holds distances along the camera's axis)."""
    f = focal_px(size, fovy_deg)
    px = np.arange(stride // 2, size, stride)
    v, u = np.meshgrid(px, px, indexing="ij")
    rays = np.stack([(u + 0.5 - size / 2) / f, -(v + 0.5 - size / 2) / f, -np.ones(u.shape)], -1)
    return v.ravel(), u.ravel(), rays.reshape(-1, 3)


class SeenMapShielded(Shield):
    """``policy`` whose velocity is cut where it would take the drone into what its team has seen."""

    def __init__(self, policy, ahead: float, view_range: float, stride: int, head=None, grid: int = 0, hits: int = 1):
        super().__init__(policy)
        self.ahead, self.range, self.stride, self.head, self.grid, self.hits = ahead, view_range, stride, head, grid, hits
        self.env = self.seen = None

    def start(self, env, env_ids):
        w = env.world
        if self.env is not env:
            self.env = env
            self.size = np.asarray(w.layout.size, dtype=np.float64)
            self.lo = np.array([-self.size[0] / 2, -self.size[1] / 2, 0.0])
            self.shape = np.ceil(self.size / VOXEL).astype(np.int64)
            self.seen = np.zeros((env.E, *self.shape), dtype=np.uint8)  # rays that ended in the voxel (at most 255)
            self.cams = np.asarray(w.index.drone_cam, dtype=np.int64)
            self.reach = w.cfg.collision_radius + 0.02
            r = int(math.ceil((self.reach + VOXEL * math.sqrt(3) / 2) / VOXEL))
            o = np.stack(np.meshgrid(*[np.arange(-r, r + 1)] * 3, indexing="ij"), -1).reshape(-1, 3)
            self.offsets = o[np.linalg.norm(o * VOXEL, axis=1) <= self.reach + VOXEL * math.sqrt(3) / 2]
            fovy = float(w.model.cam_fovy[self.cams[0]])
            if self.head is None and not self.grid:
                self.pix_v, self.pix_u, self.rays = camera_rays(w.cfg.image_size, fovy, self.stride)
            else:
                _, _, self.rays = camera_rays(self.grid or self.head[2], fovy, 1)
        self.seen[np.asarray(env_ids)] = 0  # the decision that follows adds what the cameras show (__call__)
        return env.observation()

    def _add(self, image) -> None:
        """Add what every active drone's camera shows now to its environment's map."""
        w = self.env.world
        act = np.asarray(w.active)  # [E, N]
        E, N = act.shape
        if self.grid:
            depth = coarse_depth(w.render(depth=True)["depth"], self.grid) * DEPTH_MAX  # [E, N, G * G], the head's labels
        elif self.head is None:
            depth = w.render(depth=True)["depth"][:, :, self.pix_v, self.pix_u]  # [E, N, R] metres along the axis
        else:
            with torch.no_grad():
                image = np.asarray(image)
                img = torch.as_tensor(image.reshape(E * N, *image.shape[-3:]))
                depth = self.head[1](self.head[0](img))[:, HEAD_LABELS:].numpy().reshape(E, N, -1) * DEPTH_MAX
        pos = np.stack([[w.datas[e].cam_xpos[c] for c in self.cams] for e in range(E)])  # [E, N, 3]
        rot = np.stack([[w.datas[e].cam_xmat[c].reshape(3, 3) for c in self.cams] for e in range(E)])  # [E, N, 3, 3]
        pts = pos[:, :, None] + np.einsum("enij,rj->enri", rot, self.rays) * depth[..., None]  # [E, N, R, 3]
        dist = depth * np.linalg.norm(self.rays, axis=1)
        drones = np.asarray(w.drone_pos).reshape(E, 1, 1, N, 3)  # the team's own poses are known: not surfaces
        off_team = (np.linalg.norm(pts[:, :, :, None] - drones, axis=-1) > TEAMMATE).all(-1)
        # a grid's depth is clipped at DEPTH_MAX: a cell at the clip saw nothing nearer, not a surface there
        keep = act[:, :, None] & (depth > 0) & (depth < DEPTH_MAX - 1e-3) & (dist <= self.range) & off_team
        e_idx = np.broadcast_to(np.arange(E)[:, None, None], keep.shape)[keep]
        ijk = np.floor((pts[keep] - self.lo) / VOXEL).astype(np.int64)
        inside = ((ijk >= 0) & (ijk < self.shape)).all(1)
        flat = np.ravel_multi_index((e_idx[inside], *ijk[inside].T), self.seen.shape)
        self.seen.ravel()[flat] = np.minimum(self.seen.ravel()[flat], 254) + 1  # one count per voxel per decision, at most 255

    def _blocked(self, p: np.ndarray) -> np.ndarray:
        """``p`` [E, N, 3] -> [E, N]: within reach of a seen surface or of the room's box."""
        E, N, _ = p.shape
        out_of_box = ((p - self.lo < self.reach) | (self.lo + self.size - p < self.reach)).any(-1)
        ijk = np.floor((p - self.lo) / VOXEL).astype(np.int64)[:, :, None] + self.offsets  # [E, N, O, 3]
        ijk = np.clip(ijk, 0, self.shape - 1)
        e = np.broadcast_to(np.arange(E)[:, None, None], ijk.shape[:3])
        return out_of_box | (self.seen[e, ijk[..., 0], ijk[..., 1], ijk[..., 2]] >= self.hits).any(-1)

    def __call__(self, image, vector, memory):
        self._add(image)
        return super().__call__(image, vector, memory)

    def cut(self, act: np.ndarray, image=None) -> np.ndarray:
        """``act`` [B, 4] (normalised, body frame) with the shield's cuts."""
        E, N = np.asarray(self.env.world.active).shape
        return cut_where_blocked(act, self.env.world, self.ahead, lambda p: self._blocked(p.reshape(E, N, 3)).ravel())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("model")
    ap.add_argument("--ahead", type=float, default=0.3)
    ap.add_argument("--range", type=float, default=3.0)
    ap.add_argument("--stride", type=int, default=4)
    ap.add_argument("--head")
    ap.add_argument("--grid", type=int, default=0)
    ap.add_argument("--hits", type=int, default=1, help="decisions whose rays must end in a voxel before it counts")
    ap.add_argument("--shielded-only", action="store_true", help="skip the unshielded run (its rows are crashes.py's)")
    episode_options(ap)
    a = ap.parse_args()
    if not 0.01 <= a.ahead <= 2.0:
        ap.error(f"--ahead {a.ahead}: expected seconds in [0.01, 2]")
    if not 0.2 <= a.range <= DEPTH_MAX:
        ap.error(f"--range {a.range}: expected metres in [0.2, {DEPTH_MAX:g}]")
    if not 1 <= a.hits <= 255:
        ap.error(f"--hits {a.hits}: expected a count in [1, 255]")
    if a.stride < 1:
        ap.error(f"--stride {a.stride}: expected a positive number of pixels")
    if a.head and a.grid:
        ap.error("--head and --grid: give one (the grid's depth predicted, or rendered)")
    size = load_eval_policy(a.model, seed=a.seed).image_size
    if a.grid and (a.grid < 1 or size % a.grid):
        ap.error(f"--grid {a.grid}: expected a divisor of the model's image size {size}")
    head = load_depth_head(a.head, size) if a.head else None
    src = (f"the encoder's {head[2]} x {head[2]} depth grid" if head else
           f"the rendered depth's {a.grid} x {a.grid} grid" if a.grid else f"rendered depth, every {a.stride} px")
    with_and_without(a, lambda p: SeenMapShielded(p, a.ahead, a.range, a.stride, head, a.grid, a.hits),
                     f"seen-map shield: {a.ahead:g} s ahead, surfaces within {a.range:g} m from {src}"
                     + (f", seen in {a.hits} decisions" if a.hits > 1 else ""),
                     shielded_only=a.shielded_only)


if __name__ == "__main__":
    main()
