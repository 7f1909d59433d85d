#!/usr/bin/env bash
set -e
A=.venv/bin/acemsl
git show de4e698:acemsl/models/acemsl-2drones.onnx > runs/2drones-v1.onnx
INIT=runs/2drones-v1.onnx STEPS=1000000 OUT=experiments/start-near-target \
ARMS="startnear:env.sim.start_near.share=0.5 startnearappr:env.sim.start_near.share=0.5,env.reward.approach.weight=1.0,env.reward.approach.by=team" \
  bash experiments/reward-extensions/train.sh
for m in runs/reward-ab-startnear-s0/stage2/final.pt runs/reward-ab-startnearappr-s0/stage2/final.pt; do
  for f in --start-near "" --near; do .venv/bin/python experiments/probes/probe_hidden.py $m $f --episodes 48; done   # probes 6, 3, 4
done
# one drone from scratch with the extension
$A train --method ppo-aec --preset cpu --seed 0 --set ppo.max_steps=2000000 --set env.sim.start_near.share=0.5 \
  --run-dir runs/ppo-aec-startnear-s0 --until 633600
$A eval runs/ppo-aec-startnear-s0/stage1/checkpoints/ckpt_000000633600.pt --tdl 0.3 0.9 --episodes 100 --drones 1 --seed 0 \
  --out experiments/start-near-target/ppo-aec-startnear
.venv/bin/python experiments/probes/probe_hidden.py runs/ppo-aec-startnear-s0 --drones 1 --start-near --episodes 48
