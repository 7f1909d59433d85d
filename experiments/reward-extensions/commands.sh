#!/usr/bin/env bash
# Each arm continues 2drones-v1 for 500k stage-2 steps, seed 0, AEC-SW with a window of 20 (its last
# phase's curriculum), then every arm and the start are evaluated at eps 0.3 and 0.9 (100 episodes).
set -e
git show de4e698:acemsl/models/acemsl-2drones.onnx > runs/2drones-v1.onnx
git show 09f8566:acemsl/models/acemsl-stage1-1drone.onnx > runs/1drone-v2.onnx
export INIT=runs/2drones-v1.onnx OUT=experiments/reward-extensions
ARMS="nocov: cov:env.reward.coverage.bonus=0.05 approach:env.reward.approach.weight=1.0 approach-team:env.reward.approach.weight=1.0,env.reward.approach.by=team" \
  bash experiments/reward-extensions/train.sh
ARMS="wideB:env.sim.sphere_radius=1.2" bash experiments/reward-extensions/train.sh
ARMS="sep:env.reward.separation.weight=0.02" bash experiments/reward-extensions/train.sh
# approach-team-1m: 500k more steps of the approach-team arm
A=.venv/bin/acemsl
$A train --method acemsl --preset cpu --stages stage2 --init-from runs/reward-ab-approach-team-s0/stage2/final.pt --seed 0 \
  --set stages.0.curriculum.kind=aec-sw --set stages.0.curriculum.window=20 --set stages.0.max_steps=500000 \
  --set env.reward.approach.weight=1.0 --set env.reward.approach.by=team --run-dir runs/reward-ab-approach-team-1m-s0
$A eval runs/reward-ab-approach-team-1m-s0/stage2/final.pt --tdl 0.3 0.9 --episodes 100 --drones 2 --seed 0 --out $OUT/approach-team-1m
$A eval runs/1drone-v2.onnx --tdl 0.3 --episodes 100 --drones 1 --seed 0 --out $OUT/start-1drone
# probe 3 of each arm (48 hidden-target episodes) and probe 1 of wideB
for arm in nocov cov approach approach-team approach-team-1m wideB sep; do
  .venv/bin/python experiments/probes/probe_hidden.py runs/reward-ab-$arm-s0/stage2/final.pt --episodes 48
done
.venv/bin/python experiments/probes/probe_targets.py runs/reward-ab-wideB-s0/stage2/final.pt --drones 2
