#!/usr/bin/env bash
set -e
A=.venv/bin/acemsl; O=experiments/pretrained-encoder; S="--preset cpu --seed 0 --set ppo.max_steps=2000000"
$A pretrain-encoder --out runs/encoder64.pt        # --size 64 --frames 64000 --epochs 20 --seed 1 --face 0.8 --epsilon 0.5; ~5 min
$A train --method ppo-aec $S --set net.encoder.init=runs/encoder64.pt --run-dir runs/ppo-aec-enc-s0 --until 633600
$A train --method ppo-aec $S --set net.encoder.init=runs/encoder64.pt --set net.encoder.freeze=true \
  --run-dir runs/ppo-aec-encfrozen-s0 --until 633600
$A eval runs/ppo-aec-cpu-s0-633600.pt --tdl 0.3 0.9 --episodes 100 --drones 1 --seed 0 --out $O/ppo-aec   # from methods-at-equal-budget
for a in enc encfrozen; do $A eval runs/ppo-aec-$a-s0 --tdl 0.3 0.9 --episodes 100 --drones 1 --seed 0 --out $O/ppo-aec-$a; done
# two drones: ACEMSL's stage 2 from the frozen arm, evaluated at 483,897, 985,845 and 2,002,289 steps
C=runs/ppo-aec-encfrozen-s0/stage1/checkpoints/ckpt_000000633600.pt
$A train --method acemsl $S --stages stage2 --init-from $C --set net.encoder.freeze=true --run-dir runs/acemsl-encfrozen-s0-stage2 --until 476940
$A eval runs/acemsl-encfrozen-s0-stage2 --tdl 0.3 0.9 --episodes 100 --drones 2 --seed 0 --out $O/acemsl-encfrozen-484k
$A train --method acemsl $S --stages stage2 --init-from $C --set net.encoder.freeze=true --run-dir runs/acemsl-encfrozen-s0-stage2 --resume --until 976940
$A eval runs/acemsl-encfrozen-s0-stage2 --tdl 0.3 0.9 --episodes 100 --drones 2 --seed 0 --out $O/acemsl-encfrozen-986k
$A train --method acemsl $S --stages stage2 --init-from $C --set net.encoder.freeze=true --run-dir runs/acemsl-encfrozen-s0-stage2 --resume
$A eval runs/acemsl-encfrozen-s0-stage2 --tdl 0.3 0.5 0.7 0.9 --episodes 100 --drones 2 --seed 0 --out $O/acemsl-encfrozen-2m
for r in ppo-aec-enc-s0 ppo-aec-encfrozen-s0; do .venv/bin/python experiments/probes/probe_hidden.py runs/$r --drones 1 --episodes 48; done
