#!/usr/bin/env bash
# Training across rooms: every episode in a furniture layout drawn from seeds 1-32 of 5x5x3, the camera
# and the room's appearance randomised at their training ranges. The scripted teacher's recipe across
# rooms (cloning + DAgger): an encoder pretrained on frames of the randomised rooms, taught their depth
# too, and a fresh clone on it, with its tables; the same cloning in the base room only (the control);
# a 1-drone clone from the shipped 1-drone model; a clone from the shipped 2-drone model (its frozen
# encoder) with its tables (on the shipped models' episodes: their tables are in
# experiments/generalisation and *-robustness); then PPO with the teacher's loss from it and its tables
# beside the shipped model's; then the paper's recipe across rooms (configs/experiments/rooms.yaml).
# Resumable: run it again after a stop; every step skips what is done.
set -euo pipefail
cd "$(dirname "$0")/../.."
export MUJOCO_GL=egl
A=.venv/bin/acemsl; E=experiments/rooms; R=runs/rooms; B=$R/teacher/bc/stage2/final.pt; M=$R/teacher/ppo/stage2/final.pt
B1=$R/teacher/bc1/stage1/final.pt; BE=$R/teacher/bc-enc/stage2/final.pt; ENC=$R/encoder64-rooms.pt; BB=$R/teacher/bc-base/stage2/final.pt
SHIPPED=acemsl/models/acemsl-2drones.onnx; SHIPPED1=acemsl/models/acemsl-stage1-1drone.onnx
ROOMS=(--set "env.sim.layout_pool=[1, 32]" --set env.sim.randomise.camera=training --set env.sim.randomise.appearance=training)
CAMERA=(none colour noise-blur codec all colour-held-out noise-blur-held-out codec-held-out all-held-out)
LOOK=(none appearance textures-held-out colours-held-out light-held-out appearance-held-out)
mkdir -p $R
# an encoder of the randomised rooms that also learns the frames' depth, and a fresh student on it
[ -f $ENC ] || $A pretrain-encoder --out $ENC --randomise training --layout-seed $(seq 1 32) --depth-grid 4 --epochs 10 \
  --work-dir $R/encoder64-rooms.work
[ -f $BE ] || $A imitate $R/teacher/bc-enc --method acemsl --preset cpu --seed 0 --set net.encoder.init=$ENC \
  "${ROOMS[@]}" --rounds 12 --epochs 6 --learning-rate 0.001 --beta-decay 0.7
[ -f $E/clone-rooms-encoder/generalisation/generalisation.json ] || $A generalisation $BE --drones 2 --room 5x5x3 8x8x3 \
  --tdl 0.3 0.7 --episodes 10 --base-episodes 100 --out $E/clone-rooms-encoder/generalisation
[ -f $E/clone-rooms-encoder/camera/robustness.json ] || $A robustness $BE --drones 2 --episodes 48 --tdl 0.3 \
  --sets "${CAMERA[@]}" --out $E/clone-rooms-encoder/camera
[ -f $E/clone-rooms-encoder/appearance/robustness.json ] || $A robustness $BE --drones 2 --episodes 48 --tdl 0.3 \
  --sets "${LOOK[@]}" --out $E/clone-rooms-encoder/appearance
# the control: the same cloning in the base room only, from the shipped 2-drone model (does the recipe teach
# a search in the one room it trains in?), and its generalisation table
[ -f $BB ] || $A imitate $R/teacher/bc-base --init-from $SHIPPED --method acemsl --preset cpu --seed 0 \
  --rounds 12 --epochs 6 --learning-rate 0.001 --beta-decay 0.7
[ -f $E/clone-base-room/generalisation/generalisation.json ] || $A generalisation $BB --drones 2 --room 5x5x3 \
  --tdl 0.3 0.7 --episodes 10 --base-episodes 100 --out $E/clone-base-room/generalisation
[ -f $B1 ] || $A imitate $R/teacher/bc1 --init-from $SHIPPED1 --method acemsl --stage stage1 --preset cpu --seed 0 \
  "${ROOMS[@]}" --rounds 12 --epochs 6 --learning-rate 0.001 --beta-decay 0.7
[ -f $E/clone-1drone/generalisation/generalisation.json ] || $A generalisation $B1 --drones 1 --room 5x5x3 8x8x3 \
  --tdl 0.3 0.7 --episodes 10 --base-episodes 100 --out $E/clone-1drone/generalisation
# the clone from the shipped 2-drone model, and its tables, then PPO from it with the teacher's loss
[ -f $B ] || $A imitate $R/teacher/bc --init-from $SHIPPED --method acemsl --preset cpu --seed 0 \
  "${ROOMS[@]}" --rounds 12 --epochs 6 --learning-rate 0.001 --beta-decay 0.7
[ -f $E/clone/generalisation/generalisation.json ] || $A generalisation $B --drones 2 --room 5x5x3 8x8x3 --tdl 0.3 0.7 \
  --episodes 10 --base-episodes 100 --out $E/clone/generalisation
[ -f $E/clone/camera/robustness.json ] || $A robustness $B --drones 2 --episodes 48 --tdl 0.3 --sets "${CAMERA[@]}" \
  --out $E/clone/camera
[ -f $E/clone/appearance/robustness.json ] || $A robustness $B --drones 2 --episodes 48 --tdl 0.3 --sets "${LOOK[@]}" \
  --out $E/clone/appearance
[ -f $M ] || $A train --config $E/teacher-ppo.yaml --run-dir $R/teacher/ppo --resume
[ -f $E/generalisation/generalisation.json ] || $A generalisation $M $SHIPPED --drones 2 --teacher-drones 2 \
  --room 5x5x3 8x8x3 --tdl 0.3 0.7 --episodes 20 --base-episodes 200 --out $E/generalisation
[ -f $E/robustness/robustness.json ] || $A robustness $M $SHIPPED --drones 2 --episodes 200 --out $E/robustness
$A reproduce configs/experiments/rooms.yaml --keep-recorded
