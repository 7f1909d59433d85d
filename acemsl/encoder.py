"""A pretrained image encoder (an extension, not in the paper): ML-Agents' ``nature_cnn`` trained
by supervision from the simulator to see where the target is, for PPO's fast path.

``acemsl pretrain-encoder --out FILE`` renders camera images at random free poses of the room
(one drone per environment; targets drawn as the environment draws them, hidden with probability
``epsilon``; a share ``face`` of the poses turned toward the target, a share ``near`` of them
0.5-2 m from it), labels each frame from the simulator (target in view: at least ``min_pixels``
target pixels in the segmentation; where in view, the target's direction in the camera frame,
left and up, and its distance / 5 m: :meth:`acemsl.env.cts.CTSVecEnv.target_label`), and trains a
fresh :class:`~acemsl.nn.NatureCNN` with a linear head on the first 80 % of the scenes (Adam,
half of every batch mirrored left-right with "left" negated). With ``depth_grid`` G > 0 the head
also learns the frame's depth on a G x G grid (:func:`coarse_depth`: the nearest surface in each
cell, clipped at :data:`DEPTH_MAX` m), so that the features see the furniture as well as the
target. It reports, on the held-out 20 %: the balanced accuracy of "in view" (0.5 = chance), R^2
of left / up / distance on the frames in view (0 = no better than the mean, 1 = exact), and with
a depth grid the R^2 of its cells. The file is what ``net.encoder.init`` reads;
with ``net.encoder.freeze=true`` PPO encodes every frame once and trains on the features.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from acemsl.config import ConfigError, EnvConfig, SimConfig
from acemsl.nn import NatureCNN

__all__ = ["render_dataset", "train_encoder", "pretrain_encoder", "EncoderReport", "LABELS", "r_squared",
           "balanced_accuracy", "coarse_depth", "DEPTH_MAX"]

LABELS = ("left", "up", "distance")
#: metres: the depth grid's cells are clipped here and divided by it (labels in [0, 1])
DEPTH_MAX = 3.0
FACE_HALF_ANGLE = np.deg2rad(40.0)


def free_poses(world, rng: np.random.Generator, k: int) -> np.ndarray:
    """``k`` positions ``[k, 3]`` uniform in the free space of the room (0.3-2.6 m up)."""
    sx, sy, sz = world.layout.size
    out = np.zeros((0, 3))
    while len(out) < k:
        cand = rng.uniform([-sx / 2, -sy / 2, 0.3], [sx / 2, sy / 2, min(2.6, sz - 0.3)], size=(8 * k, 3))
        out = np.concatenate([out, cand[~world.near_static(cand)]])
    return out[:k]


def near_poses(world, rng: np.random.Generator, free: np.ndarray, tries: int = 64) -> np.ndarray:
    """For each environment, a free position 0.5-2 m (horizontally) from its target, from 0.2 m below
    to 0.8 m above it (0.3-2.6 m up); ``free [E, 3]`` where no such draw is free."""
    t = np.asarray(world.target_pos)
    d = rng.uniform(0.5, 2.0, (len(t), tries))
    a = rng.uniform(-np.pi, np.pi, (len(t), tries))
    z = np.clip(t[:, None, 2] + rng.uniform(-0.2, 0.8, (len(t), tries)), 0.3, min(2.6, world.layout.size[2] - 0.3))
    cand = np.stack([t[:, None, 0] + d * np.cos(a), t[:, None, 1] + d * np.sin(a), z], -1)
    ok = ~world.near_static(cand)
    first = ok.argmax(1)
    return np.where(ok.any(1)[:, None], cand[np.arange(len(t)), first], free)


def _check_depth_grid(grid: int, h: int, w: int) -> None:
    if grid < 1 or h % grid or w % grid:
        raise ConfigError(f"depth grid (--depth-grid): {grid} must divide the image size {h}x{w}")


def coarse_depth(depth: np.ndarray, grid: int) -> np.ndarray:
    """``[..., H, W]`` metres -> ``[..., grid * grid]`` in [0, 1]: the nearest surface in each cell of
    a ``grid`` x ``grid`` split of the frame (row-major, top row first), clipped at
    :data:`DEPTH_MAX` m and divided by it. H and W must be multiples of ``grid``."""
    *lead, h, w = depth.shape
    _check_depth_grid(grid, h, w)
    cells = depth.reshape(*lead, grid, h // grid, grid, w // grid).min(axis=(-3, -1))
    return (np.clip(cells, 0.0, DEPTH_MAX) / DEPTH_MAX).reshape(*lead, grid * grid).astype(np.float32)


def render_dataset(frames: int, size: int, epsilon: float, seed: int, envs: int = 16, face: float = 0.5,
                   near: float = 0.0, room: str = "5x5x3", layout_seed: int = 0, randomise: dict | None = None,
                   depth_grid: int = 0):
    """-> images [M, 3, S, S] uint8, the target's pixels in the segmentation [M], their centroid
    [M, 2] (column, row in [-1, 1]; 0 where none), labels [M, 4] (the camera-frame unit direction:
    forward, left, up; distance / 5 m), scene [M] (frames of one scene share the targets), hidden
    [M] (the target is on a spot of C), depth [M, G * G] (:func:`coarse_depth` of the frame with
    ``depth_grid`` G; [M, 0] with none). A share ``near`` of the poses is 0.5-2 m from the target
    (:func:`near_poses`), the others anywhere free; ``face`` of all of them turn toward it.
    ``randomise``: a ``SimConfig.randomise`` (the room's appearance, the camera's effects on the
    frames; still poses: no motion blur)."""
    if depth_grid:
        _check_depth_grid(depth_grid, size, size)
    from acemsl.env.cts import CTSVecEnv

    cfg = EnvConfig(epsilon=epsilon, sim=SimConfig(n_envs=envs, n_drones=1, image_size=size, room=room,
                                                   layout_seed=layout_seed, randomise=randomise or {}))
    env = CTSVecEnv(cfg, seed=seed)
    env.reset(seed=seed)
    w, rng = env.world, np.random.default_rng(seed)
    tg = w.index.target_geom
    images, pixels, centroid, labels, scene, hidden, depth = [], [], [], [], [], [], []
    axis = (np.arange(size) - (size - 1) / 2) / (size / 2)
    batches = -(-frames // envs)
    for b in range(batches):
        if b % 4 == 0:  # a new target per environment every 4 batches of poses
            env.reset_envs(np.arange(envs))
        pos = free_poses(w, rng, envs)
        pos = np.where((rng.random(envs) < near)[:, None], near_poses(w, rng, pos), pos)
        to_target = np.asarray(w.target_pos) - pos
        toward = np.arctan2(to_target[:, 1], to_target[:, 0]) + rng.uniform(-FACE_HALF_ANGLE, FACE_HALF_ANGLE, envs)
        yaw = np.where(rng.random(envs) < face, toward, rng.uniform(-np.pi, np.pi, envs))
        w.place_drones(pos[:, None], yaw[:, None])
        views = w.render(segmentation=True, depth=bool(depth_grid), channels_first=True)
        images.append(env._frames(views["rgb"], np.arange(envs))[:, 0])  # as the policy would see them
        mask = views["segmentation"][:, 0] == tg
        n = mask.sum((1, 2))
        pixels.append(n)
        centroid.append(np.stack([(mask.sum(1) * axis).sum(1), (mask.sum(2) * axis).sum(1)], 1) / np.maximum(n, 1)[:, None])
        labels.append(env.target_label()[:, 0])
        scene.append(np.full(envs, b // 4))
        hidden.append(np.asarray(w.target_spot) > 0)
        depth.append(coarse_depth(views["depth"][:, 0], depth_grid) if depth_grid else np.zeros((envs, 0), np.float32))
    env.close()
    cat = np.concatenate
    return tuple(cat(x)[:frames] for x in (images, pixels, centroid, labels, scene, hidden, depth))


def balanced_accuracy(pred: np.ndarray, truth: np.ndarray) -> float:
    """Mean of the true-positive and true-negative rates (0.5 = chance)."""
    return 0.5 * (float((pred[truth]).mean()) + float((~pred[~truth]).mean()))


def r_squared(pred: np.ndarray, label: np.ndarray) -> np.ndarray:
    """Coefficient of determination per column: 1 = exact, 0 = no better than the labels' mean."""
    return 1.0 - ((pred - label) ** 2).mean(0) / np.maximum(label.var(0), 1e-12)


