#!/usr/bin/env bash
# Rebuilds acemsl-2drones from the repository alone (the encoder, then steps 1-8, then the card);
# every step writes under runs/recipes/acemsl-2drones/. A re-run gives a model of the same kind, not
# the shipped file bit for bit (see its card).
set -euo pipefail
cd "$(dirname "$0")/../../.."
A=.venv/bin/acemsl; R=configs/recipes/acemsl-2drones; O=runs/recipes/acemsl-2drones
[ -f acemsl/models/encoder64.pt ] || $A pretrain-encoder --out acemsl/models/encoder64.pt
$A train --config $R/1-stage1.yaml --run-dir $O/1
$A train --config $R/2-stage2.yaml --run-dir $O/2
$A export $O/2 --out $O/2.onnx
# 3. behaviour cloning + DAgger from the scripted search teacher (0.6 m/s): 12 rounds
$A imitate $O/3 --init-from $O/2.onnx --method acemsl --preset cpu --seed 0 \
  --rounds 12 --epochs 6 --learning-rate 0.001 --beta-decay 0.7
$A train --config $R/4-stage2-teacher.yaml --run-dir $O/4
$A export $O/4 --out $O/4.onnx
$A train --config $R/5-stage2-fast-teacher.yaml --run-dir $O/5
# 6. the CNN distilled for the camera's and the room's randomisation (training ranges; the room's textures
#    drawn from the twelve training-wide families), its first layer reading each frame as rendered and with
#    its colour channels standardised; the rest kept
export MUJOCO_GL=${MUJOCO_GL:-egl}
$A distill-encoder $O/5/stage2/final.pt --out $O/6 --episodes 1536 --epochs 30 --learning-rate 0.0003 \
  --appearance training-wide --input-norm both
$A export $O/6/stage2/final.pt --out $O/6.onnx
$A train --config $R/7-stage2-randomised.yaml --run-dir $O/7
$A train --config $R/8-stage2-randomised-more.yaml --run-dir $O/8
.venv/bin/python scripts/ship_model.py $O/8 --drones 2 --name acemsl-2drones --recipe $R --tdl 0.3 0.5 0.7 0.9
