# The tables of a trained model, shared by the experiments' run.sh (sourced after `A=.venv/bin/acemsl`):
#   tables MODEL OUT DRONES EPISODES [BESIDE ...]   each of OUT's tables not yet written: rooms never seen
#     (held-out layouts 1001-1010, 10 episodes each, 100 in the base room), then the camera and appearance
#     robustness sets (EPISODES per set, eps 0.3), BESIDE the models evaluated on the same episodes
#   have_tables OUT                                 all three are written
CAMERA_SETS=(none colour noise-blur codec all colour-held-out noise-blur-held-out codec-held-out all-held-out)
LOOK_SETS=(none appearance textures-held-out colours-held-out light-held-out appearance-held-out)
#   held_out_table OUT DRONES MODEL [BESIDE ...]    every held-out set (HELD_OUT_SETS) on 800 episodes per set
#     at eps 0.3, the same episodes for every model and set, into OUT (skipped once OUT/robustness.md exists)
HELD_OUT_SETS=(none colour-held-out noise-blur-held-out codec-held-out all-held-out textures-held-out colours-held-out
               light-held-out appearance-held-out)
held_out_table() {
  local out=$1 drones=$2
  shift 2
  [ -f $out/robustness.md ] || $A robustness "$@" --drones $drones --episodes 800 --tdl 0.3 --sets "${HELD_OUT_SETS[@]}" \
    --out $out --quiet
}
have_tables() {
  [ -f $1/generalisation/generalisation.json ] && [ -f $1/camera/robustness.json ] && [ -f $1/appearance/robustness.json ]
}
tables() {
  local model=$1 out=$2 drones=$3 episodes=$4
  shift 4
  [ -f $out/generalisation/generalisation.json ] || $A generalisation $model --drones $drones --room 5x5x3 8x8x3 \
    --tdl 0.3 0.7 --episodes 10 --base-episodes 100 --out $out/generalisation
  [ -f $out/camera/robustness.json ] || $A robustness $model "$@" --drones $drones --episodes $episodes --tdl 0.3 \
    --sets "${CAMERA_SETS[@]}" --out $out/camera
  [ -f $out/appearance/robustness.json ] || $A robustness $model "$@" --drones $drones --episodes $episodes --tdl 0.3 \
    --sets "${LOOK_SETS[@]}" --out $out/appearance
}
#   distilled_tables E R M OPTION...                2drones-v6's CNN distilled into R (acemsl distill-encoder
#     --episodes 1536 --epochs 30 --learning-rate 0.0003 OPTION...), exported to M, then its tables in E
#     beside 2drones-v7 (200 episodes per set); the distillation's report copied to E/distill.json
distilled_tables() {
  local E=$1 R=$2 M=$3
  shift 3
  local V6=runs/2drones-v6.onnx V7=runs/2drones-v7.onnx
  mkdir -p runs
  [ -f $V6 ] || git show c3906eb:acemsl/models/acemsl-2drones.onnx > $V6
  # its card beside it, so that the distillation's lineage (and a card shipped from it) names v6's phases
  [ -f ${V6%.onnx}.json ] || git show c3906eb:acemsl/models/acemsl-2drones.json > ${V6%.onnx}.json
  [ -f $V7 ] || git show ab804f7:acemsl/models/acemsl-2drones.onnx > $V7
  if ! have_tables $E && [ ! -f $M ]; then
    [ -f $R/stage2/final.pt ] || $A distill-encoder $V6 --out $R --episodes 1536 --epochs 30 --learning-rate 0.0003 "$@"
    $A export $R/stage2/final.pt --out $M
    cp $R/distill.json $E/distill.json
  fi
  tables $M $E 2 200 $V7
}
