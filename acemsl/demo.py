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


def render_room(room: str, out: str | Path, sizes=(224, 64), n_drones: int = 2, seed: int = 0, hidden: bool = False,
                layout_seed: int = 0) -> list[Path]:
    """Bird's-eye view with hidden spots numbered, and each drone's camera image per size, in the
    furniture layout ``layout_seed`` (files ``room_<room>[_layout<K>]_*.png``, K where it is not 0)."""
    from acemsl.sim import World
    from acemsl.sim.topview import TopView

    out = Path(out)
    tag = room.replace(" ", "") + (f"_layout{layout_seed}" if layout_seed else "")
    written = []
    for size in sizes:
        world = World(SimConfig(room=room, n_envs=1, n_drones=n_drones, image_size=size, light_intensity=(1.0, 1.0),
                                layout_seed=layout_seed), seed=seed)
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


# ---------------------------------------------------------------------------------------------
# Flying trained models (shipped in acemsl/models/ or given on the command line)

MODELS_DIR = Path(__file__).parent / "models"


def shipped_models() -> dict[int, Path]:
    """Shipped ONNX models by swarm size they were trained for: ``{1: path, 2: path}`` (those present)."""
    import json

    out = {}
    for card in sorted(MODELS_DIR.glob("*.json")):
        meta = json.loads(card.read_text())
        onnx_path = MODELS_DIR / meta["file"]
        if onnx_path.exists():
            out[int(meta["drones"])] = onnx_path
    return out


def _outcome(ep: dict) -> str:
    """``success, TTR 26 steps (2.6 s)`` or ``failure (crashed) after 67 steps`` for an episode summary."""
    if ep["success"]:
        return f"success, TTR {ep['ttr_steps']} steps ({ep['ttr_seconds']:.1f} s)"
    why = {"all_crashed": "crashed", "timeout": "time limit"}.get(ep["end"], ep["end"])
    return f"failure ({why}) after {ep['length']} steps"


