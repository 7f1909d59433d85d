# A run directory's config.yaml written before the extensions became sub-configs (runs/paper/acemsl-s0,
# the paper grid's ACEMSL arm, seed 0): every field at its default but the frozen pretrained encoder.
method: acemsl
preset: cpu
seed: 0
env:
  sim:
    room: 5x5x3
    layout_seed: 0
    layout_pool: null
    sphere_radius: null
    near_spot: 0.0
    near_spot_gap:
    - 0.05
    - 0.4
    start_near: 0.0
    start_near_distance:
    - 0.8
    - 2.0
    start_near_height:
    - -0.2
    - 0.8
    start_low: 0.0
    start_low_height:
    - 0.3
    - 0.6
    n_envs: 18
    n_drones: 1
    image_size: 64
    dynamics: velocity
    velocity:
      v_max: 1.0
      yaw_rate_max: 1.745
      tau: 0.25
      tau_yaw: 0.1
      a_max: 3.0
      yaw_acc_max: 10.0
    quadrotor:
      v_max: 1.0
      yaw_rate_max: 1.745
      g: 9.81
      thrust_max: 19.62
      tilt_max: 0.6
      body_rate_max: 6.0
      k_vel: 3.0
      k_att: 12.0
      tau_rate: 0.03
      substep: 0.002
    physics_dt: 0.02
    decision_period: 5
    collision_radius: 0.1
    collision_broadphase: true
    light_intensity:
    - 0.2
    - 1.0
    target_scale:
    - 0.2
    - 0.3
    target_yaw_deg:
    - 0.0
    - 360.0
    start_noise_radius: 0.2
    start_yaw_noise_deg: 30.0
    render_depth: false
    render_segmentation: false
    render_workers: 1
    backend: mujoco
    randomise:
      camera:
        exposure_stops:
        - 0.0
        - 0.0
        exposure_jitter_stops: 0.0
        white_balance_stops:
        - 0.0
        - 0.0
        gamma_stops:
        - 0.0
        - 0.0
        brightness:
        - 0.0
        - 0.0
        noise_sigma:
        - 0.0
        - 0.0
        exposure_time:
        - 0.0
        - 0.0
        blur_depth: 2.0
        defocus_sigma:
        - 0.0
        - 0.0
        jpeg_quality: null
        render_scale: 1
      appearance:
        surfaces:
        - wall
        - floor
        - ceiling
        - furniture
        hue_shift_deg:
        - 0.0
        - 0.0
        saturation_stops:
        - 0.0
        - 0.0
        value_stops:
        - 0.0
        - 0.0
        random_colour: 0.0
        random_saturation:
        - 0.0
        - 0.7
        random_value:
        - 0.25
        - 0.95
        texture: 0.0
        texture_families:
        - wood
        - fabric
        - paint
        - tiles
        texture_scale_stops:
        - 0.0
        - 0.0
        target_saturation:
        - 0.0
        - 0.0
        target_value:
        - 1.0
        - 1.0
        light_yaw_deg:
        - 0.0
        - 0.0
        light_elevation_deg:
        - 0.0
        - 0.0
        light_warmth_stops:
        - 0.0
        - 0.0
        light_intensity_stops:
        - 0.0
        - 0.0
  reward:
    alpha: 1.0
    beta: 0.1
    reach: 5.0
    crash: 3.0
    existential: 1.0
    coverage: 0.0
    coverage_cell: 0.5
    approach: 0.0
    approach_by: drone
    separation: 0.0
    separation_radius: 0.6
  t_max: 1000
  reach_distance: 0.5
  epsilon: 0.1
  observation: full
  teammate_obs: true
  autoreset: true
net:
  hidden_units: 512
  num_layers: 2
  memory_size: 256
  use_lstm: true
  shared_encoder: true
  normalize: true
  encoder_init: acemsl/models/encoder64.pt
  freeze_encoder: true
  critic_target: false
ppo:
  batch_size: 2048
  buffer_size: 10240
  learning_rate: 0.0003
  lr_schedule: linear
  num_epoch: 3
  time_horizon: 128
  sequence_length: 64
  beta: 0.01
  epsilon: 0.2
  lambd: 0.95
  gamma: 0.99
  max_steps: 12000000
  aux_target: 0.0
  teacher_bc: 0.0
  teacher_bc_schedule: constant
  teacher_arrive: 0.35
  teacher_voxel: 0.05
  teacher_speed: 0.6
  teacher_lookahead: 6
  teacher_clearance: 0.0
sac:
  learning_rate: 0.0003
  gamma: 0.99
  tau: 0.005
  batch_size: 128
  buffer_size: 1000
  steps_per_update: 10.0
  init_entcoef: 0.5
  target_entropy: null
  warmup_steps: 256
  hidden_units: 256
  time_horizon: 128
  max_steps: 3000000
  log_every: 10240
stages:
- name: stage1
  n_drones: 1
  init_from: null
  curriculum:
    kind: aec
    epsilon0: 0.1
    delta: 0.1
    epsilon_min: 0.1
    epsilon_max: 0.9
    sr_high: 0.85
    sr_low: 0.4
    window: 1000
    shared: false
  observation: full
  algo: ppo
  max_steps: 3000000
- name: stage2
  n_drones: 2
  init_from: stage1
  curriculum:
    kind: aec
    epsilon0: 0.1
    delta: 0.1
    epsilon_min: 0.1
    epsilon_max: 0.9
    sr_high: 0.85
    sr_low: 0.4
    window: 1000
    shared: false
  observation: full
  algo: ppo
  max_steps: 12000000
checkpoint_every: 1
keep_checkpoints: 10
device: auto
torch_threads: 0
collect_threads: 1
