#!/usr/bin/env bash
# The machine's queue of long runs, shortest to a finished result first: AEC against a fixed eps at
# 2 M steps (experiments/aec-at-2m, about 1.5 h here), the teacher's recipe across rooms to its PPO
# (experiments/rooms/run.sh teacher-ppo, about 1.5 h), the shipped model fine-tuned with the camera and
# appearance randomised (experiments/robust-finetune, about 40 min), the rest of experiments/rooms/run.sh
# (the other clones), the shipped recipe's teacher steps on a randomised encoder (experiments/robust-clone,
# about 1.5 h), the paper's recipe across rooms (configs/experiments/rooms.yaml), then the paper's grid
# (configs/experiments/paper.yaml: seed 0, about 36 h here, then the other seeds and the control arm).
# Resumable: start it again after a stop (nohup experiments/queue.sh >> runs/queue.log 2>&1 &); finished
# work is skipped, and arms that the results.json files record as finished are not trained again when
# their run directories are gone.
set -euo pipefail
cd "$(dirname "$0")/.."
export MUJOCO_GL=egl
mkdir -p runs
.venv/bin/acemsl reproduce experiments/aec-at-2m/grid.yaml --keep-recorded
bash experiments/rooms/run.sh teacher-ppo
bash experiments/robust-finetune/run.sh
bash experiments/rooms/run.sh
bash experiments/robust-clone/run.sh
.venv/bin/acemsl reproduce configs/experiments/rooms.yaml --keep-recorded
.venv/bin/acemsl reproduce configs/experiments/paper.yaml --keep-recorded --arms acemsl-s0 ppo-aec-s0 ppo-no-aec-s0 ppo-aec-sw-s0 \
  cm3-s0 direct-s0 td-a3c-s0 sac-aec-s0
.venv/bin/acemsl reproduce configs/experiments/paper.yaml --keep-recorded
