#!/usr/bin/env bash
# The shipped 2-drone model with its CNN distilled for the camera's and the room's randomisation (an
# extension; acemsl distill-encoder), exported, then its tables beside the shipped model's: camera and
# appearance robustness (200 episodes per set, the same for both) and rooms never seen.
# Resumable: run it again after a stop; every step skips what is done.
set -euo pipefail
cd "$(dirname "$0")/../.."
export MUJOCO_GL=egl
A=.venv/bin/acemsl; E=experiments/distilled-encoder; R=runs/distilled-encoder; M=$R/acemsl-2drones-distilled.onnx
source experiments/tables.sh
if ! have_tables $E && [ ! -f $M ]; then
  [ -f $R/stage2/final.pt ] || $A distill-encoder acemsl/models/acemsl-2drones.onnx --out $R \
    --episodes 1536 --epochs 30 --learning-rate 0.0003
  $A export $R/stage2/final.pt --out $M
  cp $R/distill.json $E/distill.json
fi
tables $M $E 2 200 acemsl/models/acemsl-2drones.onnx
