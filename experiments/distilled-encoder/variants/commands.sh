#!/usr/bin/env bash
# The distillation variants tried before run.sh's (each NAME.json is its OUT/distill.json), then the quick
# robustness check of each (100 episodes per set, eps 0.3; the shipped v6 beside the first two).
set -euo pipefail
cd "$(dirname "$0")/../../.."
export MUJOCO_GL=egl
A=.venv/bin/acemsl; M=acemsl/models/acemsl-2drones.onnx; R=runs/distill; V=experiments/distilled-encoder/variants
$A distill-encoder $M --out $R/shipped --episodes 256 --epochs 8 --no-augment --appearance-per-episode
$A distill-encoder $M --out $R/shipped-long --episodes 512 --epochs 40 --learning-rate 0.0003 --no-augment --appearance-per-episode
$A distill-encoder $M --out $R/aug --episodes 1536 --epochs 20 --learning-rate 0.0003 --appearance-per-episode
$A distill-encoder $M --out $R/fresh --episodes 1536 --epochs 30 --learning-rate 0.0003
$A distill-encoder $M --out $R/robinit --episodes 1536 --epochs 30 --learning-rate 0.0003 --student-init runs/robust-clone/encoder64-robust.pt
$A robustness $R/shipped/stage2/final.pt $R/shipped-long/stage2/final.pt $M --drones 2 --episodes 100 --tdl 0.3 \
  --sets none colour-held-out appearance-held-out --out $V/8-and-40-epochs --quiet
for v in aug:camera-per-batch fresh:fresh-look robinit:robust-init; do
  $A robustness $R/${v%%:*}/stage2/final.pt --drones 2 --episodes 100 --tdl 0.3 \
    --sets none colour-held-out appearance-held-out all-held-out --out $V/${v##*:} --quiet
done
# the CNN standardising each frame's colour channels first (--input-norm channel), with and without random
# colour-mixing convolutions on half the randomised frames (--random-conv 0.5), from 2drones-v6 as run.sh
V6=runs/2drones-v6.onnx
[ -f $V6 ] || git show c3906eb:acemsl/models/acemsl-2drones.onnx > $V6
$A distill-encoder $V6 --out $R/norm --episodes 1536 --epochs 30 --learning-rate 0.0003 --input-norm channel
$A distill-encoder $V6 --out $R/norm-rc --episodes 1536 --epochs 30 --learning-rate 0.0003 --input-norm channel --random-conv 0.5
$A robustness $R/norm/stage2/final.pt $R/fresh/stage2/final.pt --drones 2 --episodes 400 --tdl 0.3 \
  --sets none colour-held-out all-held-out textures-held-out colours-held-out appearance-held-out --out $V/input-norm-400 --quiet
for v in norm:input-norm norm-rc:input-norm-random-conv; do
  $A robustness $R/${v%%:*}/stage2/final.pt --drones 2 --episodes 100 --tdl 0.3 \
    --sets none colour-held-out appearance-held-out all-held-out --out $V/${v##*:} --quiet
done
# the CNN's first layer reading the frame as rendered and standardised (--input-norm both), 400 episodes per set
$A distill-encoder $V6 --out $R/both --episodes 1536 --epochs 30 --learning-rate 0.0003 --input-norm both
$A robustness $R/both/stage2/final.pt --drones 2 --episodes 400 --tdl 0.3 \
  --sets none colour-held-out all-held-out textures-held-out colours-held-out appearance-held-out --out $V/input-norm-both-400 --quiet
# random procedural overlays on half the randomised frames (--overlay 0.5), 400 episodes per set
$A distill-encoder $V6 --out $R/overlay --episodes 1536 --epochs 30 --learning-rate 0.0003 --overlay 0.5
$A robustness $R/overlay/stage2/final.pt --drones 2 --episodes 400 --tdl 0.3 \
  --sets none colour-held-out all-held-out textures-held-out colours-held-out appearance-held-out --out $V/overlay-400 --quiet
# the room's appearance drawn with the wide texture families too (--appearance training-wide: checker, dots,
# crackle, blotches, patchwork, noise, parquet, gradient beside wood, fabric, paint, tiles), 400 episodes per set
$A distill-encoder $V6 --out $R/wide --episodes 1536 --epochs 30 --learning-rate 0.0003 --appearance training-wide
$A robustness $R/wide/stage2/final.pt --drones 2 --episodes 400 --tdl 0.3 \
  --sets none colour-held-out all-held-out textures-held-out colours-held-out appearance-held-out --out $V/wide-textures-400 --quiet
# the wide families with the first layer reading the frame as rendered and standardised, for 30 and for 60 epochs
# (the 60-epoch run trained on from a copy of the 30-epoch one: the learning rate is constant and each epoch's
# batches are seeded by the epoch, so it is the same run as one started afresh), 400 episodes per set
S="none colour-held-out all-held-out textures-held-out colours-held-out appearance-held-out"
$A distill-encoder $V6 --out $R/wide-both --episodes 1536 --epochs 30 --learning-rate 0.0003 --appearance training-wide --input-norm both
$A robustness $R/wide-both/stage2/final.pt --drones 2 --episodes 400 --tdl 0.3 --sets $S --out $V/wide-textures-both-400 --quiet
$A distill-encoder $V6 --out $R/wide-both-60 --episodes 1536 --epochs 60 --learning-rate 0.0003 --appearance training-wide --input-norm both
$A robustness $R/wide-both-60/stage2/final.pt --drones 2 --episodes 400 --tdl 0.3 --sets $S --out $V/wide-textures-both-60-epochs-400 --quiet
# 2drones-v7 itself (the v7 recipe's shipped draw) on the same 400 episodes per set
V7=runs/2drones-v7.onnx
[ -f $V7 ] || git show ab804f7:acemsl/models/acemsl-2drones.onnx > $V7
$A robustness $V7 --drones 2 --episodes 400 --tdl 0.3 --sets $S --out $V/shipped-v7-400 --quiet
