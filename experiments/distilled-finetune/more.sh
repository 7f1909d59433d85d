#!/usr/bin/env bash
# The second PPO phase of this experiment (ppo-more.yaml, from run.sh's model), exported, then every held-out
# set beside 2drones-v9 (run.sh's model) on the same 800 episodes per set, and 300 paired episodes per TDL.
# Resumable: run it again after a stop; every step skips what is done.
set -euo pipefail
cd "$(dirname "$0")/../.."
export MUJOCO_GL=egl
A=.venv/bin/acemsl; E=experiments/distilled-finetune; R=runs/distilled-finetune-more; M=$R/acemsl-2drones-finetuned-more.onnx
source experiments/tables.sh
V9=runs/distilled-finetune/acemsl-2drones-finetuned.onnx
[ -f $R/stage2/final.pt ] || $A train --config $E/ppo-more.yaml --run-dir $R --resume --quiet
[ -f $M ] || $A export $R/stage2/final.pt --out $M
held_out_table $E/more/held-out-800 2 $M $V9
[ -f $E/more/paired-v9/compare.md ] || $A compare $M $V9 --drones 2 2 --tdl 0.3 0.5 0.7 0.9 --episodes 300 --seed 1 \
  --out $E/more/paired-v9 --quiet
# the training ranges on the 200 episodes per set of ../distilled-wide/camera and appearance (seed 0), and rooms never seen
[ -f $E/more/training-ranges/robustness.md ] || $A robustness $M --drones 2 --episodes 200 --tdl 0.3 \
  --sets none colour noise-blur codec all appearance --out $E/more/training-ranges --quiet
[ -f $E/more/generalisation/generalisation.json ] || $A generalisation $M --drones 2 --room 5x5x3 8x8x3 \
  --tdl 0.3 0.7 --episodes 10 --base-episodes 100 --out $E/more/generalisation
