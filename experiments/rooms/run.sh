#!/usr/bin/env bash
# Training across rooms (configs/experiments/rooms.yaml): the encoder of randomised rooms, the grid
# (the paper's recipe across rooms), then the scripted teacher's recipe across rooms (cloning from the
# grid's two-drone policy, then PPO with the teacher's loss), then the tables of both. Resumable: run
# it again after a stop; every step skips what is done.
set -euo pipefail
cd "$(dirname "$0")/../.."
export MUJOCO_GL=egl
A=.venv/bin/acemsl; E=experiments/rooms; R=runs/rooms
ROOMS=(--set "env.sim.layout_pool=[1, 32]" --set env.sim.randomise.camera=training --set env.sim.randomise.appearance=training
       --set net.encoder.init=$R/encoder64-rooms.pt)
mkdir -p $R
[ -f $R/encoder64-rooms.pt ] || $A pretrain-encoder --out $R/encoder64-rooms.pt --randomise training --layout-seed $(seq 1 32)
$A reproduce configs/experiments/rooms.yaml --keep-recorded
[ -f $R/teacher/bc/stage2/final.pt ] || .venv/bin/acemsl imitate $R/teacher/bc \
  --init-from $R/acemsl-rooms-s0/stage2/final.pt --method acemsl --preset cpu --seed 0 "${ROOMS[@]}" \
  --rounds 12 --epochs 6 --learning-rate 0.001 --beta-decay 0.7
[ -f $R/teacher/ppo/stage2/final.pt ] || $A train --config $E/teacher-ppo.yaml --run-dir $R/teacher/ppo --resume
$A generalisation $R/teacher/ppo/stage2/final.pt $R/acemsl-rooms-s0/stage2/final.pt --drones 2 --teacher-drones 2 \
  --room 5x5x3 8x8x3 --tdl 0.3 0.7 --episodes 20 --base-episodes 200 --out $E/generalisation
$A robustness $R/teacher/ppo/stage2/final.pt $R/acemsl-rooms-s0/stage2/final.pt --drones 2 --episodes 200 --out $E/robustness
