#!/usr/bin/env bash
set -e
A=.venv/bin/acemsl; O=experiments/one-drone-trained-like-swarm
git show 729931b:acemsl/models/acemsl-stage1-1drone.onnx > runs/1drone-v3.onnx
.venv/bin/acemsl imitate runs/bc1d --init-from runs/1drone-v3.onnx --method ppo-aec --seed 0 --rounds 12 --epochs 6 \
  --learning-rate 0.001 --beta-decay 0.7 --speed 1.0 --lookahead 12
$A eval runs/bc1d --tdl 0.3 0.9 --episodes 100 --drones 1 --seed 0 --out $O/bc1d
B="--method ppo-aec --preset cpu --init-from runs/bc1d/stage1/final.pt --set net.encoder.freeze=true --set ppo.learning_rate=0.0001 \
   --set ppo.max_steps=1000000 --set ppo.teacher.weight=1.0 --set ppo.teacher.schedule=linear --set ppo.teacher.speed=1.0 --set ppo.teacher.lookahead=12"
ev() { $A eval $1 --tdl 0.3 0.9 --episodes 100 --drones 1 --seed 0 --out $O/$2
       for s in 1 2; do $A eval $1 --tdl 0.3 --episodes 300 --drones 1 --seed $s --out $O/$2-300s$s; done; }
$A train $B --seed 0 --run-dir runs/1d-fast-s0; ev runs/1d-fast-s0 1d-fast      # 1drone-v4
$A train $B --seed 1 --run-dir runs/1d-fast-s1; ev runs/1d-fast-s1 1d-fast-seed1
