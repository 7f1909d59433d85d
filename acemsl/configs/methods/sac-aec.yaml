# SAC-AEC ablation: one drone, SAC (feed-forward, twin Q, learned entropy coefficient) under AEC.
stages:
  - {name: stage1, n_drones: 1, algo: sac, curriculum: {kind: aec}, max_steps: 3000000}
