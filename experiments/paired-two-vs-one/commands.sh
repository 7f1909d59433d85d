#!/usr/bin/env bash
# runs/1d-fast-s1 comes from experiments/one-drone-trained-like-swarm.
set -e
A=.venv/bin/acemsl; O=experiments/paired-two-vs-one; S2=acemsl/models/acemsl-2drones.onnx
git show 729931b:acemsl/models/acemsl-stage1-1drone.onnx > runs/1drone-v3.onnx
$A export runs/1d-fast-s1 --out runs/1drone-v4seed1.onnx
for s in 10 11; do
  $A compare $S2 runs/1drone-v3.onnx --tdl 0.3 --episodes 300 --seed $s --out $O/2drones-v6-vs-1drone-v3-s$s
  $A compare $S2 acemsl/models/acemsl-stage1-1drone.onnx --tdl 0.3 --episodes 300 --seed $s --out $O/2drones-v6-vs-1drone-v4-s$s
  $A compare $S2 runs/1drone-v4seed1.onnx --tdl 0.3 --episodes 300 --seed $s --out $O/2drones-v6-vs-1drone-v4seed1-s$s
done
$A compare acemsl/models/acemsl-stage1-1drone.onnx runs/1drone-v3.onnx --drones 1 1 --tdl 0.3 --episodes 300 --seed 10 \
  --out $O/1drone-v4-vs-1drone-v3-s10
