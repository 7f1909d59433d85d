#!/usr/bin/env bash
# The paper's methods at equal budgets, seed 0, cpu preset, then every method evaluated at its budget
# (experiments/methods-at-equal-budget/tables.py: 100 episodes per cell, eps 0.3 0.5 0.7 0.9, the same episode seeds for all).
# train-1/ and train-2/ hold two trainings of these same commands (train-1 in 10-minute resumed turns
# of experiments/methods-at-equal-budget/train_round_robin.sh, train-2 in one go): their difference is the run-to-run spread.
set -e
A=.venv/bin/acemsl
P="--preset cpu --seed 0 --set ppo.max_steps=2000000"
OUT=${OUT:-experiments/methods-at-equal-budget/train-2}
# PPO-AEC is ACEMSL's stage 1: train it to 403,200 steps (the swarm methods' stage-1 start), keep
# that checkpoint, then go on to the single-drone budget
$A train --method acemsl $P --run-dir runs/acemsl-cpu-s0 --until 403200
cp runs/acemsl-cpu-s0/stage1/checkpoints/ckpt_000000403200.pt runs/acemsl-cpu-s0-stage1-403200.pt
$A train --method acemsl $P --run-dir runs/acemsl-cpu-s0 --resume --until 633600
cp runs/acemsl-cpu-s0/stage1/checkpoints/ckpt_000000633600.pt runs/ppo-aec-cpu-s0-633600.pt
for m in ppo-aec-sw ppo-no-aec td-a3c; do
  $A train --method $m $P --run-dir runs/$m-cpu-s0 --until 633600
done
$A train --method sac-aec --preset cpu --seed 0 --run-dir runs/sac-aec-cpu-s0 --until 46080   # 8x slower per step
for m in acemsl cm3; do   # stage 2 of both from the same stage-1 checkpoint, as in the paper
  $A train --method $m $P --stages stage2 --init-from runs/acemsl-cpu-s0-stage1-403200.pt \
      --run-dir runs/$m-cpu-s0-stage2 --until 476940
done
$A train --method direct $P --run-dir runs/direct-cpu-s0 --until 476940
.venv/bin/python experiments/methods-at-equal-budget/tables.py --checkpoint PPO-AEC=runs/ppo-aec-cpu-s0-633600.pt --out "$OUT"
# learning curves (docs/img)
$A plot runs/acemsl-cpu-s0 runs/ppo-aec-sw-cpu-s0 runs/ppo-no-aec-cpu-s0 runs/td-a3c-cpu-s0 --stage stage1 \
    --labels PPO-AEC PPO-AEC-SW "PPO w/o AEC" TD-A3C --max-steps 633600 --out docs/img/single_drone_methods_634k.png
$A plot runs/acemsl-cpu-s0-stage2 runs/cm3-cpu-s0-stage2 runs/direct-cpu-s0 --stage stage2 \
    --labels ACEMSL CM3 Direct --max-steps 490000 --out docs/img/swarm_methods_retrained.png
