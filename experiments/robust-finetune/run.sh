#!/usr/bin/env bash
# The shipped 2-drone model fine-tuned with the camera and appearance randomised (ppo.yaml), then its
# robustness tables beside the shipped model's (200 episodes per set, the same for both) and its
# generalisation table (on the episodes of experiments/generalisation).
# Resumable: run it again after a stop; every step skips what is done.
set -euo pipefail
cd "$(dirname "$0")/../.."
export MUJOCO_GL=egl
A=.venv/bin/acemsl; E=experiments/robust-finetune; R=runs/robust-finetune; M=$R/stage2/final.pt
[ -f $M ] || { [ -f $E/camera/robustness.json ] && [ -f $E/appearance/robustness.json ] && \
  [ -f $E/generalisation/generalisation.json ]; } || $A train --config $E/ppo.yaml --run-dir $R --resume --quiet
[ -f $E/camera/robustness.json ] || $A robustness $M acemsl/models/acemsl-2drones.onnx --drones 2 --episodes 200 --tdl 0.3 \
  --sets none colour noise-blur codec all colour-held-out noise-blur-held-out codec-held-out all-held-out --out $E/camera
[ -f $E/appearance/robustness.json ] || $A robustness $M acemsl/models/acemsl-2drones.onnx --drones 2 --episodes 200 --tdl 0.3 \
  --sets none appearance textures-held-out colours-held-out light-held-out appearance-held-out --out $E/appearance
[ -f $E/generalisation/generalisation.json ] || $A generalisation $M --drones 2 --room 5x5x3 8x8x3 --tdl 0.3 0.7 \
  --episodes 10 --base-episodes 100 --out $E/generalisation
