# PPO-w/o-AEC ablation: one drone, fixed task difficulty level epsilon = 0.3.
stages:
  - {name: stage1, n_drones: 1, curriculum: {kind: fixed, epsilon0: 0.3}, max_steps: 12000000}
