scenario:
  num_users: 15
  num_uavs: 1
  num_slots: 50
  slot_s: 1.5
  region_x_m:
  - 0.0
  - 500.0
  region_y_m:
  - 0.0
  - 500.0
  altitude_m:
  - 100.0
  - 200.0
  uav_start_m:
  - - 0.0
    - 0.0
    - 150.0
  bs_position_m:
  - 500.0
  - 500.0
  - 0.0
  max_speed_mps: 20.0
  task_bits_range:
  - 1250000.0
  - 1500000.0
  task_density_range:
  - 700.0
  - 1000.0
  deadline_s: 1.5
  user_cpu_hz: 1500000000.0
  uav_cpu_hz: 30000000000.0
  bs_cpu_hz: 15000000000.0
  bandwidth_hz: 30000000.0
  gamma_min: 0.5
  kappa_user: 1.0e-29
  kappa_uav: 1.0e-29
  rho_trj: 0.1
  noise_psd_dbm_per_hz: -174.0
  uav_battery_j: 20000.0
  channel_gain_ref_db: -60.0
  path_loss_exponent: 2.0
  user_tx_power_w: 0.1
  uav_tx_power_w: 0.5
  fading_b1: -4.3221
  fading_b2: 6.075
  fading_c1: 0.0
  fading_c2: 1.0
  fading: logistic
  rician_k_min_db: 0.0
  rician_k_max_db: 11.76
  compression_eps: 2.5
  blade_power_w: 79.86
  induced_power_w: 88.63
  rotor_tip_speed_mps: 120.0
  hover_induced_velocity_mps: 4.03
  fuselage_drag_ratio: 0.6
  air_density_kg_m3: 1.225
  rotor_solidity: 0.05
  rotor_disc_area_m2: 0.503
  climb_power_w_per_mps: 11.46
  jitter_std_m: 2.0
  scheme: conventional
  layout_seed: 0
  randomize_layout: false
  reward_scale: 10.0
  min_separation_m: 50.0
run:
  algo: redq
  env: marl_mec
  total_steps: 24000
  time_budget_s: 0.0
  time_clock: wall
  seed: 1
  eval_every: 2000
  eval_episodes: 10
  eval_seed: 10000
  checkpoint_every: 2000
  log_every: 500
  device: cpu
  threads: 1
  progress: false
  num_envs: 1
  redq:
    num_critics: 10
    num_target_min: 2
    utd_ratio: 10
    hidden_sizes: 128
    num_hidden_layers: 2
    discount: 0.9
    buffer_size: 20000
    batch_size: 256
    actor_lr: 0.0001
    critic_lr: 0.001
    alpha_lr: 0.001
    polyak: 0.995
    init_alpha: 1.0
    random_steps: 5000
    target_entropy_scale: 1.0
    precision: float32
    compile: false
  ma_redq:
    num_critics: 10
    num_target_min: 2
    utd_ratio: 20
    hidden_sizes: 128
    num_hidden_layers: 2
    discount: 0.9
    buffer_size: 20000
    batch_size: 256
    actor_lr: 0.0001
    critic_lr: 0.001
    alpha_lr: 0.001
    polyak: 0.995
    init_alpha: 1.0
    random_steps: 5000
    target_entropy_scale: 1.0
    precision: bfloat16
    compile: false
    share_user_actor: true
  ippo:
    learning_rate: 0.0003
    n_steps: 128
    discount: 0.9
    gae_lambda: 0.95
    ent_coef: 0.0
    hidden_sizes: 128
    num_hidden_layers: 2
    copies: 4
    batch_size: 256
    n_epochs: 10
    clip_range: 0.2
  ppo:
    learning_rate: 0.001
    n_steps: 16
    discount: 0.9
    gae_lambda: 0.95
    ent_coef: 0.0
    hidden_sizes: 128
    num_hidden_layers: 2
    copies: 8
    batch_size: 128
    n_epochs: 10
    clip_range: 0.2
  a2c:
    learning_rate: 0.0003
    n_steps: 5
    discount: 0.9
    gae_lambda: 1.0
    ent_coef: 0.0
    hidden_sizes: 128
    num_hidden_layers: 2
    copies: 8
  reference:
    gamma_points: 241
    cpu_units: 120
    move_points: 7
  hybrid:
    num_critics: 10
    num_target_min: 2
    utd_ratio: 20
    hidden_sizes: 128
    num_hidden_layers: 2
    discount: 0.9
    buffer_size: 20000
    batch_size: 256
    actor_lr: 0.0001
    critic_lr: 0.001
    alpha_lr: 0.001
    polyak: 0.995
    init_alpha: 1.0
    random_steps: 5000
    target_entropy_scale: 1.0
    precision: bfloat16
    compile: false
    residual_scale: 0.0
  benchmarl:
    frames_per_batch: 4000
    n_envs: 10
    lr: 5.0e-05
    gamma: 0.99
    on_policy_minibatch_size: 400
    on_policy_n_minibatch_iters: 45
    off_policy_n_optimizer_steps: 1000
    off_policy_train_batch_size: 128
    off_policy_memory_size: 1000000
    off_policy_init_random_frames: 0
    hidden_sizes: 256
    num_hidden_layers: 2
    share_policy_params: true
meta:
  version: 0.6.0
  git_revision: 9cbfa2b9c3fb58f3b635f9ad13cdf26df4eb37b8
