"""Pictures of the world and a scripted flight (the demo until trained models ship).

``render_room`` writes the bird's-eye view with the numbered hidden spots (like the paper's
Fig. 1) and every drone's camera at the requested resolutions. ``scripted_flight`` flies each
drone with a simple go-to controller (turn towards the target, fly forward, hold its height)
towards a target spawned in the sphere set B, and writes the trajectory and camera frames.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import cv2
import numpy as np

from acemsl.config import SimConfig

__all__ = ["render_room", "scripted_flight", "goto_command"]


def _save(path: Path, rgb: np.ndarray) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR)):
        raise OSError(f"cannot write {path}")
    return path


def render_room(room: str, out: str | Path, sizes=(224, 64), n_drones: int = 2, seed: int = 0, hidden: bool = False) -> list[Path]:
    """Bird's-eye view with hidden spots numbered, and each drone's camera image per size."""
    from acemsl.sim import World
    from acemsl.sim.topview import TopView

    out = Path(out)
    tag = room.replace(" ", "")
    written = []
    for size in sizes:
        world = World(SimConfig(room=room, n_envs=1, n_drones=n_drones, image_size=size, light_intensity=(1.0, 1.0)), seed=seed)
        world.reset(hidden=hidden)
        if size == sizes[0]:
            top = TopView(world)
            written.append(_save(out / f"room_{tag}_top.png", top.render(0)))
            top.close()
        rgb = world.render()["rgb"][0]
        big = [cv2.resize(im, (224, 224), interpolation=cv2.INTER_NEAREST) for im in rgb]
        written.append(_save(out / f"room_{tag}_cameras_{size}.png", np.concatenate(big, 1)))
        world.close()
    return written


def goto_command(pos: np.ndarray, yaw: np.ndarray, goal: np.ndarray, speed: float = 0.6) -> np.ndarray:
    """Yaw-frame velocity command ``[..., 4]`` that turns towards ``goal`` and flies to it."""
    d = goal - pos
    bearing = np.arctan2(d[..., 1], d[..., 0])
    err = (bearing - yaw + math.pi) % (2 * math.pi) - math.pi
    dist = np.linalg.norm(d[..., :2], axis=-1)
    fwd = np.where(np.abs(err) < 0.5, np.minimum(speed, dist), 0.0)
    vz = np.clip(1.5 * d[..., 2], -0.5, 0.5)
    return np.stack([fwd, np.zeros_like(fwd), vz, np.clip(2.0 * err, -1.5, 1.5)], -1)


def scripted_flight(out: str | Path, room: str = "5x5x3", n_drones: int = 2, image_size: int = 224, seed: int = 0,
                    max_steps: int = 300, reach_distance: float = 0.5, dynamics: str = "velocity") -> dict:
    """Fly every drone towards the target in B; write the top view with trajectories and frames."""
    from acemsl.sim import World
    from acemsl.sim.topview import TopView

    out = Path(out)
    cfg = SimConfig(room=room, n_envs=1, n_drones=n_drones, image_size=image_size, dynamics=dynamics)
    world = World(cfg, seed=seed)
    world.reset(hidden=False)
    goal = world.target_pos[0]
    traj = [[world.drone_pos[0, n].copy()] for n in range(n_drones)]
    frames = []
    t0 = time.perf_counter()
    reached_step, crashed = None, []
    for step in range(max_steps):
        pos = world.drone_pos[0]
        # drones keep 0.6 m of lateral spacing so that they do not fly into each other
        offsets = (np.arange(n_drones) - (n_drones - 1) / 2)[:, None] * np.array([0.0, 0.6, 0.0])
        cmd = goto_command(pos, world.dynamics.yaw[0], goal + offsets)
        rep = world.step(cmd[None])
        for n in range(n_drones):
            if world.active[0, n]:
                traj[n].append(world.drone_pos[0, n].copy())
        crashed += [(step, n, world.category_name(rep.contact_category[0, n])) for n in np.flatnonzero(rep.collided[0])]
        if step % 10 == 0:
            frames.append(world.render()["rgb"][0])
        dist = np.linalg.norm(world.drone_pos[0] - goal, axis=-1)
        if np.any(dist[world.active[0]] <= reach_distance):
            reached_step = step + 1
            frames.append(world.render()["rgb"][0])
            break
        if not world.active[0].any():
            break
    wall = time.perf_counter() - t0
    top = TopView(world)
    _save(out / "flight_top.png", top.render(0, trajectories=traj))
    top.close()
    rows = [np.concatenate(list(f), 1) for f in frames[-8:]]
    _save(out / "flight_frames.png", np.concatenate(rows, 0))
    world.close()
    return {
        "reached": reached_step is not None,
        "steps": reached_step or max_steps,
        "seconds": (reached_step or max_steps) * cfg.decision_dt,
        "crashes": crashed,
        "target": goal.round(3).tolist(),
        "wall_s": wall,
    }
