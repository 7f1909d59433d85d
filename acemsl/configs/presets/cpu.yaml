# Tuned to train on a 2-core CPU: 64x64 images, the critic shares the policy's CNN (about twice
# the throughput of ML-Agents' separate critic). Everything else is the paper's: each stage's step
# budget from its method file, T_max = 1000 decisions (the paper's 5000 Unity steps, a decision
# every 5), Table ppo-param.
env:
  sim: {image_size: 64, n_envs: 18, render_workers: 1}
  t_max: 1000
net: {hidden_units: 512, num_layers: 2, memory_size: 256, shared_encoder: true}
ppo: {batch_size: 2048, buffer_size: 10240, learning_rate: 0.0003, num_epoch: 3, time_horizon: 128,
      sequence_length: 64, beta: 0.01, epsilon: 0.2, lambd: 0.95, gamma: 0.99}
