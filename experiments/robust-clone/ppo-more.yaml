# experiments/robust-clone, a second PPO phase: 2 M more agent steps from ppo.yaml's model, the same
# settings (the base room, the camera and appearance randomised, the frozen randomised encoder, the
# teacher's loss at 1 m/s from weight 1 falling linearly to 0)
method: acemsl
preset: cpu
seed: 0
stages: [stage2]
init_from: runs/robust-clone/ppo/stage2/final.pt
overrides: [ppo.max_steps=2000000, net.encoder.freeze=true, env.sim.randomise.camera=training,
            env.sim.randomise.appearance=training, ppo.learning_rate=0.0001, ppo.teacher.weight=1.0,
            ppo.teacher.schedule=linear, ppo.teacher.speed=1.0, ppo.teacher.lookahead=12, ppo.teacher.clearance=0.6]
