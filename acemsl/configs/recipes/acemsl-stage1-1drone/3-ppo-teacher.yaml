# acemsl-stage1-1drone, step 3: PPO-AEC from the cloned policy (step 2) with the loss of the teacher at
# 1 m/s kept on (weight 1 falling linearly to 0; an extension): 1,002,240 agent steps
method: ppo-aec
preset: cpu
seed: 0
init_from: runs/recipes/acemsl-stage1-1drone/2/stage1/final.pt
overrides: [net.encoder.freeze=true, ppo.learning_rate=0.0001, ppo.max_steps=1000000, ppo.teacher.weight=1.0,
            ppo.teacher.schedule=linear, ppo.teacher.speed=1.0, ppo.teacher.lookahead=12]
