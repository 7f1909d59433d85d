#!/usr/bin/env bash
set -e
P=.venv/bin/python
$P experiments/probes/teacher_rollout.py --tdl 0.3 --episodes 200                  # 0.6 m/s (default)
$P experiments/probes/teacher_rollout.py --tdl 1.0                                  # every target hidden, 128 episodes
$P experiments/probes/teacher_rollout.py --tdl 0.3 --episodes 200 --speed 0.8 --lookahead 10
$P experiments/probes/teacher_rollout.py --tdl 0.3 --episodes 200 --speed 1.0 --lookahead 12
$P experiments/probes/teacher_rollout.py --tdl 0.3 --episodes 200 --speed 1.0 --lookahead 12 --teammate-clearance 0.6
$P experiments/probes/teacher_rollout.py --tdl 0.3 --episodes 300 --seed 1 --speed 1.0 --lookahead 12 --teammate-clearance 0.6
$P experiments/probes/teacher_rollout.py --tdl 0.3 --episodes 300 --seed 1 --speed 1.0 --lookahead 12 --drones 1