def train_encoder(images, seen, labels, fit, size: int, epochs: int, seed: int, batch: int = 128, depth=None,
                  checkpoint=None, log=None):
    """A new NatureCNN + linear head (in view logit, 3 labels, then the ``depth`` grid's cells if
    given: [M, G * G]), trained on the ``fit`` frames. Half of every batch is mirrored left-right,
    with the label "left" negated and the depth grid's columns reversed (twice the data). Losses:
    binary cross-entropy of "in view", squared error of the 3 labels on the frames in view, and
    the squared error of the depth cells (summed over the cells) on every frame. ``checkpoint``: a
    file written after every epoch (weights, optimiser, random state) that a later call with the same
    data resumes from, with the same result as an uninterrupted one."""
    torch.manual_seed(seed)
    enc = NatureCNN(size)
    g = 0 if depth is None else int(round(np.sqrt(depth.shape[1])))
    head = nn.Linear(512, 1 + labels.shape[1] + g * g)
    opt = torch.optim.Adam([*enc.parameters(), *head.parameters()], lr=3e-4)
    x, s, y = torch.from_numpy(images[fit]), torch.from_numpy(seen[fit]).float(), torch.from_numpy(labels[fit])
    dep = None if not g else torch.from_numpy(np.asarray(depth, np.float32)[fit])
    k = 1 + labels.shape[1]
    if g:  # the depth cells start at their mean over the frames fitted
        with torch.no_grad():
            head.bias[k:] = dep.mean(0)
    gen = torch.Generator().manual_seed(seed)
    start = 0
    if checkpoint is not None and Path(checkpoint).exists():
        from acemsl.checkpoint import load_weights_file

        state = load_weights_file(checkpoint, "an encoder's training checkpoint (acemsl pretrain-encoder)")
        enc.load_state_dict(state["enc"])
        head.load_state_dict(state["head"])
        opt.load_state_dict(state["opt"])
        gen.set_state(state["gen"])
        start = int(state["epoch"])
        if log:
            log(f"resumed after epoch {start} of {epochs}")
    for epoch in range(start, epochs):
        for idx in torch.randperm(len(x), generator=gen).split(batch):
            img, lab = x[idx].clone(), y[idx].clone()
            flip = torch.rand(len(idx), generator=gen) < 0.5
            img[flip] = img[flip].flip(-1)
            lab[flip, 0] = -lab[flip, 0]
            out = head(enc(img))
            m = s[idx]
            loss = nn.functional.binary_cross_entropy_with_logits(out[:, 0], m)
            loss = loss + (((out[:, 1:k] - lab) ** 2).sum(1) * m).sum() / m.sum().clamp(min=1.0)
            if g:
                d = dep[idx].view(-1, g, g).clone()
                d[flip] = d[flip].flip(-1)
                loss = loss + ((out[:, k:] - d.view(-1, g * g)) ** 2).sum(1).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
        if checkpoint is not None:
            from acemsl.checkpoint import save_checkpoint

            save_checkpoint(Path(checkpoint), {"enc": enc.state_dict(), "head": head.state_dict(),
                                               "opt": opt.state_dict(), "gen": gen.get_state(), "epoch": epoch + 1})
            if log:
                log(f"epoch {epoch + 1} of {epochs}")
    return enc.eval(), head.eval()