def model_flight(model, out: str | Path, n_drones: int = 1, episodes: int = 8, epsilon: float = 0.3, seed: int = 0,
                 room: str = "5x5x3", t_max: int = 1000, video: bool = True, tag: str | None = None,
                 min_hidden: int = 1, hold: int = 15, quiet: bool = False, layout_seed: int = 0) -> dict:
    """Fly ``episodes`` episodes (one per environment, batched) of an ONNX or checkpoint policy.

    The targets are drawn at task difficulty ``epsilon``; where fewer than ``min_hidden`` of them are
    hidden, the last episodes with a target in plain view are drawn again with the target hidden
    (``redrawn_hidden``, and said in what it prints). Writes ``{tag}_flight.mp4`` (every episode, one
    after another: every drone's camera beside a bird's-eye view with trajectories, captioned with the
    episode number, whether the target is in plain view or hidden, the decision step and, on the last
    frame, held ``hold`` frames, the outcome) and ``{tag}_trajectories.png`` (trajectories of up to six
    successful episodes, each with its target); prints one line per episode unless ``quiet``, and
    returns SR/TTR figures, ``episode_list`` (one entry per episode, in order) and ``targets``.
    ``layout_seed``: the room's furniture layout (0: the base room; from
    :data:`acemsl.generalisation.FIRST_HELD_OUT` on, layouts no training draws).
    """
    import mujoco

    from acemsl.config import EnvConfig, validate
    from acemsl.env.cts import CTSVecEnv
    import torch

    from acemsl.evaluate import load_eval_policy, wilson_interval
    from acemsl.sim.topview import TopView
    from acemsl.video import with_caption

    out = Path(out)
    tag = tag or f"{n_drones}drone"
    policy = load_eval_policy(model, seed=seed)
    torch.manual_seed(seed)  # a checkpoint's policy samples from torch's generator (an ONNX file's are seeded inside it)
    v = policy.vector_size
    cfg = validate(EnvConfig, {"sim": {"room": room, "n_envs": episodes, "n_drones": n_drones, "image_size": policy.image_size,
                                       "layout_seed": layout_seed},
                               "t_max": t_max, "epsilon": epsilon, "autoreset": False,
                               "observation": "full" if v else "visual", "teammate_obs": v != 14})
    env = CTSVecEnv(cfg, seed=seed)
    obs, _ = env.reset(seed=seed)
    E, N = episodes, n_drones
    drawn_hidden = int(env.hidden.sum())
    plain, need = np.flatnonzero(~env.hidden), min(min_hidden, E) - drawn_hidden
    redrawn = plain[len(plain) - need:].tolist() if need > 0 else []
    if redrawn:  # r_seed <= 1 always: at epsilon 1 the target goes to the hidden set C
        env.set_epsilon(1.0, redrawn)
        obs = env.reset_envs(redrawn)
        env.set_epsilon(epsilon, redrawn)
    hidden = env.hidden.copy()
    memory = policy.initial_memory(E * N)
    world = env.world
    traj = [[[world.drone_pos[e, n].copy()] for n in range(N)] for e in range(E)]
    targets = world.target_pos.copy()
    results: dict[int, dict] = {}
    # per episode and decision step: cameras, MuJoCo positions and trajectory lengths, to draw the video from
    shots: list[list[tuple]] = [[] for _ in range(E)]

    def shoot(e: int, images: np.ndarray) -> None:
        shots[e].append((images.copy(), world.datas[e].qpos.copy(), [len(t) for t in traj[e]]))

    t0 = time.perf_counter()
    if video:
        for e in range(E):
            shoot(e, obs["image"][e])
    while len(results) < E:
        image = obs["image"].reshape(E * N, *obs["image"].shape[2:])
        vector = obs["vector"].reshape(E * N, -1) if "vector" in obs else None
        act, memory = policy(image, vector, memory)
        obs, _, _, _, info = env.step(act.reshape(E, N, 4))
        for e in range(E):
            if e not in results:
                for n in range(N):
                    if world.active[e, n]:
                        traj[e][n].append(world.drone_pos[e, n].copy())
        ended = {ep["env"]: ep for ep in info["episodes"] if ep["env"] not in results}
        if video:
            for e in range(E):
                if e in ended:
                    shoot(e, info["final_obs"]["image"][e])
                elif e not in results:
                    shoot(e, obs["image"][e])
        results.update(ended)
    top = TopView(world, pixels_per_metre=60 if max(world.layout.size) <= 6 else 40)
    succ = [e for e in range(E) if results[e]["success"]]
    # trajectories of up to six successful episodes on one bird's-eye view (targets marked)
    img = top.render(0, trajectories=None, annotate=True, show_drones=False)
    palette = [(230, 25, 75), (60, 180, 75), (0, 130, 200), (245, 130, 48), (145, 30, 180), (70, 240, 240)]
    for k, e in enumerate(succ[:6]):
        col = palette[k % len(palette)]
        for n in range(N):
            pts = top.to_pixels(np.asarray(traj[e][n])[:, :2]).round().astype(np.int32)
            cv2.polylines(img, [pts.reshape(-1, 1, 2)], False, col, 2, cv2.LINE_AA)
        tp = top.to_pixels(targets[e, :2]).round().astype(int)
        cv2.rectangle(img, (int(tp[0]) - 6, int(tp[1]) - 6), (int(tp[0]) + 6, int(tp[1]) + 6), col, -1)
    _save(out / f"{tag}_trajectories.png", img)
    frames = [0] * E
    swarm = f"{N} drone{'s' if N > 1 else ''}"
    if video:
        # every episode, one after another: the world's MuJoCo data is set back to each recorded step
        from acemsl.video import Mp4Writer

        with Mp4Writer(out / f"{tag}_flight.mp4", fps=10) as writer:
            for e in range(E):
                head = f"{swarm}, episode {e + 1}/{E}: target {'hidden' if hidden[e] else 'in plain view'}"
                d, paths = world.datas[e], [np.asarray(t) for t in traj[e]]
                for step, (images, qpos, lengths) in enumerate(shots[e]):
                    d.qpos[:] = qpos
                    mujoco.mj_kinematics(world.models[e], d)
                    cams = [cv2.resize(np.ascontiguousarray(im.transpose(1, 2, 0)), (240, 240), interpolation=cv2.INTER_NEAREST) for im in images]
                    view = top.render(e, trajectories=[p[:k] for p, k in zip(paths, lengths)], annotate=False)
                    h = view.shape[0]
                    cam_col = np.concatenate(cams, 0) if len(cams) > 1 else cams[0]
                    canvas = np.zeros((max(h, cam_col.shape[0]), cam_col.shape[1] + view.shape[1], 3), np.uint8)
                    canvas[: cam_col.shape[0], : cam_col.shape[1]] = cam_col
                    canvas[: h, cam_col.shape[1]:] = view
                    last = step == len(shots[e]) - 1
                    if not last:
                        canvas = with_caption(canvas, [head, f"step {step}"])
                    else:  # the outcome, held for a moment
                        colour = (90, 230, 90) if results[e]["success"] else (250, 90, 90)
                        canvas = with_caption(canvas, [head, _outcome(results[e])], [(255, 255, 255), colour])
                    for _ in range(1 + hold * last):
                        writer.write(canvas)
                        frames[e] += 1
    wall = time.perf_counter() - t0
    top.close()
    env.close()
    episode_list = [{"episode": e + 1, "hidden": bool(hidden[e]), "redrawn_hidden": e in redrawn,
                     "success": bool(results[e]["success"]), "end": results[e]["end"], "length": results[e]["length"],
                     "ttr_steps": results[e]["ttr_steps"], "outcome": _outcome(results[e]), "video_frames": frames[e]}
                    for e in range(E)]
    if not quiet:
        rule = f", at least {min(min_hidden, E)} of {E} hidden (the last ones drawn again hidden where fewer are)" if min_hidden > 0 else ""
        again = f"; episode(s) {', '.join(str(e + 1) for e in redrawn)} drawn again hidden" if redrawn else ""
        print(f"  {swarm}: targets drawn at epsilon {epsilon}{rule}: {drawn_hidden} of {E} drawn hidden{again}")
        for row in episode_list:
            where = ("hidden (drawn again)" if row["redrawn_hidden"] else "hidden") if row["hidden"] else "in plain view"
            print(f"    episode {row['episode']}/{E}, target {where}: {row['outcome']}")
    ttr = [results[e]["ttr_steps"] for e in succ]
    lo, hi = wilson_interval(len(succ), E)
    return {
        "episodes": E, "successes": len(succ), "sr": 100.0 * len(succ) / E, "sr_ci": (100 * lo, 100 * hi),
        "ttr_steps": (float(np.mean(ttr)), float(np.std(ttr))) if ttr else None,
        "ttr_seconds": (float(np.mean(ttr)) * cfg.sim.decision_dt, float(np.std(ttr)) * cfg.sim.decision_dt) if ttr else None,
        "wall_s": wall, "video": str(out / f"{tag}_flight.mp4") if video else None,
        "png": str(out / f"{tag}_trajectories.png"),
        "episode_list": episode_list, "redrawn_hidden": [e + 1 for e in redrawn],
        "layout_seed": layout_seed, "targets": targets.tolist(),
        "video_frames": sum(frames),
    }
