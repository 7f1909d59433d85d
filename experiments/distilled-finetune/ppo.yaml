# 2drones-v8 (2drones-v6 with its CNN distilled for the camera's and the room's randomisation) fine-tuned
# with that randomisation on (an extension): stage 2 from 2drones-v8 (runs/2drones-v8.onnx, from git by run.sh) in its own
# room (the base layout), the camera at its training ranges and the room's appearance at its wide training
# ranges (as the distillation drew them), the distilled CNN frozen, the teacher's loss of v6's last recipe
# step kept on (weight 1 falling linearly to 0, 1 m/s, teammates kept 0.6 m apart), 1 M agent steps
method: acemsl
preset: cpu
seed: 0
stages: [stage2]
init_from: runs/2drones-v8.onnx
overrides: [ppo.max_steps=1000000, net.encoder.freeze=true, env.sim.randomise.camera=training,
            env.sim.randomise.appearance=training-wide, ppo.learning_rate=0.0001, ppo.teacher.weight=1.0,
            ppo.teacher.schedule=linear, ppo.teacher.speed=1.0, ppo.teacher.lookahead=12, ppo.teacher.clearance=0.6]
