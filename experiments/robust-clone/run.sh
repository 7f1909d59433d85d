#!/usr/bin/env bash
# The shipped 2-drone recipe's teacher steps on a randomised encoder, in the base room: an encoder
# pretrained on frames of the base room with the camera and appearance randomised at their training
# ranges (and taught the frames' depth), a fresh clone on it (cloning + DAgger, the same randomisation),
# PPO from it with the teacher's loss (ppo.yaml), then the robustness tables beside the shipped model's
# (200 episodes per set, the same for both) and the generalisation table; then a second PPO phase
# (ppo-more.yaml, 2 M steps) and its tables.
# Resumable: run it again after a stop; every step skips what is done (a model is not trained again
# once the tables it feeds are written).
set -euo pipefail
cd "$(dirname "$0")/../.."
export MUJOCO_GL=egl
A=.venv/bin/acemsl; E=experiments/robust-clone; R=runs/robust-clone
ENC=$R/encoder64-robust.pt; BC=$R/bc/stage2/final.pt; M=$R/ppo/stage2/final.pt
SHIPPED=acemsl/models/acemsl-2drones.onnx
RND=(--set env.sim.randomise.camera=training --set env.sim.randomise.appearance=training)
mkdir -p $R
source experiments/tables.sh
if ! have_tables $E; then
  [ -f $ENC ] || [ -f $M ] || [ -f $BC ] || $A pretrain-encoder --out $ENC --randomise training --layout-seed 0 \
    --depth-grid 4 --epochs 10 --work-dir $R/encoder64-robust.work
  [ -f $BC ] || [ -f $M ] || $A imitate $R/bc --method acemsl --preset cpu --seed 0 --set net.encoder.init=$ENC \
    "${RND[@]}" --rounds 12 --epochs 6 --learning-rate 0.001 --beta-decay 0.7
  [ -f $E/clone/robustness.json ] || $A robustness $BC --drones 2 --episodes 48 --tdl 0.3 \
    --sets none colour-held-out all-held-out appearance-held-out --out $E/clone
  [ -f $M ] || $A train --config $E/ppo.yaml --run-dir $R/ppo --resume --quiet
fi
tables $M $E 2 200 $SHIPPED
# a second PPO phase (ppo-more.yaml), then its tables in more/
M2=$R/ppo-more/stage2/final.pt
if [ ! -f $M2 ] && ! have_tables $E/more; then
  if [ -f $M ]; then $A train --config $E/ppo-more.yaml --run-dir $R/ppo-more --resume --quiet
  else echo "robust-clone: $M is gone (its tables are written); remove $E/camera to train it again"; exit 0; fi
fi
tables $M2 $E/more 2 200 $SHIPPED
