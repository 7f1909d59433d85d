# Seconds, for tests: tiny images and networks, 2 environments, a few hundred steps per stage.
env:
  sim: {image_size: 36, n_envs: 2}
  t_max: 40
net: {hidden_units: 32, num_layers: 1, memory_size: 32, shared_encoder: true}
ppo: {batch_size: 64, buffer_size: 128, num_epoch: 1, time_horizon: 32, sequence_length: 16, max_steps: 256,
      learning_rate: 0.001}
