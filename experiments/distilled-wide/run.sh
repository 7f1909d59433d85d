#!/usr/bin/env bash
# 2drones-v6's CNN distilled as in experiments/distilled-encoder (which made 2drones-v7), with the room's
# appearance drawn from the wide texture families too (--appearance training-wide) and a first layer that
# reads each frame as rendered and with its colour channels standardised (--input-norm both; extensions);
# exported, then its tables beside 2drones-v7: camera and appearance robustness (200 episodes per set, the
# same for both) and rooms never seen.
# Resumable: run it again after a stop; every step skips what is done.
set -euo pipefail
cd "$(dirname "$0")/../.."
export MUJOCO_GL=egl
A=.venv/bin/acemsl
source experiments/tables.sh
distilled_tables experiments/distilled-wide runs/distilled-wide runs/distilled-wide/acemsl-2drones-wide.onnx --appearance training-wide --input-norm both
# every held-out set beside 2drones-v7 on 800 episodes per set (the same episodes for both and for every set)
held_out_table experiments/distilled-wide/held-out-800 2 runs/distilled-wide/acemsl-2drones-wide.onnx runs/2drones-v7.onnx
# the same for the 1-drone model: 1drone-v4's CNN distilled as for 1drone-v5 (recipe step 4 of
# acemsl-stage1-1drone) with --appearance training-wide --input-norm both, into 1drone/; every held-out set
# beside 1drone-v5 on 800 episodes per set; then its other tables beside 1drone-v5 (the training ranges on 200
# episodes per set, rooms never seen)
V4=runs/1drone-v4.onnx; V5=runs/1drone-v5.onnx; R1=runs/distilled-wide-1drone; M1=$R1/acemsl-stage1-1drone-wide.onnx
[ -f $V4 ] || git show 8839281:acemsl/models/acemsl-stage1-1drone.onnx > $V4
[ -f ${V4%.onnx}.json ] || git show 8839281:acemsl/models/acemsl-stage1-1drone.json > ${V4%.onnx}.json
[ -f $V5 ] || git show f519231:acemsl/models/acemsl-stage1-1drone.onnx > $V5
if [ ! -f $M1 ]; then
  [ -f $R1/stage1/final.pt ] || $A distill-encoder $V4 --out $R1 --method ppo-aec --stage stage1 --episodes 1536 \
    --epochs 30 --learning-rate 0.0003 --appearance training-wide --input-norm both
  $A export $R1/stage1/final.pt --out $M1
  mkdir -p experiments/distilled-wide/1drone && cp $R1/distill.json experiments/distilled-wide/1drone/distill.json
fi
held_out_table experiments/distilled-wide/1drone/held-out-800 1 $M1 $V5
tables $M1 experiments/distilled-wide/1drone 1 200 $V5
