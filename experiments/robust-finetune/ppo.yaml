# The shipped 2-drone model fine-tuned for a real camera (an extension): stage 2 from
# acemsl/models/acemsl-2drones.onnx in its own room (the base layout), with the camera and the room's
# appearance randomised at their training ranges, its frozen encoder kept (the fast path; the encoder
# was pretrained on the flat-coloured room only), the teacher's loss of the shipped model's last step
# kept on (weight 1 falling linearly to 0), 1 M agent steps
method: acemsl
preset: cpu
seed: 0
stages: [stage2]
init_from: acemsl/models/acemsl-2drones.onnx
overrides: [ppo.max_steps=1000000, net.encoder.freeze=true, env.sim.randomise.camera=training,
            env.sim.randomise.appearance=training, ppo.learning_rate=0.0001, ppo.teacher.weight=1.0,
            ppo.teacher.schedule=linear, ppo.teacher.speed=1.0, ppo.teacher.lookahead=12, ppo.teacher.clearance=0.6]
