#!/usr/bin/env bash
# Training across rooms: every episode in a furniture layout drawn from seeds 1-32 of 5x5x3, the camera
# and the room's appearance randomised at their training ranges. The scripted teacher's recipe across
# rooms: an encoder pretrained on frames of the randomised rooms, taught their depth too; a fresh clone
# on it (cloning + DAgger), its tables, then PPO from it with the teacher's loss and its tables; a 1-drone
# clone from 1drone-v4; a clone from 2drones-v6 (the models shipped then; its frozen base-room
# encoder; its tables are recorded). Every table is on the episodes of those models' tables
# (experiments/generalisation and *-robustness). `run.sh teacher-ppo` stops after PPO's tables. The
# paper's recipe across rooms (configs/experiments/rooms.yaml) is experiments/queue.sh's.
# Resumable: run it again after a stop; every step skips what is done.
set -euo pipefail
cd "$(dirname "$0")/../.."
export MUJOCO_GL=egl
A=.venv/bin/acemsl; E=experiments/rooms; R=runs/rooms; B=$R/teacher/bc/stage2/final.pt; M=$R/teacher/ppo/stage2/final.pt
B1=$R/teacher/bc1/stage1/final.pt; BE=$R/teacher/bc-enc/stage2/final.pt; ENC=$R/encoder64-rooms.pt
SHIPPED=runs/2drones-v6.onnx; SHIPPED1=runs/1drone-v4.onnx  # the models shipped when these clones were made
mkdir -p runs
[ -f $SHIPPED ] || git show c3906eb:acemsl/models/acemsl-2drones.onnx > $SHIPPED
[ -f $SHIPPED1 ] || git show 8839281:acemsl/models/acemsl-stage1-1drone.onnx > $SHIPPED1
ROOMS=(--set "env.sim.layout_pool=[1, 32]" --set env.sim.randomise.camera=training --set env.sim.randomise.appearance=training)
source experiments/tables.sh
mkdir -p $R
# a model is trained only where it or a table it feeds is missing (a run directory lost, its tables committed)
# an encoder of the randomised rooms that also learns the frames' depth, and a fresh student on it
[ -f $ENC ] || { have_tables $E/clone-rooms-encoder && have_tables $E/clone-rooms-encoder-ppo; } || \
  $A pretrain-encoder --out $ENC --randomise training --layout-seed $(seq 1 32) --depth-grid 4 --epochs 10 \
  --work-dir $R/encoder64-rooms.work
[ -f $BE ] || { have_tables $E/clone-rooms-encoder && { [ -f $M ] || have_tables $E/clone-rooms-encoder-ppo; }; } || \
  $A imitate $R/teacher/bc-enc --method acemsl --preset cpu --seed 0 --set net.encoder.init=$ENC "${ROOMS[@]}" --rounds 12 --epochs 6 --learning-rate 0.001 --beta-decay 0.7
tables $BE $E/clone-rooms-encoder 2 48
# PPO from it, the teacher's loss on, 2 M agent steps
[ -f $M ] || have_tables $E/clone-rooms-encoder-ppo || $A train --config $E/teacher-ppo.yaml --run-dir $R/teacher/ppo --resume
tables $M $E/clone-rooms-encoder-ppo 2 48
[ "${1:-}" = teacher-ppo ] && exit 0  # run.sh teacher-ppo: stop here
# the 1-drone clone
[ -f $B1 ] || [ -f $E/clone-1drone/generalisation/generalisation.json ] || $A imitate $R/teacher/bc1 --init-from $SHIPPED1 --method acemsl --stage stage1 --preset cpu --seed 0 \
  "${ROOMS[@]}" --rounds 12 --epochs 6 --learning-rate 0.001 --beta-decay 0.7
[ -f $E/clone-1drone/generalisation/generalisation.json ] || $A generalisation $B1 --drones 1 --room 5x5x3 8x8x3 \
  --tdl 0.3 0.7 --episodes 10 --base-episodes 100 --out $E/clone-1drone/generalisation
# the clone from 2drones-v6 (trained only where its tables are missing)
[ -f $B ] || have_tables $E/clone || $A imitate $R/teacher/bc --init-from $SHIPPED --method acemsl \
  --preset cpu --seed 0 "${ROOMS[@]}" --rounds 12 --epochs 6 --learning-rate 0.001 --beta-decay 0.7
tables $B $E/clone 2 48
