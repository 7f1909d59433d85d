#!/usr/bin/env bash
# A/B of reward extensions: continue one 2-drone policy (by default the shipped one) for STEPS agent
# steps per arm, same seed, same curriculum (AEC-SW, window 20, as the shipped model's last phase),
# each arm with its own --set overrides; then evaluate every arm and the start point at eps 0.3
# and 0.9 with the same episode seeds. Resumable: rerun the same command after an interruption.
#   nohup bash experiments/reward-extensions/train.sh >> runs/reward_ab.log 2>&1 &
# Knobs (environment): ARMS ("name:key=value,key=value ..."; a bare name is the control), INIT (a
# *.pt checkpoint or *.onnx policy), STEPS, SEED, EPISODES, OUT.
set -uo pipefail
cd "$(dirname "$0")/../.."
ARMS=${ARMS:-"nocov: cov:env.reward.coverage.bonus=0.05 approach:env.reward.approach.weight=1.0"}
INIT=${INIT:-acemsl/models/acemsl-2drones.onnx}
STEPS=${STEPS:-500000}
SEED=${SEED:-0}
EPISODES=${EPISODES:-100}
OUT=${OUT:-experiments/reward-extensions}
A=.venv/bin/acemsl
common=(--method acemsl --preset cpu --stages stage2 --init-from "$INIT" --seed "$SEED"
        --set stages.0.curriculum.kind=aec-sw --set stages.0.curriculum.window=20 --set "stages.0.max_steps=$STEPS")
models=("start:$INIT")
for arm in $ARMS; do
  name=${arm%%:*}; sets=${arm#*:}
  dir=runs/reward-ab-$name-s$SEED
  models+=("$name:$dir/stage2/final.pt")
  [ -f "$dir/stage2/final.pt" ] && continue
  extra=(); IFS=, read -ra kv <<< "$sets"
  for s in "${kv[@]}"; do [ -n "$s" ] && extra+=(--set "$s"); done
  r=(); [ -d "$dir/stage2/checkpoints" ] && r=(--resume)
  echo "$(date -u +%FT%TZ) train $dir ${extra[*]} ${r[*]}"
  $A train "${common[@]}" "${extra[@]}" --run-dir "$dir" "${r[@]}" --quiet
  echo "$(date -u +%FT%TZ) exit $?: $dir"
done
for spec in "${models[@]}"; do
  name=${spec%%:*}; model=${spec#*:}
  if [ -f "$OUT/$name/results.json" ] || [ ! -f "$model" ]; then continue; fi
  echo "$(date -u +%FT%TZ) eval $model"
  $A eval "$model" --tdl 0.3 0.9 --episodes "$EPISODES" --drones 2 --seed 0 --out "$OUT/$name" --quiet
done
echo "$(date -u +%FT%TZ) done"
