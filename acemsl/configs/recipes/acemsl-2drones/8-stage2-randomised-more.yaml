# acemsl-2drones, step 8: step 7 trained on from its checkpoint (the critic carries on) with the same settings:
# the camera at its training ranges, the room's look at its wide training ranges, the distilled CNN frozen, the
# loss of the teacher at 1 m/s with teammates kept 0.6 m apart (weight 1 falling linearly to 0; extensions): 1 M agent steps
method: acemsl
preset: cpu
seed: 0
stages: [stage2]
init_from: runs/recipes/acemsl-2drones/7/stage2/final.pt
overrides: [ppo.max_steps=1000000, net.encoder.freeze=true, net.input_norm=both, env.sim.randomise.camera=training,
            env.sim.randomise.appearance=training-wide, ppo.learning_rate=0.0001, ppo.teacher.weight=1.0,
            ppo.teacher.schedule=linear, ppo.teacher.speed=1.0, ppo.teacher.lookahead=12, ppo.teacher.clearance=0.6]
