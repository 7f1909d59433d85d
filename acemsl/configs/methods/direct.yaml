# Direct baseline: stage 2 (two drones) from scratch with AEC, no stage 1.
stages:
  - {name: stage2, n_drones: 2, curriculum: {kind: aec}, max_steps: 12000000}
