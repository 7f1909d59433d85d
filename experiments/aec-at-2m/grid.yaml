# AEC against a fixed eps at a sixth of the paper's budget (an extension, not the paper's Table
# performance): PPO-AEC and PPO w/o AEC, seed 0, each trained to 2 M agent steps (the paper: 12 M)
# on the paper grid's fast path, then Table performance at 500 paired episodes per cell.
#   acemsl reproduce experiments/aec-at-2m/grid.yaml --keep-recorded
name: aec-at-2m
results_dir: experiments/aec-at-2m
defaults:
  preset: cpu
  overrides: [net.encoder.init=acemsl/models/encoder64.pt, net.encoder.freeze=true]
evaluation: {episodes: 500, tdls: [0.3, 0.5, 0.7, 0.9]}
arms:
  - {name: ppo-aec-2m-s0, method: ppo-aec, seed: 0, budget: {stage1: 2000000}}
  - {name: ppo-no-aec-2m-s0, method: ppo-no-aec, seed: 0, budget: {stage1: 2000000}}
