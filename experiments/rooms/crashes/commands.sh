#!/usr/bin/env bash
# What the swarms crash into in the held-out rooms (layouts 1001-1010, 10 episodes each, eps 0.7, the
# generalisation table's episodes), and the shipped model in its own room (100 episodes, layout 0)
set -euo pipefail
cd "$(dirname "$0")/../../.."
export MUJOCO_GL=egl
P=experiments/probes/crashes.py; O=experiments/rooms/crashes
# the shipped 2-drone model when these tables were made: 2drones-v6
V6=runs/2drones-v6.onnx
mkdir -p runs; [ -f $V6 ] || git show c3906eb:acemsl/models/acemsl-2drones.onnx > $V6
.venv/bin/python $P $V6 runs/rooms/teacher/bc-enc/stage2/final.pt \
  runs/rooms/teacher/ppo/stage2/final.pt runs/sweep-teacher/bc/stage2/final.pt --teacher --tdl 0.7 > $O/held-out.md
.venv/bin/python $P $V6 runs/rooms/teacher/bc-enc/stage2/final.pt --teacher --tdl 0.7 \
  --layout-seed 0 --episodes 100 > $O/base.md
# a depth shield from the rooms' encoder (its depth head; an evaluation-time probe) on the spots clone
.venv/bin/python experiments/probes/depth_shield.py runs/rooms/teacher/bc-enc/stage2/final.pt \
  --head runs/rooms/encoder64-rooms.work/training.pt --tdl 0.7 > $O/depth-shield.md
# an oracle shield from the teacher's map (privileged; an evaluation-time probe) on the spots and sweep clones
.venv/bin/python experiments/probes/map_shield.py runs/rooms/teacher/bc-enc/stage2/final.pt --tdl 0.7 > $O/map-shield.md
.venv/bin/python experiments/probes/map_shield.py runs/sweep-teacher/bc/stage2/final.pt --tdl 0.7 > $O/map-shield-sweep.md
.venv/bin/python experiments/probes/map_shield.py $V6 --tdl 0.7 > $O/map-shield-shipped.md
# the spots clone in rooms it trained on (layouts 1-10 of its 1-32), beside the teacher
.venv/bin/python $P runs/rooms/teacher/bc-enc/stage2/final.pt --teacher --tdl 0.7 --layout-seed 1 2 3 4 5 6 7 8 9 10 > $O/train-layouts.md
# a shield from the Tello's own downward ranger (acemsl.sim.rangefinder): no descent under 0.3 m, 0.5 m
.venv/bin/python experiments/probes/tof_shield.py runs/rooms/teacher/bc-enc/stage2/final.pt --tdl 0.7 --clearance 0.3 > $O/tof-shield.md
.venv/bin/python experiments/probes/tof_shield.py runs/rooms/teacher/bc-enc/stage2/final.pt --tdl 0.7 --clearance 0.5 > $O/tof-shield-0.5.md
.venv/bin/python experiments/probes/tof_shield.py $V6 --tdl 0.7 --clearance 0.3 > $O/tof-shield-shipped.md
# the teacher with a wider berth around the furniture
.venv/bin/python $P --teacher --teacher-margin 0.02 0.06 0.1 0.15 --tdl 0.7 > $O/teacher-margin.md
.venv/bin/python experiments/probes/reach_margin.py > $O/reach-margin.md
# a shield from a map of what the team's cameras saw (an evaluation-time probe): from the rendered depth (a depth
# camera the Tello lacks), from that depth's 4 x 4 grid of nearest surfaces, and from the rooms' encoder's
# prediction of that grid (the camera alone); the spots clone, then 2drones-v6 (shielded rows only: the
# unshielded rows are those of seen-map-shield.md and map-shield-shipped.md, on the same episodes)
.venv/bin/python experiments/probes/seen_map_shield.py runs/rooms/teacher/bc-enc/stage2/final.pt --tdl 0.7 > $O/seen-map-shield.md
.venv/bin/python experiments/probes/seen_map_shield.py runs/rooms/teacher/bc-enc/stage2/final.pt --tdl 0.7 --grid 4 --shielded-only > $O/seen-map-shield-grid.md
.venv/bin/python experiments/probes/seen_map_shield.py runs/rooms/teacher/bc-enc/stage2/final.pt --tdl 0.7 \
  --head runs/rooms/encoder64-rooms.work/training.pt --shielded-only > $O/seen-map-shield-head.md
.venv/bin/python experiments/probes/seen_map_shield.py $V6 --tdl 0.7 --shielded-only > $O/seen-map-shield-v6.md
# the same with a 16 x 16 grid: the rendered depth's, and an encoder of the randomised rooms taught it (R^2 0.75 on
# held-out frames), its surfaces counted at once and after 3 decisions' rays
.venv/bin/python experiments/probes/seen_map_shield.py runs/rooms/teacher/bc-enc/stage2/final.pt --tdl 0.7 --grid 16 --shielded-only > $O/seen-map-shield-grid16.md
.venv/bin/acemsl pretrain-encoder --out runs/rooms/encoder64-rooms-depth16.pt --randomise training --layout-seed $(seq 1 32) \
  --depth-grid 16 --epochs 20 --work-dir runs/rooms/encoder64-rooms-depth16.work
for h in 1 3; do
  .venv/bin/python experiments/probes/seen_map_shield.py runs/rooms/teacher/bc-enc/stage2/final.pt --tdl 0.7 \
    --head runs/rooms/encoder64-rooms-depth16.work/training.pt --hits $h --shielded-only > $O/seen-map-shield-head16$([ $h = 1 ] || echo -hits$h).md
done
