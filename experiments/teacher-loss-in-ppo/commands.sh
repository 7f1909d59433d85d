#!/usr/bin/env bash
# Needs runs/bc5 from experiments/teacher-cloning.
set -e
A=.venv/bin/acemsl; O=experiments/teacher-loss-in-ppo
git show 4429768:acemsl/models/acemsl-2drones.onnx > runs/2drones-v3.onnx
cp -r runs/bc5 runs/bc6     # 4 more rounds: a second call with more --rounds resumes after the rounds done
.venv/bin/acemsl imitate runs/bc6 --init-from runs/2drones-v3.onnx --rounds 12 --epochs 6 --learning-rate 0.001 --beta-decay 0.7
$A eval runs/bc6 --tdl 0.3 0.9 --episodes 100 --drones 2 --seed 0 --out $O/bc6
B="--method acemsl --preset cpu --stages stage2 --init-from runs/bc6/stage2/final.pt --set net.encoder.freeze=true \
   --set ppo.learning_rate=0.0001 --set ppo.max_steps=2000000"
T="--set ppo.teacher.weight=1.0 --set ppo.teacher.schedule=linear"
ev() { $A eval $1 --tdl 0.3 0.9 --episodes 100 --drones 2 --seed 0 --out $O/$2
       for s in 1 2; do $A eval $1 --tdl 0.3 --episodes 300 --drones 2 --seed $s --out $O/$2-300s$s; done; }
$A train $B --seed 0 --run-dir runs/bc6-ppo-s0 --until 1000000;     ev runs/bc6-ppo-s0 bc6-ppo-1m
$A train $B --seed 0 --run-dir runs/bc6-ppo-s0 --resume;             ev runs/bc6-ppo-s0 bc6-ppo-2m
$A train $B $T --seed 0 --run-dir runs/tbc-s0 --until 1000000;       ev runs/tbc-s0 tbc-1m
$A train $B $T --seed 0 --run-dir runs/tbc-s0 --resume;              ev runs/tbc-s0 tbc-2m       # 2drones-v5
$A train $B $T --seed 1 --run-dir runs/tbc-s1 --until 1000000;       ev runs/tbc-s1 tbc-seed1-1m
# (the bc6-ppo rows were evaluated on seed 1 only)
