#!/usr/bin/env bash
# 2drones-v8 fine-tuned with the camera and appearance randomised (ppo.yaml), exported, then every held-out
# set beside 2drones-v8 on 800 episodes per set (the same episodes for both and for every set, eps 0.3), as
# experiments/distilled-wide/held-out-800 made v8's, and its rooms-never-seen table.
# Resumable: run it again after a stop; every step skips what is done.
set -euo pipefail
cd "$(dirname "$0")/../.."
export MUJOCO_GL=egl
A=.venv/bin/acemsl; E=experiments/distilled-finetune; R=runs/distilled-finetune; M=$R/acemsl-2drones-finetuned.onnx
source experiments/tables.sh
V8=runs/2drones-v8.onnx
mkdir -p runs
[ -f $V8 ] || git show 83ad59a:acemsl/models/acemsl-2drones.onnx > $V8
# its card beside it, so that the fine-tuned model's lineage (and a card shipped from it) names v8's phases
[ -f ${V8%.onnx}.json ] || git show 83ad59a:acemsl/models/acemsl-2drones.json > ${V8%.onnx}.json
[ -f $R/stage2/final.pt ] || $A train --config $E/ppo.yaml --run-dir $R --resume --quiet
[ -f $M ] || $A export $R/stage2/final.pt --out $M
held_out_table $E/held-out-800 2 $M $V8
[ -f $E/generalisation/generalisation.json ] || $A generalisation $M --drones 2 --room 5x5x3 8x8x3 \
  --tdl 0.3 0.7 --episodes 10 --base-episodes 100 --out $E/generalisation
# beside 2drones-v8 at every TDL of the card, 300 paired episodes per TDL (seed 1, not the card's)
[ -f $E/paired-v8/compare.md ] || $A compare $M $V8 --drones 2 2 --tdl 0.3 0.5 0.7 0.9 --episodes 300 --seed 1 \
  --out $E/paired-v8 --quiet
# the training ranges on the 200 episodes per set of experiments/distilled-wide/camera and appearance (seed 0)
[ -f $E/training-ranges/robustness.md ] || $A robustness $M --drones 2 --episodes 200 --tdl 0.3 \
  --sets none colour noise-blur codec all appearance --out $E/training-ranges --quiet
