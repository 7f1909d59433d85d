#!/usr/bin/env bash
# The shipped 2-drone model under the room's appearance randomised: the training ranges and the
# held-out sets (textures, colours, lights, all), beside the frames as rendered; the same 48 episodes
# in every set (eps 0.3, evaluation seed 0).
set -euo pipefail
cd "$(dirname "$0")/../.."
MUJOCO_GL=egl .venv/bin/acemsl robustness acemsl/models/acemsl-2drones.onnx --drones 2 --episodes 48 --tdl 0.3 \
  --sets none appearance textures-held-out colours-held-out light-held-out appearance-held-out \
  --out experiments/appearance-robustness/2drones-48s0
