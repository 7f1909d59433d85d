# The shipped recipe's last steps on an encoder that saw the randomised camera and room (an extension):
# stage 2 from the clone of experiments/robust-clone/run.sh (its frozen encoder, pretrained on frames of
# the base room with the camera and appearance randomised at their training ranges, taught their depth
# too), in the base room with the same randomisation, the teacher's loss at 1 m/s with teammates kept
# 0.6 m apart (weight 1 falling linearly to 0), 2 M agent steps
method: acemsl
preset: cpu
seed: 0
stages: [stage2]
init_from: runs/robust-clone/bc/stage2/final.pt
overrides: [ppo.max_steps=2000000, net.encoder.freeze=true, env.sim.randomise.camera=training,
            env.sim.randomise.appearance=training, ppo.learning_rate=0.0001, ppo.teacher.weight=1.0,
            ppo.teacher.schedule=linear, ppo.teacher.speed=1.0, ppo.teacher.lookahead=12, ppo.teacher.clearance=0.6]
