#!/usr/bin/env bash
set -e
A=.venv/bin/acemsl; O=experiments/encoder-recipe-seed1; S="--preset cpu --seed 1 --set ppo.max_steps=2000000"
$A pretrain-encoder --out runs/encoder64-b.pt     # the same command as the shipped encoder; a new file
$A train --method ppo-aec $S --set net.encoder.init=runs/encoder64-b.pt --set net.encoder.freeze=true \
  --run-dir runs/ppo-aec-encfrozen-s1 --until 633600
C=runs/ppo-aec-encfrozen-s1/stage1/checkpoints/ckpt_000000633600.pt
$A eval $C --tdl 0.3 0.5 0.7 0.9 --episodes 100 --drones 1 --seed 0 --out $O/ppo-aec-encfrozen-s1
$A train --method acemsl $S --stages stage2 --init-from $C --set net.encoder.freeze=true \
  --run-dir runs/acemsl-encfrozen-s1-stage2 --until 2000000
$A eval runs/acemsl-encfrozen-s1-stage2 --tdl 0.3 0.5 0.7 0.9 --episodes 100 --drones 2 --seed 0 --out $O/acemsl-encfrozen-s1-2m
