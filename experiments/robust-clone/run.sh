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
have() { [ -f $1/camera/robustness.json ] && [ -f $1/appearance/robustness.json ] && [ -f $1/generalisation/generalisation.json ]; }
tables() {  # tables MODEL DIR: camera and appearance robustness beside the shipped model's, generalisation
  [ -f $2/camera/robustness.json ] || $A robustness $1 $SHIPPED --drones 2 --episodes 200 --tdl 0.3 \
    --sets none colour noise-blur codec all colour-held-out noise-blur-held-out codec-held-out all-held-out --out $2/camera
  [ -f $2/appearance/robustness.json ] || $A robustness $1 $SHIPPED --drones 2 --episodes 200 --tdl 0.3 \
    --sets none appearance textures-held-out colours-held-out light-held-out appearance-held-out --out $2/appearance
  [ -f $2/generalisation/generalisation.json ] || $A generalisation $1 --drones 2 --room 5x5x3 8x8x3 --tdl 0.3 0.7 \
    --episodes 10 --base-episodes 100 --out $2/generalisation
}
if ! have $E; then
  [ -f $ENC ] || [ -f $M ] || [ -f $BC ] || $A pretrain-encoder --out $ENC --randomise training --layout-seed 0 \
    --depth-grid 4 --epochs 10 --work-dir $R/encoder64-robust.work
  [ -f $BC ] || [ -f $M ] || $A imitate $R/bc --method acemsl --preset cpu --seed 0 --set net.encoder.init=$ENC \
    "${RND[@]}" --rounds 12 --epochs 6 --learning-rate 0.001 --beta-decay 0.7
  [ -f $E/clone/robustness.json ] || $A robustness $BC --drones 2 --episodes 48 --tdl 0.3 \
    --sets none colour-held-out all-held-out appearance-held-out --out $E/clone
  [ -f $M ] || $A train --config $E/ppo.yaml --run-dir $R/ppo --resume --quiet
fi
tables $M $E
# a second PPO phase (ppo-more.yaml), then its tables in more/
M2=$R/ppo-more/stage2/final.pt
if [ ! -f $M2 ] && ! have $E/more; then
  if [ -f $M ]; then $A train --config $E/ppo-more.yaml --run-dir $R/ppo-more --resume --quiet
  else echo "robust-clone: $M is gone (its tables are written); remove $E/camera to train it again"; exit 0; fi
fi
tables $M2 $E/more
