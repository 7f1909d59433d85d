# acemsl-2drones, step 7: from step 6's policy (its CNN distilled), the camera at its training ranges and the
# room's appearance at its wide training ranges (as step 6 drew them), the distilled CNN frozen, the loss of
# the teacher at 1 m/s with teammates kept 0.6 m apart (extensions): 1 M agent steps
method: acemsl
preset: cpu
seed: 0
stages: [stage2]
init_from: runs/recipes/acemsl-2drones/6.onnx
overrides: [ppo.max_steps=1000000, net.encoder.freeze=true, net.input_norm=both, env.sim.randomise.camera=training,
            env.sim.randomise.appearance=training-wide, ppo.learning_rate=0.0001, ppo.teacher.weight=1.0,
            ppo.teacher.schedule=linear, ppo.teacher.speed=1.0, ppo.teacher.lookahead=12, ppo.teacher.clearance=0.6]
