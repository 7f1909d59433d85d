#!/bin/bash
# A/B: continue the shipped 2-drone policy 1M steps with and without the coverage bonus
cd /work/main
common="--method acemsl --preset cpu --stages stage2 --init-from runs/acemsl-cpu-s0-stage2sw/stage2/final.pt --set stages.0.curriculum.kind=aec-sw --set stages.0.curriculum.window=20 --set stages.0.max_steps=1000000 --seed 0"
for spec in "cov:0.01" "nocov:0.0"; do
  name=${spec%%:*}; c=${spec##*:}
  dir=runs/acemsl-s2sw-$name-cpu-s0
  if [ -f $dir/stage2/final.pt ]; then continue; fi
  r=""; [ -d $dir/stage2/checkpoints ] && r="--resume"
  echo "$(date -u +%FT%TZ) start $dir coverage=$c $r"
  .venv/bin/acemsl train $common --set env.reward.coverage=$c --run-dir $dir $r
  echo "$(date -u +%FT%TZ) exit $?: $dir"
done
