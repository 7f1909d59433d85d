# The paper's grid (Tables performance and tests, Fig. multi-train) on the fast CPU path: every PPO
# arm starts from the shipped pretrained image encoder and keeps it frozen (an extension: PPO then
# trains on stored 512-d features), the cpu preset (64x64, the critic shares the encoder), each
# stage to the paper's budget from its method file (12 M steps; ACEMSL's and CM3's shared stage 1
# 3 M; SAC-AEC 3 M). SAC-AEC's actor and twin Q share the same frozen encoder (its replay stores the
# features; bench/sac.py: 12.5x its end-to-end speed at the trainer's one collection thread).
#   acemsl reproduce configs/experiments/paper.yaml --plan     # what is done, nothing run
#   nohup acemsl reproduce configs/experiments/paper.yaml >> runs/paper.log 2>&1 &
name: paper
shipped_tables: true  # docs/results.md also shows the shipped models' generalisation and robustness tables
defaults:
  preset: cpu
  overrides: [net.encoder.init=acemsl/models/encoder64.pt, net.encoder.freeze=true]
evaluation: {episodes: 500, tdls: [0.3, 0.5, 0.7, 0.9], tests_tdl: 0.3, tests_drones: [1, 2, 3],
             tests_rooms: [5x5x3, 8x8x3, 10x10x3]}
arms:
  # seed 0: every method
  - {name: acemsl-s0, method: acemsl, seed: 0, tests: true}
  - {name: ppo-aec-s0, method: ppo-aec, seed: 0}
  - {name: ppo-no-aec-s0, method: ppo-no-aec, seed: 0}
  - {name: ppo-aec-sw-s0, method: ppo-aec-sw, seed: 0}
  - {name: cm3-s0, method: cm3, seed: 0, share: {stage1: acemsl-s0}}
  - {name: direct-s0, method: direct, seed: 0}
  - {name: td-a3c-s0, method: td-a3c, seed: 0}
  - {name: sac-aec-s0, method: sac-aec, seed: 0}
  # seeds 1 and 2 (the paper reports 3 runs)
  - {name: acemsl-s1, method: acemsl, seed: 1}
  - {name: ppo-aec-s1, method: ppo-aec, seed: 1}
  - {name: ppo-no-aec-s1, method: ppo-no-aec, seed: 1}
  - {name: cm3-s1, method: cm3, seed: 1, share: {stage1: acemsl-s1}}
  - {name: direct-s1, method: direct, seed: 1}
  - {name: acemsl-s2, method: acemsl, seed: 2}
  - {name: ppo-aec-s2, method: ppo-aec, seed: 2}
  - {name: ppo-no-aec-s2, method: ppo-no-aec, seed: 2}
  - {name: cm3-s2, method: cm3, seed: 2, share: {stage1: acemsl-s2}}
  - {name: direct-s2, method: direct, seed: 2}
  # the control: does the frozen encoder change the answer? PPO-AEC end to end (CNN trained)
  - {name: ppo-aec-e2e-s0, method: ppo-aec, seed: 0, overrides: [], replace_overrides: true, group: ppo-aec-e2e}
