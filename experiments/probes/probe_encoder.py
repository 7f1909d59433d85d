"""Can the policy's CNN see where the target is? A supervised test of the image encoder.

Usage: .venv/bin/python experiments/probes/probe_encoder.py [CHECKPOINT ...] [--encoder ENCODER.pt ...] [--size 64]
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
encoder for ``--set net.encoder.init=ENCODER.pt`` (an extension: PPO starts from it).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from acemsl.encoder import LABELS, balanced_accuracy, r_squared, render_dataset, train_encoder  # noqa: E402
from ridge import ridge_fit, ridge_predict  # noqa: E402  (experiments/probes/ridge.py)
from acemsl.export import load_policy_net  # noqa: E402
from acemsl.nn import NatureCNN  # noqa: E402

BIG_PIXELS = 20  # a target of at least this many pixels: a clear view, scored apart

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
    ap.add_argument("--save", metavar="PATH", help="write the fresh CNN for net.encoder.init (acemsl.train.save_encoder)")
    args = ap.parse_args(argv)
    for name in ("face", "near"):
        if not 0.0 <= getattr(args, name) <= 1.0:
            ap.error(f"--{name}: a share in [0, 1], got {getattr(args, name)}")
    if args.frames < 160:
        ap.error("--frames: at least 160 (10 batches of 16 poses; a scene is 4 batches)")
    t0 = time.time()
    images, pixels, centroid, labels, scene, hidden, _ = render_dataset(args.frames, args.size, args.epsilon, args.seed,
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
    enc, head = train_encoder(images, seen, labels, fit, args.size, args.epochs, args.seed)
    with torch.no_grad():
        out = torch.cat([head(enc(torch.from_numpy(images[i:i + 512]))) for i in range(0, len(images), 512)]).numpy()
    print(score(f"fresh CNN, {args.epochs} epochs ({time.time() - t1:.0f} s)", out[:, 0] > 0, seen, out[:, 1:],
                labels, test, pixels, hidden), flush=True)
    if args.save:
        from acemsl.train import save_encoder

        save_encoder(args.save, enc, args.size, note="experiments/probes/probe_encoder.py " + " ".join(sys.argv[1:] if argv is None else argv))
        print(f"wrote {args.save}")
    F = encode(enc, images)  # the same encoder read by the ridge, as the checkpoints are
    w_lab = ridge_fit(F[fit & seen], labels[fit & seen])
    print(score("fresh CNN's features (ridge)", ridge_predict(ridge_fit(F[fit], seen[fit].astype(np.float64)), F) > 0.5,
                seen, ridge_predict(w_lab, F), labels, test, pixels, hidden), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
