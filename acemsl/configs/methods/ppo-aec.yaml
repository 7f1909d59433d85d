# PPO-AEC: one drone, adaptive embedded curriculum with the cumulative success rate (Algorithm 1).
stages:
  - {name: stage1, n_drones: 1, curriculum: {kind: aec}, max_steps: 12000000}
