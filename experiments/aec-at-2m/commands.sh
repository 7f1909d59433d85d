#!/usr/bin/env bash
# Both arms to 2 M agent steps, then Table performance (500 paired episodes per cell) and results.md.
# Resumable: run it again after a stop.
set -euo pipefail
cd "$(dirname "$0")/../.."
MUJOCO_GL=egl .venv/bin/acemsl reproduce experiments/aec-at-2m/grid.yaml --keep-recorded
