#!/usr/bin/env bash
# Train every method of the reproduction on this machine to an equal step budget, round-robin,
# resumable.
#
#   nohup bash experiments/methods-at-equal-budget/train_round_robin.sh >> runs/reproduce.log 2>&1 &      # start or continue
#   SLICE=900 SEED=1 bash experiments/methods-at-equal-budget/train_round_robin.sh                          # options (see below)
#
# One heavy job at a time (2 cores): each unfinished run trains for SLICE seconds, is stopped
# (SIGTERM; checkpoints are atomic and written after every update) and the next one takes its
# turn with --resume, which continues bit-exactly. So every method advances together, and starting
# the script again after a stop continues every run where it stopped.
#
# Budgets (agent steps, `acemsl train --until`): the paper trains every stage to 24M steps; this
# 2-core machine affords far less, so the methods are compared at equal budgets instead:
#   SINGLE  single-drone methods (PPO-AEC, PPO-AEC-SW, PPO-w/o-AEC, TD-A3C, SAC-AEC)
#   INIT    the stage-1 steps from which the two-stage swarm methods start their stage 2
#           (ACEMSL and CM3 both from PPO-AEC = ACEMSL's stage 1, as in the paper)
#   SWARM   stage-2 steps of the swarm methods (ACEMSL, CM3, Direct; Direct has no stage 1)
# A run has reached its budget when its metrics.csv says so; raising a budget later continues the
# same runs (the learning-rate schedule is the preset's, independent of the budget).
#
# Runs that another one already contains are not trained twice:
#   PPO-AEC (seed s) = stage 1 of ACEMSL (seed s): same config, same seeds (runs/acemsl-cpu-sS/stage1);
#   CM3 stage 1      = ACEMSL stage 1 (the paper starts both stage 2 runs from the same policy).
set -u
cd "$(dirname "$0")/../.."
SLICE="${SLICE:-600}"
SEED="${SEED:-0}"
SINGLE="${SINGLE:-633600}"
INIT="${INIT:-403200}"
SWARM="${SWARM:-476940}"
ACEMSL=".venv/bin/acemsl"
export MUJOCO_GL="${MUJOCO_GL:-egl}"
mkdir -p runs
exec 9>runs/.reproduce.lock
flock -n 9 || { echo "experiments/methods-at-equal-budget/train_round_robin.sh is already running"; exit 1; }

steps_of() {  # RUN_DIR STAGE -> the stage's agent steps so far (0 when not started)
  local csv="$1/$2/metrics.csv"
  [ -f "$1/$2/final.pt" ] && { echo 999999999999; return; }
  [ -s "$csv" ] && tail -n 1 "$csv" | cut -d, -f2 | grep -E '^[0-9]+$' || echo 0
}

turn() {  # RUN_DIR STAGE BUDGET -- train args; returns 1 when the stage has its budget
  local run=$1 stage=$2 budget=$3; shift 3
  [ "$(steps_of "$run" "$stage")" -ge "$budget" ] && return 1
  local resume=""
  [ -f "$run/config.yaml" ] && resume="--resume"
  echo "$(date -u +%FT%TZ) turn: $run $stage at $(steps_of "$run" "$stage") of $budget steps ($SLICE s)"
  timeout --signal=TERM "$SLICE" "$ACEMSL" train "$@" --run-dir "$run" --seed "$SEED" --quiet --until "$budget" $resume
  local rc=$?  # 124: the turn ended (the run resumes next turn); 0: the run reached its budget
  echo "$(date -u +%FT%TZ) exit $rc: $run"
  return 0
}

snapshot() {  # RUN_DIR STAGE STEPS DEST: keep the checkpoint at exactly STEPS (checkpoints rotate)
  local src
  src="$1/$2/checkpoints/$(printf 'ckpt_%012d.pt' "$3")"
  [ -f "$4" ] || { [ -f "$src" ] && cp "$src" "$4.tmp" && mv "$4.tmp" "$4" && echo "snapshot $src -> $4"; }
  [ -f "$4" ]
}

# two-stage runs first train stage 1 to INIT, keep that checkpoint, then go on to SINGLE
single_then_snapshot() {  # RUN_DIR DEST -- train args; returns 1 when stage 1 has its budget
  local run=$1 dest=$2; shift 2
  if ! snapshot "$run" stage1 "$INIT" "$dest" && [ "$(steps_of "$run" stage1)" -lt "$INIT" ]; then
    turn "$run" stage1 "$INIT" "$@"
    snapshot "$run" stage1 "$INIT" "$dest"
    return 0
  fi
  [ -f "$dest" ] || echo "warning: $run passed $INIT steps without a checkpoint there; its swarm stage 2 cannot start"
  turn "$run" stage1 "$SINGLE" "$@"
}

S="cpu-s$SEED"
while true; do
  busy=0
  single_then_snapshot "runs/acemsl-$S" "runs/acemsl-$S-stage1-$INIT.pt" --method acemsl --preset cpu && busy=1
  turn "runs/ppo-no-aec-$S" stage1 "$SINGLE" --method ppo-no-aec --preset cpu && busy=1
  turn "runs/ppo-aec-sw-$S" stage1 "$SINGLE" --method ppo-aec-sw --preset cpu && busy=1
  turn "runs/td-a3c-$S" stage1 "$SINGLE" --method td-a3c --preset cpu && busy=1
  turn "runs/direct-$S" stage2 "$SWARM" --method direct --preset cpu && busy=1
  for m in acemsl:acemsl-$S-stage1-$INIT.pt cm3:acemsl-$S-stage1-$INIT.pt; do
    init="runs/${m#*:}"
    if [ -f "$init" ]; then
      turn "runs/${m%%:*}-$S-stage2" stage2 "$SWARM" --method "${m%%:*}" --preset cpu --stages stage2 \
        --init-from "$init" && busy=1
    fi  # else its stage 1 has not reached INIT yet (that run keeps the loop busy)
  done
  # SAC-AEC last: it trains ~5x slower per step here (a gradient step every 10 agent steps), so it
  # gets the machine once every PPO run has its budget
  if [ "$busy" = 0 ]; then
    turn "runs/sac-aec-$S" stage1 "$SINGLE" --method sac-aec --preset cpu && busy=1
  fi
  [ "$busy" = 1 ] || break
done
echo "$(date -u +%FT%TZ) every run of seed $SEED has its budget (single $SINGLE, init $INIT, swarm $SWARM)"
