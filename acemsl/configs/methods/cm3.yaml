# CM3 baseline: two stages without AEC in stage 2 (fixed task difficulty level epsilon = 0.3).
# Stage 1 is ACEMSL's (one drone, PPO-AEC): the paper trains "Stage 1 of ACEMSL and CM3 the same"
# and starts both stage 2 runs from the same initial policy, so only stage 2's curriculum differs.
stages:
  - {name: stage1, n_drones: 1, curriculum: {kind: aec}, max_steps: 3000000}
  - {name: stage2, n_drones: 2, init_from: stage1, curriculum: {kind: fixed, epsilon0: 0.3}, max_steps: 12000000}
