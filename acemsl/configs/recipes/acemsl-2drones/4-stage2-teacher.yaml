# acemsl-2drones, step 4: stage 2 from the cloned policy (step 3), AEC, with the scripted teacher's
# cloning loss kept on (weight 1 falling linearly to 0; an extension): 2,002,277 agent steps
method: acemsl
preset: cpu
seed: 0
stages: [stage2]
init_from: runs/recipes/acemsl-2drones/3/stage2/final.pt
overrides: [ppo.max_steps=2000000, net.encoder.freeze=true, ppo.learning_rate=0.0001, ppo.teacher.weight=1.0,
            ppo.teacher.schedule=linear]
