# The paper's settings: 224x224 images, 18 parallel environments (Settings), Table ppo-param,
# ML-Agents' separate critic, each stage's step budget from its method file (12 M steps for most).
# The paper's T_max = 5000 counts Unity's 50 Hz physics steps with a decision every 5: 1000 decisions.
env:
  sim: {image_size: 224, n_envs: 18}
  t_max: 1000
net: {hidden_units: 512, num_layers: 2, memory_size: 256, shared_encoder: false}
ppo: {batch_size: 2048, buffer_size: 10240, learning_rate: 0.0003, num_epoch: 3, time_horizon: 128,
      sequence_length: 64, beta: 0.01, epsilon: 0.2, lambd: 0.95, gamma: 0.99}
