#!/usr/bin/env bash
# The teacher's sweep route across rooms (an extension): its generalisation table (the teacher alone, 5x5x3;
# in 8x8x3 its 72 viewpoints' distance fields take minutes per layout),
# then a fresh student cloned from it (cloning + DAgger, 12 rounds) on the rooms' encoder of
# experiments/rooms, in layouts 1-32 drawn per episode with the camera and appearance randomised at
# their training ranges (experiments/rooms/run.sh's recipe with --route sweep), and the student's tables
# on the episodes of the shipped models' tables.
# Resumable: run it again after a stop; every step skips what is done.
set -euo pipefail
cd "$(dirname "$0")/../.."
export MUJOCO_GL=egl
A=.venv/bin/acemsl; E=experiments/sweep-teacher; R=runs/sweep-teacher; ENC=runs/rooms/encoder64-rooms.pt
S=$R/bc/stage2/final.pt
ROOMS=(--set "env.sim.layout_pool=[1, 32]" --set env.sim.randomise.camera=training --set env.sim.randomise.appearance=training)
mkdir -p $R
[ -f $E/teacher/generalisation.json ] || $A generalisation --teacher-drones 2 --teacher-route sweep --room 5x5x3 \
  --tdl 0.3 0.7 --episodes 10 --base-episodes 100 --out $E/teacher
source experiments/tables.sh
[ -f $ENC ] || have_tables $E/clone || $A pretrain-encoder --out $ENC --randomise training --layout-seed $(seq 1 32) \
  --depth-grid 4 --epochs 10 --work-dir runs/rooms/encoder64-rooms.work  # the rooms' encoder, as experiments/rooms/run.sh makes it
[ -f $S ] || have_tables $E/clone || $A imitate $R/bc --method acemsl --preset cpu --seed 0 --set net.encoder.init=$ENC \
  "${ROOMS[@]}" --route sweep --rounds 12 --epochs 6 --learning-rate 0.001 --beta-decay 0.7
tables $S $E/clone 2 48
# PPO from the student with the sweep teacher's loss (ppo.yaml), then its tables
M=$R/ppo/stage2/final.pt
[ -f $M ] || have_tables $E/clone-ppo || $A train --config $E/ppo.yaml --run-dir $R/ppo --resume --quiet
tables $M $E/clone-ppo 2 48
