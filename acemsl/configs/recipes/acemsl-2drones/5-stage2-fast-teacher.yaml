# acemsl-2drones, step 5: from step 4's exported policy, the loss of the teacher at 1 m/s with teammates
# kept 0.6 m apart (extensions): 1,002,162 agent steps
method: acemsl
preset: cpu
seed: 0
stages: [stage2]
init_from: runs/recipes/acemsl-2drones/4.onnx
overrides: [net.freeze_encoder=true, ppo.learning_rate=0.0001, ppo.max_steps=1000000, ppo.teacher_bc=1.0,
            ppo.teacher_bc_schedule=linear, ppo.teacher_speed=1.0, ppo.teacher_lookahead=12, ppo.teacher_clearance=0.6]
