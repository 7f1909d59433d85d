#!/usr/bin/env bash
set -e
A=.venv/bin/acemsl; O=experiments/aux-target-loss
$A train --method ppo-aec --preset cpu --seed 0 --set ppo.max_steps=2000000 --set ppo.aux_target.weight=0.5 \
  --run-dir runs/ppo-aec-aux-s0 --until 633600
$A eval runs/ppo-aec-aux-s0 --tdl 0.3 0.9 --episodes 100 --drones 1 --seed 0 --out $O/ppo-aec-aux
git show ddbbe33:acemsl/models/acemsl-2drones.onnx > runs/2drones-v2.onnx
INIT=runs/2drones-v2.onnx STEPS=500000 OUT=$O ARMS="ctl: aux2:ppo.aux_target.weight=2.0" bash experiments/reward-extensions/train.sh
.venv/bin/python experiments/probes/probe_features.py runs/reward-ab-ctl-s0/stage2/final.pt runs/reward-ab-aux2-s0/stage2/final.pt --drones 2
.venv/bin/python experiments/probes/probe_features.py runs/ppo-aec-aux-s0
