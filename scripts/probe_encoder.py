"""Can the policy's CNN see where the target is? A supervised test of the image encoder.

Usage: .venv/bin/python scripts/probe_encoder.py [CHECKPOINT ...] [--encoder ENCODER.pt ...] [--size 64]
       [--frames 6000] [--epochs 15] [--epsilon 0.5] [--face 0.5] [--near 0] [--min-pixels 6] [--seed 0]
       [--save ENCODER.pt]

The reinforcement-learning probes (``probe_features.py``) found no target bearing in any policy's
memory. This script asks the question one level lower, without reinforcement learning: do the
camera images hold the target's bearing, and can the policy's image encoder extract it?

It renders FRAMES camera images at random free poses of the paper's 5x5x3 room, with targets
drawn as the environment draws them (hidden with probability ``--epsilon``). A share ``--face`` of
the poses (half by default) is turned toward the target (within +-40 degrees of yaw), the others
face anywhere. A share ``--near`` of the positions is 0.5-2 m from the target, at about its height
(none by default): most hidden spots are seen only from there. Labels, from the simulator: "in view" (at least MIN_PIXELS target pixels in the
segmentation image) and, where in view, the target's direction in the camera frame (left, up;
unit vector components) and its distance / 5 m (:meth:`acemsl.env.cts.CTSVecEnv.target_label`).

Readers, each fitted on the first 80 % of the scenes and scored on the rest:

* ``fresh CNN``: a new encoder of the policy's architecture (``NatureCNN``) with a linear head,
  trained by Adam for EPOCHS epochs (in view: cross entropy; direction and distance: MSE on the
  frames in view);
* every CHECKPOINT's frozen policy encoder, read by a ridge regression on its 512 outputs;
* as a reference, a linear fit on the centroid of the target's pixels (from the segmentation).

Prints the balanced accuracy of "in view" (0.5 = chance) and R^2 of left / up / distance on the
test frames in view (0 = no better than the mean, 1 = exact), and on those with at least 20 target
pixels (a clear view), then the same for the frames whose target is hidden. ``--encoder`` files are
probed as the checkpoints are. ``--epochs 0`` probes the checkpoints only. ``--save`` writes the fresh
encoder for ``--set net.encoder_init=ENCODER.pt`` (an extension: PPO starts from it).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import torch  # noqa: E402
from torch import nn  # noqa: E402

from acemsl.config import EnvConfig, SimConfig  # noqa: E402
from acemsl.env.cts import CTSVecEnv  # noqa: E402
from acemsl.evaluate import r_squared, ridge_fit, ridge_predict  # noqa: E402
from acemsl.export import load_policy_net  # noqa: E402
from acemsl.nn import NatureCNN  # noqa: E402

LABELS = ("left", "up", "distance")
FACE_HALF_ANGLE = np.deg2rad(40.0)
BIG_PIXELS = 20  # a target of at least this many pixels: a clear view, scored apart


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


def render_dataset(frames: int, size: int, epsilon: float, seed: int, envs: int = 16, face: float = 0.5,
                   near: float = 0.0):
    """-> images [M, 3, S, S] uint8, the target's pixels in the segmentation [M], their centroid
    [M, 2] (column, row in [-1, 1]; 0 where none), labels [M, 4] (the camera-frame unit direction:
    forward, left, up; distance / 5 m), scene [M] (frames of one scene share the targets), hidden
    [M] (the target is on a spot of C). A share ``near`` of the poses is 0.5-2 m from the target
    (:func:`near_poses`), the others anywhere free; ``face`` of all of them turn toward it."""
    cfg = EnvConfig(epsilon=epsilon, sim=SimConfig(n_envs=envs, n_drones=1, image_size=size))
    env = CTSVecEnv(cfg, seed=seed)
    env.reset(seed=seed)
    w, rng = env.world, np.random.default_rng(seed)
    tg = w.index.target_geom
    images, pixels, centroid, labels, scene, hidden = [], [], [], [], [], []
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
        views = w.render(segmentation=True, channels_first=True)
        images.append(views["rgb"][:, 0])
        mask = views["segmentation"][:, 0] == tg
        n = mask.sum((1, 2))
        pixels.append(n)
        centroid.append(np.stack([(mask.sum(1) * axis).sum(1), (mask.sum(2) * axis).sum(1)], 1) / np.maximum(n, 1)[:, None])
        labels.append(env.target_label()[:, 0])
        scene.append(np.full(envs, b // 4))
        hidden.append(np.asarray(w.target_spot) > 0)
    env.close()
    cat = np.concatenate
    return tuple(cat(x)[:frames] for x in (images, pixels, centroid, labels, scene, hidden))


def balanced_accuracy(pred: np.ndarray, truth: np.ndarray) -> float:
    return 0.5 * (float((pred[truth]).mean()) + float((~pred[~truth]).mean()))


def train_fresh(images, seen, labels, fit, size: int, epochs: int, seed: int, batch: int = 128):
    """A new NatureCNN + linear head (in view logit, 3 labels), trained on the ``fit`` frames. Half
    of every batch is mirrored left-right, with the label "left" negated (twice the data)."""
    torch.manual_seed(seed)
    enc = NatureCNN(size)
    head = nn.Linear(512, 1 + labels.shape[1])
    opt = torch.optim.Adam([*enc.parameters(), *head.parameters()], lr=3e-4)
    x, s, y = torch.from_numpy(images[fit]), torch.from_numpy(seen[fit]).float(), torch.from_numpy(labels[fit])
    gen = torch.Generator().manual_seed(seed)
    for _ in range(epochs):
        for idx in torch.randperm(len(x), generator=gen).split(batch):
            img, lab = x[idx].clone(), y[idx].clone()
            flip = torch.rand(len(idx), generator=gen) < 0.5
            img[flip] = img[flip].flip(-1)
            lab[flip, 0] = -lab[flip, 0]
            out = head(enc(img))
            m = s[idx]
            loss = nn.functional.binary_cross_entropy_with_logits(out[:, 0], m)
            loss = loss + (((out[:, 1:] - lab) ** 2).sum(1) * m).sum() / m.sum().clamp(min=1.0)
            opt.zero_grad()
            loss.backward()
            opt.step()
    return enc.eval(), head.eval()


@torch.no_grad()
def encode(enc, images, batch: int = 512) -> np.ndarray:
    return np.concatenate([enc(torch.from_numpy(images[i:i + batch])).numpy() for i in range(0, len(images), batch)])


def score(name: str, seen_pred, seen, lab_pred, labels, test, pixels, hidden, big: int = BIG_PIXELS) -> str:
    """Two lines: all test frames, and those whose target is hidden (on a spot of C)."""
    line = name
    for part, sel in (("", test), ("hidden targets: ", test & hidden)):
        acc = balanced_accuracy(seen_pred[sel], seen[sel]) if seen[sel].any() and (~seen[sel]).any() else float("nan")
        line += f"\n    {part}in view: balanced accuracy {acc:.2f}"
        for what, v in (("in view", sel & seen), (f">= {big} px", sel & seen & (pixels >= big))):
            r2 = r_squared(lab_pred[v], labels[v]) if v.sum() >= 2 else np.full(len(LABELS), np.nan)
            line += f"; R^2 on frames {what} ({v.sum()}): " + " ".join(f"{n} {x:+.2f}" for n, x in zip(LABELS, r2))
    return line


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="*", help="PPO checkpoints whose frozen policy encoders are probed")
    ap.add_argument("--size", type=int, default=64)
    ap.add_argument("--frames", type=int, default=6000)
    ap.add_argument("--epochs", type=int, default=15)
    ap.add_argument("--epsilon", type=float, default=0.5)
    ap.add_argument("--min-pixels", type=int, default=6)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--face", type=float, default=0.5, help="share of the poses turned toward the target")
    ap.add_argument("--near", type=float, default=0.0, help="share of the poses 0.5-2 m from the target")
    ap.add_argument("--encoder", nargs="*", default=[], metavar="ENCODER.pt",
                    help="encoder files (acemsl.train.save_encoder) probed as the checkpoints are")
    ap.add_argument("--save", metavar="PATH", help="write the fresh CNN for net.encoder_init (acemsl.train.save_encoder)")
    args = ap.parse_args(argv)
    for name in ("face", "near"):
        if not 0.0 <= getattr(args, name) <= 1.0:
            ap.error(f"--{name}: a share in [0, 1], got {getattr(args, name)}")
    if args.frames < 160:
        ap.error("--frames: at least 160 (10 batches of 16 poses; a scene is 4 batches)")
    t0 = time.time()
    images, pixels, centroid, labels, scene, hidden = render_dataset(args.frames, args.size, args.epsilon, args.seed,
                                                                     face=args.face, near=args.near)
    seen = pixels >= args.min_pixels
    labels = labels[:, 1:]  # left, up, distance: "forward" is nearly 1 wherever the target is in view
    fit = scene < np.quantile(scene, 0.8)
    test = ~fit
    print(f"# {len(images)} frames at {args.size}x{args.size} ({scene.max() + 1} scenes, eps {args.epsilon}), "
          f"in view (>= {args.min_pixels} px): {seen.mean():.0%}; fit on {fit.sum()}, scored on {test.sum()} "
          f"({(test & seen).sum()} in view, {(test & seen & hidden).sum()} of them hidden targets); rendered in {time.time() - t0:.0f} s", flush=True)
    # a reference, not an encoder: where the target's pixels are, read from the segmentation
    v_fit, v_test = fit & seen, test & seen
    pred = ridge_predict(ridge_fit(centroid[v_fit], labels[v_fit], 1e-6), centroid[v_test])
    print("the target's pixel centroid (from the segmentation), linear\n    R^2 on frames in view: " + " ".join(
        f"{n} {x:+.2f}" for n, x in zip(LABELS, r_squared(pred, labels[v_test]))), flush=True)
    encoders = [(f"{p} (frozen, ridge)", p, None) for p in args.checkpoints]
    encoders += [(f"{p} (encoder file, ridge)", None, p) for p in args.encoder]
    for name, ckpt, enc_file in encoders:
        if enc_file is not None:
            from acemsl.train import load_encoder

            cnn = NatureCNN(args.size)
            cnn.load_state_dict(load_encoder(enc_file, args.size, 512, field="--encoder"))
        else:
            net = load_policy_net(ckpt)
            if not hasattr(net, "pi_encoder") or net.pi_encoder is None or net.cfg.image_size != args.size:
                print(f"{ckpt}: skipped (needs a PPO checkpoint with a {args.size}x{args.size} image encoder)")
                continue
            cnn = net.pi_encoder
        F = encode(cnn.eval(), images)
        w_seen = ridge_fit(F[fit], seen[fit].astype(np.float64))
        w_lab = ridge_fit(F[fit & seen], labels[fit & seen])
        print(score(name, ridge_predict(w_seen, F) > 0.5, seen, ridge_predict(w_lab, F),
                    labels, test, pixels, hidden), flush=True)
    if args.epochs == 0:
        return 0
    t1 = time.time()
    enc, head = train_fresh(images, seen, labels, fit, args.size, args.epochs, args.seed)
    with torch.no_grad():
        out = torch.cat([head(enc(torch.from_numpy(images[i:i + 512]))) for i in range(0, len(images), 512)]).numpy()
    print(score(f"fresh CNN, {args.epochs} epochs ({time.time() - t1:.0f} s)", out[:, 0] > 0, seen, out[:, 1:],
                labels, test, pixels, hidden), flush=True)
    if args.save:
        from acemsl.train import save_encoder

        save_encoder(args.save, enc, args.size, note="scripts/probe_encoder.py " + " ".join(sys.argv[1:] if argv is None else argv))
        print(f"wrote {args.save}")
    F = encode(enc, images)  # the same encoder read by the ridge, as the checkpoints are
    w_lab = ridge_fit(F[fit & seen], labels[fit & seen])
    print(score("fresh CNN's features (ridge)", ridge_predict(ridge_fit(F[fit], seen[fit].astype(np.float64)), F) > 0.5,
                seen, ridge_predict(w_lab, F), labels, test, pixels, hidden), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
