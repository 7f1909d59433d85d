#!/usr/bin/env bash
# A/B: continue a 2-drone policy (by default the shipped one) for STEPS agent steps with and without
# the coverage bonus (RewardConfig.coverage, an extension; 0 is the paper's reward), same seed, same
# curriculum (AEC-SW, window 20, as the shipped model's last phase), then evaluate both and the
# start point at eps 0.3 and 0.9. Resumable: rerun the same command after an interruption.
#   nohup bash scripts/coverage_ab.sh >> runs/coverage_ab.log 2>&1 &
# Knobs (environment): INIT (a *.pt checkpoint or *.onnx policy), STEPS, COV, SEED, EPISODES, OUT.
set -uo pipefail
cd "$(dirname "$0")/.."
INIT=${INIT:-acemsl/models/acemsl-2drones.onnx}
STEPS=${STEPS:-500000}
COV=${COV:-0.05}
SEED=${SEED:-0}
EPISODES=${EPISODES:-100}
OUT=${OUT:-docs/coverage-ab}
A=.venv/bin/acemsl
common=(--method acemsl --preset cpu --stages stage2 --init-from "$INIT" --seed "$SEED"
        --set stages.0.curriculum.kind=aec-sw --set stages.0.curriculum.window=20 --set "stages.0.max_steps=$STEPS")
for spec in "nocov:0.0" "cov:$COV"; do
  name=${spec%%:*}; c=${spec##*:}
  dir=runs/coverage-ab-$name-s$SEED
  if [ ! -f "$dir/stage2/final.pt" ]; then
    r=(); [ -d "$dir/stage2/checkpoints" ] && r=(--resume)
    echo "$(date -u +%FT%TZ) train $dir coverage=$c ${r[*]}"
    $A train "${common[@]}" --set "env.reward.coverage=$c" --run-dir "$dir" "${r[@]}" --quiet
    echo "$(date -u +%FT%TZ) exit $?: $dir"
  fi
done
for spec in "start:$INIT" "nocov:runs/coverage-ab-nocov-s$SEED/stage2/final.pt" "cov:runs/coverage-ab-cov-s$SEED/stage2/final.pt"; do
  name=${spec%%:*}; model=${spec#*:}
  if [ -f "$OUT/$name/results.json" ] || [ ! -f "$model" ]; then continue; fi
  echo "$(date -u +%FT%TZ) eval $model"
  $A eval "$model" --tdl 0.3 0.9 --episodes "$EPISODES" --drones 2 --seed 0 --out "$OUT/$name" --quiet
done
echo "$(date -u +%FT%TZ) done"
