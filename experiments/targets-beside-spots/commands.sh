#!/usr/bin/env bash
set -e
git show de4e698:acemsl/models/acemsl-2drones.onnx > runs/2drones-v1.onnx
INIT=runs/2drones-v1.onnx STEPS=1000000 OUT=experiments/targets-beside-spots \
ARMS="near:env.sim.near_spot.share=0.5 nearappr:env.sim.near_spot.share=0.5,env.reward.approach.weight=1.0,env.reward.approach.by=team" \
  bash experiments/reward-extensions/train.sh
for m in runs/2drones-v1.onnx runs/reward-ab-near-s0/stage2/final.pt runs/reward-ab-nearappr-s0/stage2/final.pt; do
  .venv/bin/python experiments/probes/probe_hidden.py $m --near --episodes 48    # probe 4
  .venv/bin/python experiments/probes/probe_hidden.py $m --episodes 48           # probe 3
done
# mean actions: add --deterministic to the two probes of the checkpoints
