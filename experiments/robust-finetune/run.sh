#!/usr/bin/env bash
# The shipped 2-drone model fine-tuned with the camera and appearance randomised (ppo.yaml), then its
# robustness tables beside the shipped model's (200 episodes per set, the same for both) and its
# generalisation table (on the episodes of experiments/generalisation).
# Resumable: run it again after a stop; every step skips what is done.
set -euo pipefail
cd "$(dirname "$0")/../.."
export MUJOCO_GL=egl
A=.venv/bin/acemsl; E=experiments/robust-finetune; R=runs/robust-finetune; M=$R/stage2/final.pt
source experiments/tables.sh
[ -f $M ] || have_tables $E || $A train --config $E/ppo.yaml --run-dir $R --resume --quiet
tables $M $E 2 200 acemsl/models/acemsl-2drones.onnx
