#!/usr/bin/env bash
# Rebuilds acemsl-stage1-1drone from the repository alone (the encoder, then steps 1-4, then the card);
# every step writes under runs/recipes/acemsl-stage1-1drone/. A re-run gives a model of the same kind,
# not the shipped file bit for bit (see its card).
set -euo pipefail
cd "$(dirname "$0")/../../.."
A=.venv/bin/acemsl; R=configs/recipes/acemsl-stage1-1drone; O=runs/recipes/acemsl-stage1-1drone
[ -f acemsl/models/encoder64.pt ] || $A pretrain-encoder --out acemsl/models/encoder64.pt
$A train --config $R/1-ppo-aec.yaml --run-dir $O/1
$A export $O/1 --out $O/1.onnx
# 2. behaviour cloning + DAgger from the scripted search teacher at 1 m/s: 12 rounds
$A imitate $O/2 --init-from $O/1.onnx --method ppo-aec --preset cpu --seed 0 \
  --rounds 12 --epochs 6 --learning-rate 0.001 --beta-decay 0.7 --speed 1.0 --lookahead 12
$A train --config $R/3-ppo-teacher.yaml --run-dir $O/3
# 4. the CNN distilled for the camera's and the room's randomisation (training ranges, the room's textures from
#    the twelve training-wide families), its first layer reading each frame as rendered and standardised; the rest kept
export MUJOCO_GL=${MUJOCO_GL:-egl}
$A distill-encoder $O/3/stage1/final.pt --out $O/4 --method ppo-aec --stage stage1 --episodes 1536 --epochs 30 \
  --learning-rate 0.0003 --appearance training-wide --input-norm both
.venv/bin/python scripts/ship_model.py $O/4 --drones 1 --name acemsl-stage1-1drone --recipe $R --tdl 0.3 0.5 0.7 0.9
