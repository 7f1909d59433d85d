# acemsl-stage1-1drone, step 1: PPO-AEC from the shipped encoder (frozen), 633,600 agent steps under
# the 2 M-step schedule (the same as step 1 of acemsl-2drones)
method: ppo-aec
preset: cpu
seed: 0
overrides: [ppo.max_steps=2000000, net.encoder.init=acemsl/models/encoder64.pt, net.encoder.freeze=true]
until: 633600
