# acemsl-2drones, step 2: two drones, AEC, from step 1's weights at 633,600 steps: 2,002,289 agent steps
method: acemsl
preset: cpu
seed: 0
stages: [stage2]
init_from: runs/recipes/acemsl-2drones/1/stage1/checkpoints/ckpt_000000633600.pt
overrides: [ppo.max_steps=2000000, net.encoder.freeze=true]
