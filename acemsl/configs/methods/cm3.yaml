# CM3 baseline: the same two stages with a fixed task difficulty level epsilon = 0.3.
stages:
  - {name: stage1, n_drones: 1, curriculum: {kind: fixed, epsilon0: 0.3}}
  - {name: stage2, n_drones: 2, init_from: stage1, curriculum: {kind: fixed, epsilon0: 0.3}}
