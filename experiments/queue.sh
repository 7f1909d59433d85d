#!/usr/bin/env bash
# The machine's queue of long runs, shortest to a finished result first: AEC against a fixed eps at
# 2 M steps (experiments/aec-at-2m, about 1.5 h here), the training across rooms (experiments/rooms/run.sh:
# the teacher's recipe, about 3 h, then the paper's recipe across rooms), then the paper's grid
# (configs/experiments/paper.yaml: seed 0, about 36 h here, then the other seeds and the control arm).
# Resumable: start it again after a stop (nohup experiments/queue.sh >> runs/queue.log 2>&1 &); finished
# work is skipped, and arms that the results.json files record as finished are not trained again when
# their run directories are gone.
set -euo pipefail
cd "$(dirname "$0")/.."
export MUJOCO_GL=egl
mkdir -p runs
.venv/bin/acemsl reproduce experiments/aec-at-2m/grid.yaml --keep-recorded
bash experiments/rooms/run.sh
.venv/bin/acemsl reproduce configs/experiments/paper.yaml --keep-recorded --arms acemsl-s0 ppo-aec-s0 ppo-no-aec-s0 ppo-aec-sw-s0 \
  cm3-s0 direct-s0 td-a3c-s0 sac-aec-s0
.venv/bin/acemsl reproduce configs/experiments/paper.yaml --keep-recorded
