# TD-A3C baseline: visual-only observation (the image, no ego state), trained with PPO for a fair
# comparison as the paper does, under the same AEC curriculum as PPO-AEC.
stages:
  - {name: stage1, n_drones: 1, observation: visual, curriculum: {kind: aec}, max_steps: 12000000}
