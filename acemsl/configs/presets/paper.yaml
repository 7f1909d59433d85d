# The paper's settings: 224x224 images, 18 parallel environments (Settings), Table ppo-param,
# ML-Agents' separate critic, T_max = 5000, 12 million steps per stage.
env:
  sim: {image_size: 224, n_envs: 18}
  t_max: 5000
net: {hidden_units: 512, num_layers: 2, memory_size: 256, shared_encoder: false}
ppo: {batch_size: 2048, buffer_size: 10240, learning_rate: 0.0003, num_epoch: 3, time_horizon: 128,
      sequence_length: 64, beta: 0.01, epsilon: 0.2, lambd: 0.95, gamma: 0.99, max_steps: 12000000}
