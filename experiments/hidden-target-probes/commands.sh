#!/usr/bin/env bash
# The probes of results.md. MODEL is an ONNX file, a checkpoint or a run directory.
set -e
P=.venv/bin/python
git show de4e698:acemsl/models/acemsl-2drones.onnx > runs/2drones-v1.onnx
git show 39cd159:acemsl/models/acemsl-stage1-1drone.onnx > runs/1drone-v1.onnx
git show 09f8566:acemsl/models/acemsl-stage1-1drone.onnx > runs/1drone-v2.onnx
# 1. targets moved off B, still in view (16 episodes per position)
for m in runs/1drone-v1.onnx runs/1drone-v2.onnx; do $P experiments/probes/probe_targets.py $m --drones 1; done
$P experiments/probes/probe_targets.py runs/2drones-v1.onnx --drones 2
# 2. from which free poses each hiding spot is in view (>= 6 target pixels), at 64x64 and 224x224
$P experiments/probes/hidden_visibility.py
$P experiments/probes/hidden_visibility.py --size 224 --min-pixels 6
# 3. every target hidden: seen? reached? (48 episodes); snapshots of targets in view
$P experiments/probes/probe_hidden.py runs/2drones-v1.onnx --episodes 48
$P experiments/probes/probe_hidden.py runs/2drones-v1.onnx --episodes 4 --envs 4 --snapshots runs/snapshots
# 4. targets beside the hiding spots, in the open
$P experiments/probes/probe_hidden.py runs/2drones-v1.onnx --near --episodes 48
# 5. room for the drone within the success distance of each spot
$P experiments/probes/hidden_reach.py
# 6. drones started 0.8-2 m from the hidden target, facing it
$P experiments/probes/probe_hidden.py runs/2drones-v1.onnx --start-near --episodes 48
# 7. a privileged straight line to the target (and random actions)
$P experiments/probes/oracle_approach.py; $P experiments/probes/oracle_approach.py --start-near; $P experiments/probes/oracle_approach.py --start-near --random
# 8. can a CNN read where the target is? ridge on PPO encoders (--epochs 0) and a fresh supervised CNN
#    (CKPT: checkpoints of methods-at-equal-budget, e.g. runs/ppo-aec-cpu-s0-633600.pt)
$P experiments/probes/probe_encoder.py runs/ppo-aec-cpu-s0-633600.pt --frames 64000 --face 0.8 --seed 1 --epochs 0
$P experiments/probes/probe_encoder.py --frames 64000 --face 0.8 --seed 1 --epochs 20
$P experiments/probes/probe_encoder.py --encoder acemsl/models/encoder64.pt --frames 64000 --near 0.5 --face 0.8 --epsilon 0.7 --seed 1
# linear probe of the policies' LSTM output (ridge on 8 environments, scored on 8 others)
$P experiments/probes/probe_features.py runs/acemsl-cpu-s0-stage1-403200.pt
