#!/usr/bin/env bash
# The machine's queue of long runs, in order: the paper's seed-0 grid, the training across rooms
# (experiments/rooms/run.sh), then the paper's extra seeds and control arm. Resumable: start it
# again after a stop (nohup experiments/queue.sh >> runs/queue.log 2>&1 &); finished work is skipped, and arms that
# docs/results/results.json records as finished are not trained again when their run directories are gone.
set -euo pipefail
cd "$(dirname "$0")/.."
export MUJOCO_GL=egl
mkdir -p runs
.venv/bin/acemsl reproduce configs/experiments/paper.yaml --keep-recorded --arms acemsl-s0 ppo-aec-s0 ppo-no-aec-s0 ppo-aec-sw-s0 \
  cm3-s0 direct-s0 td-a3c-s0 sac-aec-s0
bash experiments/rooms/run.sh
.venv/bin/acemsl reproduce configs/experiments/paper.yaml --keep-recorded
