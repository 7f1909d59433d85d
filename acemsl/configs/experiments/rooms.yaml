# Training across rooms (an extension of the paper): every episode in a furniture layout drawn from
# the layout seeds 1-32 of 5x5x3 (env.sim.layout_pool), with the camera's effects and the room's
# appearance randomised at their training ranges (env.sim.randomise.*=training); the frozen encoder is
# pretrained on frames of those rooms, randomised the same way, and taught their depth (--depth-grid 4). Every finished arm is evaluated in the
# base room and on the held-out layouts 1001-1010 (never drawn in training) of 5x5x3 and 8x8x3.
# experiments/rooms/run.sh runs the teacher's recipe across rooms, then makes the encoder and runs this grid.
#   acemsl reproduce configs/experiments/rooms.yaml --plan
name: rooms
results_dir: experiments/rooms
defaults:
  preset: cpu
  overrides: [net.encoder.init=runs/rooms/encoder64-rooms.pt, net.encoder.freeze=true, "env.sim.layout_pool=[1, 32]",
              env.sim.randomise.camera=training, env.sim.randomise.appearance=training]
evaluation: {episodes: 200, tdls: [0.3, 0.7], held_out_layouts: [1001, 1002, 1003, 1004, 1005, 1006, 1007, 1008, 1009, 1010],
             held_out_episodes: 20, held_out_rooms: [5x5x3, 8x8x3]}
arms:
  # the paper's recipe, across rooms: PPO-AEC stage 1 (3 M), then two drones with AEC (12 M)
  - {name: acemsl-rooms-s0, method: acemsl, seed: 0}
  # one drone, PPO-AEC, 12 M
  - {name: ppo-aec-rooms-s0, method: ppo-aec, seed: 0}
