#!/usr/bin/env bash
set -e
A=.venv/bin/acemsl; O=experiments/encoder-near-spots
S="--method ppo-aec --preset cpu --seed 0 --set ppo.max_steps=2000000 --set net.encoder.init=runs/encoder-near.pt --set net.encoder.freeze=true --until 633600"
$A pretrain-encoder --out runs/encoder-near.pt --near 0.5 --epsilon 0.7
$A train $S --run-dir runs/ppo-aec-encnear-s0
$A train $S --set env.sim.start_near.share=0.5 --run-dir runs/ppo-aec-encnear-startnear-s0
$A train $S --set env.reward.coverage.bonus=0.05 --run-dir runs/ppo-aec-encnear-cov-s0
for a in encnear encnear-startnear encnear-cov; do
  $A eval runs/ppo-aec-$a-s0 --tdl 0.3 0.9 --episodes 100 --drones 1 --seed 0 --out $O/ppo-aec-$a
  .venv/bin/python experiments/probes/probe_hidden.py runs/ppo-aec-$a-s0 --drones 1 --episodes 48
done
$A plot runs/ppo-aec-encfrozen-s0 runs/ppo-aec-encnear-s0 runs/ppo-aec-encnear-startnear-s0 runs/ppo-aec-encnear-cov-s0 \
  --labels frozen encnear encnear-startnear encnear-cov --out docs/img/encoder_arms_634k.png
