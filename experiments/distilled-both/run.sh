#!/usr/bin/env bash
# 2drones-v6's CNN distilled as in experiments/distilled-encoder (which made 2drones-v7), with a first layer
# that reads each frame as rendered and with its colour channels standardised (--input-norm both; an
# extension); exported, then its tables beside 2drones-v7: camera and appearance robustness (200 episodes
# per set, the same for both) and rooms never seen.
# Resumable: run it again after a stop; every step skips what is done.
set -euo pipefail
cd "$(dirname "$0")/../.."
export MUJOCO_GL=egl
A=.venv/bin/acemsl
source experiments/tables.sh
distilled_tables experiments/distilled-both runs/distilled-both runs/distilled-both/acemsl-2drones-both.onnx --input-norm both
