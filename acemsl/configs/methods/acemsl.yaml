# ACEMSL: stage 1 trains one drone with PPO-AEC; stage 2 adds a second drone, starts from the
# stage-1 weights and runs AEC again (paper "Stage 1", "Stage 2").
stages:
  - {name: stage1, n_drones: 1, curriculum: {kind: aec}, max_steps: 3000000}
  - {name: stage2, n_drones: 2, init_from: stage1, curriculum: {kind: aec}, max_steps: 12000000}
