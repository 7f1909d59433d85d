# The sweep teacher's recipe across rooms, last step: stage 2 from the student cloned from the sweep
# teacher (experiments/sweep-teacher/run.sh; the rooms' encoder, frozen), the sweep teacher's cloning loss
# kept on (weight 1 falling linearly to 0), 2 M agent steps, layouts 1-32 drawn per episode, the camera
# and appearance randomised at their training ranges (experiments/rooms/teacher-ppo.yaml with the sweep)
method: acemsl
preset: cpu
seed: 0
stages: [stage2]
init_from: runs/sweep-teacher/bc/stage2/final.pt
overrides: [ppo.max_steps=2000000, net.encoder.freeze=true,
            "env.sim.layout_pool=[1, 32]", env.sim.randomise.camera=training, env.sim.randomise.appearance=training,
            ppo.learning_rate=0.0001, ppo.teacher.weight=1.0, ppo.teacher.schedule=linear, ppo.teacher.route=sweep]
