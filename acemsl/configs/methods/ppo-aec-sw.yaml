# PPO-AEC-SW: one drone, AEC with a sliding window of 1000 episodes (Algorithm 2).
stages:
  - {name: stage1, n_drones: 1, curriculum: {kind: aec-sw, window: 1000}, max_steps: 12000000}
