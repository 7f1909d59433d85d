#!/usr/bin/env bash
# The shipped model versions (CHANGELOG.md) in the three rooms, eps 0.3, 50 episodes per cell, seed 0.
set -e
A=.venv/bin/acemsl; O=experiments/rooms-by-swarm-size
git show ddbbe33:acemsl/models/acemsl-2drones.onnx > runs/2drones-v2.onnx
git show 4429768:acemsl/models/acemsl-2drones.onnx > runs/2drones-v3.onnx
git show 729931b:acemsl/models/acemsl-stage1-1drone.onnx > runs/1drone-v3.onnx
git show 362d377:acemsl/models/acemsl-2drones.onnx > runs/2drones-v4.onnx
git show 13e2baf:acemsl/models/acemsl-2drones.onnx > runs/2drones-v5.onnx
ALL="--tdl 0.3 --episodes 50 --seed 0"
$A eval runs/2drones-v2.onnx $ALL --drones 1 2 --room 5x5x3 8x8x3 10x10x3 --out $O/2drones-v2
$A eval runs/2drones-v3.onnx $ALL --drones 1 2 --room 5x5x3 8x8x3 10x10x3 --out $O/2drones-v3
$A eval runs/1drone-v3.onnx  $ALL --drones 1 --room 5x5x3 8x8x3 10x10x3 --out $O/1drone-v3
$A eval runs/2drones-v4.onnx $ALL --drones 2 --room 8x8x3 10x10x3 --out $O/2drones-v4
$A eval runs/2drones-v5.onnx $ALL --drones 2 --room 8x8x3 10x10x3 --out $O/2drones-v5
$A eval acemsl/models/acemsl-2drones.onnx $ALL --drones 2 --room 8x8x3 10x10x3 --out $O/2drones-v6
