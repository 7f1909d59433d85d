# acemsl-2drones, step 5: from step 4's exported policy, the loss of the teacher at 1 m/s with teammates
# kept 0.6 m apart (extensions): 1,002,162 agent steps
method: acemsl
preset: cpu
seed: 0
stages: [stage2]
init_from: runs/recipes/acemsl-2drones/4.onnx
overrides: [net.encoder.freeze=true, ppo.learning_rate=0.0001, ppo.max_steps=1000000, ppo.teacher.weight=1.0,
            ppo.teacher.schedule=linear, ppo.teacher.speed=1.0, ppo.teacher.lookahead=12, ppo.teacher.clearance=0.6]
