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
S="none colour-held-out noise-blur-held-out codec-held-out all-held-out textures-held-out colours-held-out light-held-out appearance-held-out"
[ -f experiments/distilled-wide/held-out-800/robustness.md ] || $A robustness runs/distilled-wide/acemsl-2drones-wide.onnx \
  runs/2drones-v7.onnx --drones 2 --episodes 800 --tdl 0.3 --sets $S --out experiments/distilled-wide/held-out-800 --quiet
