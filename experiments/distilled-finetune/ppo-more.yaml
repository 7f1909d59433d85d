# experiments/distilled-finetune, a second PPO phase: 1 M more agent steps from ppo.yaml's model (2drones-v9;
# its checkpoint, so the critic carries on), the same settings (the base room, the camera at its training
# ranges, the room's look at its wide training ranges, the distilled CNN frozen, the teacher's loss at 1 m/s
# from weight 1 falling linearly to 0)
method: acemsl
preset: cpu
seed: 0
stages: [stage2]
init_from: runs/distilled-finetune/stage2/final.pt
overrides: [ppo.max_steps=1000000, net.encoder.freeze=true, net.input_norm=both, env.sim.randomise.camera=training,
            env.sim.randomise.appearance=training-wide, ppo.learning_rate=0.0001, ppo.teacher.weight=1.0,
            ppo.teacher.schedule=linear, ppo.teacher.speed=1.0, ppo.teacher.lookahead=12, ppo.teacher.clearance=0.6]
