#!/usr/bin/env bash
# bc1 was the same cloning without action noise (--action-noise 0) and with the student's goal radius
# at the teacher's 0.15 m (--student-arrive 0.15), 4 epochs at 3e-4: the student learns to repeat its
# last action, and the labels contradict the route.
set -e
A=.venv/bin/acemsl; O=experiments/teacher-cloning
git show 4429768:acemsl/models/acemsl-2drones.onnx > runs/2drones-v3.onnx
.venv/bin/acemsl imitate runs/bc5 --init-from runs/2drones-v3.onnx --rounds 8 --epochs 6 --learning-rate 0.001 --beta-decay 0.7
$A eval runs/bc5 --tdl 0.3 0.9 --episodes 100 --drones 2 --seed 0 --out $O/bc5
B="--method acemsl --preset cpu --seed 0 --stages stage2 --set net.encoder.freeze=true --set ppo.learning_rate=0.0001 --set ppo.max_steps=2000000"
$A train $B --init-from runs/bc5/stage2/final.pt --run-dir runs/bc5-ppo-s0 --until 1000000
$A eval runs/bc5-ppo-s0 --tdl 0.3 0.9 --episodes 100 --drones 2 --seed 0 --out $O/bc5-ppo-1m
$A eval runs/bc5-ppo-s0 --tdl 0.3 --episodes 300 --drones 2 --seed 1 --out $O/bc5-ppo-1m-300s1
$A train $B --init-from runs/bc5/stage2/final.pt --run-dir runs/bc5-ppo-s0 --resume
$A eval runs/bc5-ppo-s0 --tdl 0.3 0.9 --episodes 100 --drones 2 --seed 0 --out $O/bc5-ppo-2m
for s in 1 2; do $A eval runs/bc5-ppo-s0 --tdl 0.3 --episodes 300 --drones 2 --seed $s --out $O/bc5-ppo-2m-300s$s; done
# a third phase: 1M more steps, a fresh AEC
$A train --method acemsl --preset cpu --seed 0 --stages stage2 --init-from runs/bc5-ppo-s0/stage2/final.pt \
  --set net.encoder.freeze=true --set ppo.learning_rate=0.0001 --set ppo.max_steps=1000000 --run-dir runs/bc5-ppo-phase2-s0
$A eval runs/bc5-ppo-phase2-s0 --tdl 0.3 0.9 --episodes 100 --drones 2 --seed 0 --out $O/bc5-ppo-3m
$A eval runs/bc5-ppo-phase2-s0 --tdl 0.3 --episodes 300 --drones 2 --seed 1 --out $O/bc5-ppo-3m-300s1
.venv/bin/python experiments/probes/probe_hidden.py runs/bc5-ppo-s0 --drones 2 --episodes 48
