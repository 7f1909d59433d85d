#!/usr/bin/env bash
# Train every method of the reproduction on this machine, round-robin, resumable.
#
#   nohup bash scripts/reproduce.sh > runs/reproduce.log 2>&1 &     # start or continue
#   SLICE=900 SEED=0 bash scripts/reproduce.sh                       # options (seconds per turn, seed)
#
# One heavy job at a time (2 cores): each unfinished run trains for SLICE seconds, is stopped
# (SIGTERM; checkpoints are atomic and written after every update) and the next one takes its
# turn with --resume, which continues bit-exactly. So every method advances together and a later
# session continues where this one stopped by starting the script again. A run is finished when
# each of its stages has final.pt.
#
# Runs that another one already contains are not trained twice:
#   PPO-AEC (seed s)   = stage 1 of ACEMSL (seed s): same config, same seeds (runs/acemsl-cpu-sS/stage1);
#   CM3 stage 1        = PPO-w/o-AEC (fixed epsilon 0.3, one drone), so CM3 runs its stage 2 only,
#                        from runs/ppo-no-aec-cpu-sS/stage1/final.pt, once that exists.
set -u
cd "$(dirname "$0")/.."
SLICE="${SLICE:-600}"
SEED="${SEED:-0}"
ACEMSL=".venv/bin/acemsl"
export MUJOCO_GL="${MUJOCO_GL:-egl}"
mkdir -p runs
exec 9>runs/.reproduce.lock
flock -n 9 || { echo "scripts/reproduce.sh is already running"; exit 1; }

finished() {  # RUN_DIR STAGE...
  local run=$1; shift
  for s in "$@"; do [ -f "$run/$s/final.pt" ] || return 1; done
}

turn() {  # RUN_DIR STAGES -- train args
  local run=$1 stages=$2; shift 2
  # shellcheck disable=SC2086
  finished "$run" $stages && return 1
  local resume=""
  [ -f "$run/config.yaml" ] && resume="--resume"
  echo "$(date -u +%FT%TZ) turn: $run ($SLICE s)"
  timeout --signal=TERM "$SLICE" "$ACEMSL" train "$@" --run-dir "$run" --seed "$SEED" --quiet $resume
  local rc=$?  # 124: the turn ended (the run resumes next turn); 0: the run finished
  echo "$(date -u +%FT%TZ) exit $rc: $run"
  return 0
}

while true; do
  busy=0
  turn "runs/acemsl-cpu-s$SEED" "stage1 stage2" --method acemsl --preset cpu && busy=1
  turn "runs/ppo-no-aec-cpu-s$SEED" "stage1" --method ppo-no-aec --preset cpu && busy=1
  turn "runs/ppo-aec-sw-cpu-s$SEED" "stage1" --method ppo-aec-sw --preset cpu && busy=1
  turn "runs/td-a3c-cpu-s$SEED" "stage1" --method td-a3c --preset cpu && busy=1
  turn "runs/direct-cpu-s$SEED" "stage2" --method direct --preset cpu && busy=1
  turn "runs/sac-aec-cpu-s$SEED" "stage1" --method sac-aec --preset cpu && busy=1
  if [ -f "runs/ppo-no-aec-cpu-s$SEED/stage1/final.pt" ]; then
    turn "runs/cm3-cpu-s$SEED" "stage2" --method cm3 --preset cpu --stages stage2 \
      --init-from "runs/ppo-no-aec-cpu-s$SEED/stage1/final.pt" && busy=1
  else
    busy=1
  fi
  [ "$busy" = 1 ] || break
done
echo "$(date -u +%FT%TZ) every run of seed $SEED is finished"
