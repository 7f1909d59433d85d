# The teacher's recipe across rooms, last step: stage 2 from the policy cloned across rooms on the
# rooms' encoder (pretrained on frames of the randomised rooms, frozen: init_from's weights), with the
# scripted teacher's cloning loss kept on (weight 1 falling linearly to 0), 2 M agent steps, in the
# rooms experiment's randomised rooms (configs/experiments/rooms.yaml)
method: acemsl
preset: cpu
seed: 0
stages: [stage2]
init_from: runs/rooms/teacher/bc-enc/stage2/final.pt
overrides: [ppo.max_steps=2000000, net.encoder.freeze=true,
            "env.sim.layout_pool=[1, 32]", env.sim.randomise.camera=training, env.sim.randomise.appearance=training,
            ppo.learning_rate=0.0001, ppo.teacher.weight=1.0, ppo.teacher.schedule=linear, ppo.teacher.speed=1.0,
            ppo.teacher.lookahead=12, ppo.teacher.clearance=0.6]
