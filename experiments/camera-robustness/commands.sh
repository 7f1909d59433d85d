#!/usr/bin/env bash
# the shipped 2-drone model under the camera perturbation sets of acemsl.robustness, eps 0.3, 48 episodes per set
set -euo pipefail
acemsl robustness acemsl/models/acemsl-2drones.onnx --drones 2 --episodes 48 --tdl 0.3 \
  --sets none colour noise-blur codec all colour-held-out noise-blur-held-out codec-held-out all-held-out \
  --out experiments/camera-robustness/2drones-48s0
