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
# the models as they were before this experiment shipped their distilled CNNs: 2drones-v6, 1drone-v4
mkdir -p runs
V2=runs/2drones-v6.onnx; V1=runs/1drone-v4.onnx
[ -f $V2 ] || git show c3906eb:acemsl/models/acemsl-2drones.onnx > $V2
[ -f $V1 ] || git show 8839281:acemsl/models/acemsl-stage1-1drone.onnx > $V1
if ! have_tables $E && [ ! -f $M ]; then
  [ -f $R/stage2/final.pt ] || $A distill-encoder $V2 --out $R \
    --episodes 1536 --epochs 30 --learning-rate 0.0003
  $A export $R/stage2/final.pt --out $M
  cp $R/distill.json $E/distill.json
fi
tables $M $E 2 200 $V2
# the same for the shipped 1-drone model (1drone-v4), into 1drone/
R1=runs/distilled-encoder-1drone; M1=$R1/acemsl-stage1-1drone-distilled.onnx
if ! have_tables $E/1drone && [ ! -f $M1 ]; then
  [ -f $R1/stage1/final.pt ] || $A distill-encoder $V1 --out $R1 --method ppo-aec \
    --stage stage1 --episodes 1536 --epochs 30 --learning-rate 0.0003
  $A export $R1/stage1/final.pt --out $M1
  mkdir -p $E/1drone && cp $R1/distill.json $E/1drone/distill.json
fi
tables $M1 $E/1drone 1 200 $V1
