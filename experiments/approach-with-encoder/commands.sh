#!/usr/bin/env bash
set -e
A=.venv/bin/acemsl; O=experiments/approach-with-encoder
git show 4429768:acemsl/models/acemsl-2drones.onnx > runs/2drones-v3.onnx
B="--method acemsl --preset cpu --seed 0 --set ppo.max_steps=2000000 --stages stage2 --init-from runs/2drones-v3.onnx \
   --set net.encoder.freeze=true --set env.reward.approach.weight=1.0 --set env.reward.approach.by=team --until 1000000"
$A train $B --run-dir runs/approach-team-s0
$A train $B --set env.reward.crash=1.1 --run-dir runs/lowcrash-s0
$A train $B --set net.critic_target=true --run-dir runs/asymcritic-s0
$A train $B --set env.sim.start_low.share=0.5 --run-dir runs/startlow-s0
for r in approach-team lowcrash asymcritic startlow; do
  $A eval runs/$r-s0 --tdl 0.3 0.9 --episodes 100 --drones 2 --seed 0 --out $O/${r/approach-team/approach-team-1m}
  .venv/bin/python experiments/probes/probe_hidden.py runs/$r-s0 --drones 2 --episodes 48
done
# the control trained on: to the end of its 2M schedule, then a fresh 2M phase from its final.pt
$A train $B --run-dir runs/approach-team-s0 --resume --until 2000000
$A eval runs/approach-team-s0 --tdl 0.3 0.9 --episodes 100 --drones 2 --seed 0 --out $O/approach-team-2m
$A train --method acemsl --preset cpu --seed 0 --stages stage2 --init-from runs/approach-team-s0/stage2/final.pt \
  --set net.encoder.freeze=true --set env.reward.approach.weight=1.0 --set env.reward.approach.by=team --set ppo.max_steps=2000000 \
  --run-dir runs/approach-team-phase2-s0
$A eval runs/approach-team-phase2-s0 --tdl 0.3 0.9 --episodes 100 --drones 2 --seed 0 --out $O/approach-team-4m
.venv/bin/python experiments/probes/probe_hidden.py runs/approach-team-phase2-s0 --drones 2 --episodes 48 --start-near   # probe 6
