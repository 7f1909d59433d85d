# acemsl-2drones, step 1: one drone, PPO-AEC from the shipped encoder (frozen), 633,600 agent steps
# under the 2 M-step schedule (the learning rate, clip and beta decay linearly over ppo.max_steps)
method: ppo-aec
preset: cpu
seed: 0
overrides: [ppo.max_steps=2000000, net.encoder.init=acemsl/models/encoder64.pt, net.encoder.freeze=true]
until: 633600
