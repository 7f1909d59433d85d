#!/usr/bin/env bash
# The generalisation table of docs/results.md: the shipped models and the scripted teacher in the
# base room and on the held-out layouts 1001-1010, 5x5x3 and 8x8x3, eps 0.3 and 0.7.
set -euo pipefail
cd "$(dirname "$0")/../.."
MUJOCO_GL=egl .venv/bin/acemsl generalisation acemsl/models/acemsl-2drones.onnx acemsl/models/acemsl-stage1-1drone.onnx \
  --drones 2 1 --teacher-drones 2 --room 5x5x3 8x8x3 --tdl 0.3 0.7 --episodes 10 --base-episodes 100 \
  --out experiments/generalisation/shipped