@dataclass
class EncoderReport:
    """Held-out figures of a pretrained encoder (the last 20 % of the scenes)."""

    frames: int
    test_frames: int
    test_in_view: int
    in_view_balanced_accuracy: float
    r2: dict[str, float]  # left, up, distance on the held-out frames in view
    hidden_in_view_balanced_accuracy: float
    render_s: float
    train_s: float
    depth_grid: int = 0
    depth_r2: float | None = None  # R^2 of the depth grid's cells on the held-out frames (pooled)

    def lines(self) -> list[str]:
        r2 = " ".join(f"{k} {v:+.2f}" for k, v in self.r2.items())
        out = [f"{self.frames} frames (rendered in {self.render_s:.0f} s), trained in {self.train_s:.0f} s",
               f"held out: {self.test_frames} frames, {self.test_in_view} with the target in view",
               f"in view: balanced accuracy {self.in_view_balanced_accuracy:.2f} (hidden targets: "
               f"{self.hidden_in_view_balanced_accuracy:.2f}); R^2 on frames in view: {r2}"]
        if self.depth_grid:
            out.append(f"depth on a {self.depth_grid}x{self.depth_grid} grid: R^2 {self.depth_r2:+.2f} (held-out frames)")
        return out


def pretrain_encoder(size: int = 64, frames: int = 64000, epochs: int = 20, seed: int = 1, epsilon: float = 0.5,
                     face: float = 0.8, near: float = 0.0, min_pixels: int = 6, room: str = "5x5x3",
                     layout_seeds: tuple[int, ...] = (0,), log=print, randomise: dict | None = None,
                     depth_grid: int = 0, work_dir=None) -> tuple[NatureCNN, EncoderReport]:
    """Render, label and train (see the module docstring); ``frames`` split evenly over ``layout_seeds``;
    ``randomise``: see :func:`render_dataset`; ``depth_grid``: G > 0 adds the G x G depth labels.
    ``work_dir``: keeps each layout's rendered frames and a checkpoint per epoch, so that a call
    with the same arguments after an interruption goes on where it stopped (a folder written for
    other arguments is refused)."""
    if depth_grid:
        _check_depth_grid(depth_grid, size, size)  # refused before any rendering
    if frames < 160 * len(layout_seeds):
        raise ConfigError(f"frames (--frames): at least 160 per furniture layout (10 batches of 16 poses), "
                          f"{160 * len(layout_seeds)} for {len(layout_seeds)} layout(s); got {frames}")
    t0 = time.time()
    work = None if work_dir is None else Path(work_dir)
    if work is not None:
        import json

        args = json.dumps({"size": size, "frames": frames, "epochs": epochs, "seed": seed, "epsilon": epsilon,
                           "face": face, "near": near, "min_pixels": min_pixels, "room": room,
                           "layout_seeds": list(layout_seeds), "randomise": randomise, "depth_grid": depth_grid},
                          sort_keys=True)
        work.mkdir(parents=True, exist_ok=True)
        stamp = work / "arguments.json"
        if stamp.exists() and stamp.read_text() != args:
            raise ConfigError(f"{work}: holds the work of a pretraining with other arguments ({stamp}); "
                              f"give another folder or remove it")
        stamp.write_text(args)
    parts = []
    for i, ls in enumerate(layout_seeds):
        n = frames // len(layout_seeds) + (1 if i < frames % len(layout_seeds) else 0)
        kept = None if work is None else work / f"frames_{i:03d}.npz"
        if kept is not None and kept.exists():
            with np.load(kept) as z:
                parts.append(tuple(z[f"a{j}"] for j in range(7)))
            continue
        parts.append(render_dataset(n, size, epsilon, seed + 1000 * i, face=face, near=near, room=room, layout_seed=ls,
                                    randomise=randomise, depth_grid=depth_grid))
        if kept is not None:
            from acemsl.checkpoint import atomic_write

            atomic_write(kept, lambda f, p=parts[-1]: np.savez(f, **{f"a{j}": a for j, a in enumerate(p)}))
        log(f"rendered {n} frames of layout {ls} ({time.time() - t0:.0f} s)")
    scene_offset, scenes = 0, []
    for p in parts:  # scenes numbered across layouts; the held-out 20 % are the last of each layout
        scenes.append(p[4] + scene_offset)
        scene_offset += int(p[4].max()) + 1
    images, pixels, _, labels, _, hidden, depth = (np.concatenate([p[k] for p in parts]) for k in range(7))
    test = np.concatenate([p[4] >= np.quantile(p[4], 0.8) for p in parts])
    render_s = time.time() - t0
    seen = pixels >= min_pixels
    labels = labels[:, 1:]  # left, up, distance: "forward" is nearly 1 wherever the target is in view
    fit = ~test
    t1 = time.time()
    enc, head = train_encoder(images, seen, labels.astype(np.float32), fit, size, epochs, seed,
                              depth=depth if depth_grid else None,
                              checkpoint=None if work is None else work / "training.pt", log=log)
    with torch.no_grad():
        out = torch.cat([head(enc(torch.from_numpy(images[i:i + 512]))) for i in range(0, len(images), 512)]).numpy()
    v = test & seen
    sel_h = test & hidden
    acc_h = balanced_accuracy(out[sel_h, 0] > 0, seen[sel_h]) if seen[sel_h].any() and (~seen[sel_h]).any() else float("nan")
    report = EncoderReport(
        frames=len(images), test_frames=int(test.sum()), test_in_view=int(v.sum()),
        in_view_balanced_accuracy=balanced_accuracy(out[test, 0] > 0, seen[test]),
        r2={k: float(x) for k, x in zip(LABELS, r_squared(out[v, 1:4], labels[v]))},
        hidden_in_view_balanced_accuracy=acc_h, render_s=render_s, train_s=time.time() - t1, depth_grid=depth_grid,
        depth_r2=float(r_squared(out[test, 4:].reshape(-1, 1), depth[test].reshape(-1, 1))[0]) if depth_grid else None)
    return enc, report
