#!/usr/bin/env bash
set -e
A=.venv/bin/acemsl; O=experiments/fast-teacher
git show 13e2baf:acemsl/models/acemsl-2drones.onnx > runs/2drones-v5.onnx
git show 729931b:acemsl/models/acemsl-stage1-1drone.onnx > runs/1drone-v3.onnx
B="--method acemsl --preset cpu --stages stage2 --init-from runs/2drones-v5.onnx --set net.encoder.freeze=true \
   --set ppo.learning_rate=0.0001 --set ppo.max_steps=1000000 --set ppo.teacher.weight=1.0 --set ppo.teacher.schedule=linear"
F="--set ppo.teacher.speed=1.0 --set ppo.teacher.lookahead=12 --set ppo.teacher.clearance=0.6"
ev() { $A eval $1 --tdl 0.3 0.9 --episodes 100 --drones 2 --seed 0 --out $O/$2
       for s in 1 2; do $A eval $1 --tdl 0.3 --episodes 300 --drones 2 --seed $s --out $O/$2-300s$s; done; }
$A train $B $F --seed 0 --run-dir runs/fast-s0;  ev runs/fast-s0 fast
$A train $B --seed 0 --run-dir runs/slow-s0;     ev runs/slow-s0 slow
$A train $B $F --seed 1 --run-dir runs/fast-s1;  ev runs/fast-s1 fast-seed1
$A export runs/fast-s0 --out runs/fast-s0.onnx   # shipped as 2drones-v6 (scripts/ship_model.py runs/fast-s0 ...)
for s in 3 4; do $A eval runs/fast-s0.onnx --tdl 0.3 --episodes 300 --drones 2 --seed $s --out $O/fast-onnx-300s$s; done
for s in 1 2 3 4; do $A eval runs/1drone-v3.onnx --tdl 0.3 --episodes 300 --drones 1 --seed $s --out $O/1drone-v3-300s$s; done
.venv/bin/python experiments/probes/probe_hidden.py runs/fast-s0.onnx --drones 2 --episodes 48
