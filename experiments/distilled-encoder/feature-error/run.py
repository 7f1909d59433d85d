"""Where the distilled CNN still fails: its feature error under each robustness set, beside the original CNN's.

2drones-v6 flies its room clean (48 episodes, eps 0.5, seed 7: none of the distillation's episodes); every
second decision each drone's view is rendered again under the set (acemsl.distill.paired_frames, the
camera's effects drawn once per episode). Error: squared distance of a CNN's features of the perturbed frame
to v6's CNN's features of the clean frame, as a share of the clean features' variance (0: the same
features; 1: no better than their mean). Writes feature-error.md and .json beside this file.
  .venv/bin/python experiments/distilled-encoder/feature-error/run.py
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from acemsl.config import DistillConfig
from acemsl.distill import feature_error, features, paired_frames
from acemsl.robustness import perturbation
from acemsl.trainer import stage_network

HERE = Path(__file__).resolve().parent
SETS = ("colour", "all", "appearance", "colour-held-out", "noise-blur-held-out", "codec-held-out", "all-held-out",
        "textures-held-out", "colours-held-out", "light-held-out", "appearance-held-out")
MODELS = {"2drones-v6": ("runs/2drones-v6.onnx", "c3906eb"), "2drones-v7": ("runs/2drones-v7.onnx", "ab804f7")}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("extra", nargs="*", metavar="NAME=MODEL")
    ap.add_argument("--out", default="feature-error")
    args = ap.parse_args()
    extra = dict(a.split("=", 1) for a in args.extra)
    for path, commit in MODELS.values():
        if not Path(path).is_file():
            Path(path).write_bytes(subprocess.run(["git", "show", f"{commit}:acemsl/models/acemsl-2drones.onnx"],
                                                  capture_output=True, check=True).stdout)
    cnn = {name: stage_network("acemsl", "cpu", 0, None, "stage2", path)[3].pi_encoder.eval()
           for name, path in {**{k: p for k, (p, _) in MODELS.items()}, **extra}.items()}
    rows = []
    for name in SETS:
        camera, appearance, held_out, about = perturbation(name)
        rand = tuple((k, v) for k, v in (("camera", camera), ("appearance", appearance)) if v)
        dc = DistillConfig(episodes=48, tdl=0.5, seed=7, augment=False, fresh_appearance=False, randomise=rand)
        pairs = paired_frames(MODELS["2drones-v6"][0], dc, drones=2, log=lambda *_: None)
        target = features(cnn["2drones-v6"], pairs["clean"])
        row = {"set": name, "held_out": held_out, "about": about, "pairs": int(len(target))}
        for m, enc in cnn.items():
            row[m] = feature_error(features(enc, pairs["randomised"]), target)
        row["2drones-v7 clean"] = feature_error(features(cnn["2drones-v7"], pairs["clean"]), target)
        rows.append(row)
        print(f"{name}: " + ", ".join(f"{k} {row[k]:.3f}" for k in (*cnn, "2drones-v7 clean")), flush=True)
    cmd = " ".join([Path(sys.argv[0]).as_posix(), *args.extra] + (["--out", args.out] if args.out != "feature-error" else []))
    lines = [f"`.venv/bin/python {cmd}`", "",
             "Feature error (share of the clean features' variance) of each CNN on the frames under the set, against "
             "2drones-v6's CNN on the same views rendered clean; 48 episodes flown by 2drones-v6 (eps 0.5, seed 7).", "",
             "| set | held out | pairs | 2drones-v6 CNN | 2drones-v7 CNN (distilled) | "
             + "".join(f"{k} CNN | " for k in extra) + "v7 CNN on the clean frames |",
             "|---|---|---|---|---|" + "---|" * len(extra) + "---|"]
    lines += [f"| {r['set']} | {'yes' if r['held_out'] else 'no'} | {r['pairs']} | "
              + "".join(f"{r[k]:.3f} | " for k in cnn) + f"{r['2drones-v7 clean']:.3f} |" for r in rows]
    (HERE / f"{args.out}.md").write_text("\n".join(lines) + "\n")
    (HERE / f"{args.out}.json").write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
