#!/usr/bin/env bash
# Starts from the final checkpoint of experiments/pretrained-encoder (2drones-v3's run).
set -e
A=.venv/bin/acemsl
$A train --method acemsl --preset cpu --seed 0 --stages stage2 --init-from runs/acemsl-encfrozen-s0-stage2/stage2/final.pt \
  --set net.encoder.freeze=true --set stages.0.curriculum.kind=fixed --set stages.0.curriculum.epsilon0=0.5 \
  --set ppo.max_steps=1500000 --run-dir runs/acemsl-encfrozen-s0-phase3-eps05
$A eval runs/acemsl-encfrozen-s0-phase3-eps05 --tdl 0.3 0.5 0.7 0.9 --episodes 100 --drones 2 --seed 0 \
  --out experiments/more-hidden-targets-in-training/eps05-1.5m
