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
A=.venv/bin/acemsl; E=experiments/distilled-wide
source experiments/tables.sh
mkdir -p runs
V2=runs/2drones-v6.onnx; W2=runs/2drones-v7.onnx
[ -f $V2 ] || git show c3906eb:acemsl/models/acemsl-2drones.onnx > $V2
[ -f $W2 ] || git show ab804f7:acemsl/models/acemsl-2drones.onnx > $W2
R=runs/distilled-wide; M=$R/acemsl-2drones-wide.onnx
if ! have_tables $E && [ ! -f $M ]; then
  [ -f $R/stage2/final.pt ] || $A distill-encoder $V2 --out $R --episodes 1536 --epochs 30 --learning-rate 0.0003 \
    --appearance training-wide --input-norm both
  $A export $R/stage2/final.pt --out $M
  cp $R/distill.json $E/distill.json
fi
tables $M $E 2 200 $W2
