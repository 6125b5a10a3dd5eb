# The paper's scenario (docs/model.md) and the default run settings; every value spelled out.
# Units are SI. Override any of them with `--set section.key=value`.

scenario:
  num_users: 15  # K, ground users [paper]
  num_uavs: 1  # M, UAVs (M > 1: the multi-UAV extension, docs/formulations.md#several-uavs) [paper]
  num_slots: 50  # N, slots per episode [paper]
  slot_s: 1.5  # delta, slot length (s) [paper]
  region_x_m: [0.0, 500.0]  # x range of the region (m) [paper]
  region_y_m: [0.0, 500.0]  # y range of the region (m) [paper]
  altitude_m: [100.0, 200.0]  # [H_min, H_max], UAV altitude box (m) [paper]
  uav_start_m: [[0.0, 0.0, 150.0]]  # planned start q^[0], one [x, y, z] per UAV; left so with M > 1: spread along x = 0 at 150 m (m) [paper]
  bs_position_m: [500.0, 500.0, 0.0]  # w_BS, base station (m) [paper]
  max_speed_mps: 20.0  # v_max (m/s) [paper]
  task_bits_range: [1.0e6, 2.5e6]  # D_k ~ U[low, high] (bit) [paper]
  task_density_range: [700.0, 1000.0]  # C_k ~ U[low, high] (cycles/bit) [paper]
  deadline_s: 1.5  # t_k^max (s) [paper]
  user_cpu_hz: 1.5e9  # F_k, user CPU (Hz) [paper]
  uav_cpu_hz: 3.0e10  # F_u,max, UAV CPU (Hz) [paper]
  bs_cpu_hz: 1.5e10  # F_BS, BS CPU per user (Hz) [paper]
  bandwidth_hz: 3.0e7  # B_total, split equally over users (Hz) [paper ('30 GHz') [decision]]
  gamma_min: 0.5  # smallest compression ratio [paper]
  kappa_user: 1.0e-29  # user capacitance coefficient [paper]
  kappa_uav: 1.0e-29  # UAV capacitance coefficient [paper]
  rho_trj: 0.1  # speed outage target [paper]
  noise_psd_dbm_per_hz: -174.0  # N0 (dBm/Hz) [paper]
  uav_battery_j: 2.0e4  # E_u,max (J) [paper]
  channel_gain_ref_db: -60.0  # beta0 at 1 m (dB) [You & Zhang 2019 [decision]]
  path_loss_exponent: 2.0  # alpha_pl [You & Zhang 2019]
  user_tx_power_w: 0.1  # p_k (W) [You & Zhang 2019]
  uav_tx_power_w: 0.5  # p_u, UAV to BS (W) [[decision]]
  fading_b1: -4.3221  # B1 of the logistic fading fit [You & Zhang 2019]
  fading_b2: 6.075  # B2 of the logistic fading fit [You & Zhang 2019]
  fading_c1: 0.0  # C1 of the logistic fading fit [You & Zhang 2019]
  fading_c2: 1.0  # C2 of the logistic fading fit [You & Zhang 2019]
  fading: logistic  # channel power: deterministic or Rician draw
  rician_k_min_db: 0.0  # Rician K-factor at 0 deg elevation (sampled) (dB) [[decision]]
  rician_k_max_db: 11.76  # Rician K-factor at 90 deg elevation (sampled) (dB) [[decision]]
  compression_eps: 2.5  # eps of J = exp(eps/gamma) - exp(eps) [[decision]]
  blade_power_w: 79.86  # P0, blade profile power (W) [Zeng, Xu, Zhang 2019]
  induced_power_w: 88.63  # P1, induced power in hover (W) [Zeng, Xu, Zhang 2019]
  rotor_tip_speed_mps: 120.0  # U_tip (m/s) [Zeng, Xu, Zhang 2019]
  hover_induced_velocity_mps: 4.03  # v0 (m/s) [Zeng, Xu, Zhang 2019]
  fuselage_drag_ratio: 0.6  # d0 [Zeng, Xu, Zhang 2019]
  air_density_kg_m3: 1.225  # rho (kg/m^3) [Zeng, Xu, Zhang 2019]
  rotor_solidity: 0.05  # s [Zeng, Xu, Zhang 2019]
  rotor_disc_area_m2: 0.503  # G, rotor disc area (m^2) [Zeng, Xu, Zhang 2019]
  climb_power_w_per_mps: 11.46  # P2, vertical power (W/(m/s)) [after Lin et al. 2023 [decision]]
  jitter_std_m: 2.0  # eps0, jitter std per axis (m) [[decision]]
  scheme: robust  # comparison scheme (docs/model.md#schemes)
  layout_seed: 0  # seed of the fixed user layout
  randomize_layout: false  # redraw the user layout at every reset (observed)
  reward_scale: 10.0  # reward = -E_sum * penalties * scale (1/J) [[decision]]
  min_separation_m: 50.0  # d_min, UAV separation below which P_sep > 1 (M > 1) (m) [after AB-MAPPO [decision]]
run:
  algo: redq  # learner: redq | ma-redq | ippo (marl_mec.algos.registry)
  total_steps: 40000  # environment steps
  seed: 0  # run seed
  eval_every: 5000  # environment steps between evaluations
  eval_episodes: 5  # evaluation episodes
  eval_seed: 10000  # first evaluation seed (seeds eval_seed + i)
  checkpoint_every: 10000  # environment steps between checkpoints
  log_every: 1000  # environment steps between loss logs
  device: cpu  # torch device
  threads: 1  # torch threads (0 keeps torch's default)
  num_envs: 1  # B, scenarios collected together from the batched core per step
  redq:
    num_critics: 10  # X, ensemble size [paper]
    num_target_min: 2  # Y, target critics in the min [paper]
    utd_ratio: 20  # G, critic updates per environment step [REDQ default [decision]]
    hidden_sizes: 128  # units per hidden layer [paper]
    num_hidden_layers: 2  # hidden layers [paper]
    discount: 0.9  # discount factor [paper]
    buffer_size: 20000  # replay capacity (transitions) [paper]
    batch_size: 256  # minibatch size [paper]
    actor_lr: 1.0e-4  # actor Adam learning rate [paper]
    critic_lr: 0.001  # critic Adam learning rate [paper]
    alpha_lr: 0.001  # entropy weight learning rate [[decision]]
    polyak: 0.995  # target averaging coefficient [REDQ default [decision]]
    init_alpha: 1.0  # initial entropy weight [[decision]]
    random_steps: 5000  # initial uniform-random steps [REDQ default [decision]]
    target_entropy_scale: 1.0  # target entropy = -scale * dim(A) [REDQ default]
    precision: auto  # bfloat16 autocast where the device has native bf16 (AVX512-BF16, AMX, CUDA 8.0+), else float32
  ma_redq:
    num_critics: 10  # X, ensemble size [paper]
    num_target_min: 2  # Y, target critics in the min [paper]
    utd_ratio: 20  # G, critic updates per environment step [REDQ default [decision]]
    hidden_sizes: 128  # units per hidden layer [paper]
    num_hidden_layers: 2  # hidden layers [paper]
    discount: 0.9  # discount factor [paper]
    buffer_size: 20000  # replay capacity (transitions) [paper]
    batch_size: 256  # minibatch size [paper]
    actor_lr: 0.0001  # actor Adam learning rate [paper]
    critic_lr: 0.001  # critic Adam learning rate [paper]
    alpha_lr: 0.001  # entropy weight learning rate [[decision]]
    polyak: 0.995  # target averaging coefficient [REDQ default [decision]]
    init_alpha: 1.0  # initial entropy weight [[decision]]
    random_steps: 5000  # initial uniform-random steps [REDQ default [decision]]
    target_entropy_scale: 1.0  # target entropy = -scale * dim(A) [REDQ default]
    precision: auto  # bfloat16 autocast where the device has native bf16 (AVX512-BF16, AMX, CUDA 8.0+), else float32
    share_user_actor: true  # one user actor shared by all users, with a one-hot user index (false: K independent user actors, held as one stacked ensemble)
  ippo:
    learning_rate: 0.0003  # Adam learning rate [SB3 default]
    n_steps: 128  # rollout length per agent and env copy (agent-steps) [[decision]]
    batch_size: 256  # minibatch size (agent-steps) [[decision]]
    n_epochs: 10  # epochs per rollout [SB3 default]
    discount: 0.9  # discount factor [paper]
    gae_lambda: 0.95  # GAE lambda [SB3 default]
    clip_range: 0.2  # PPO clip range [SB3 default]
    ent_coef: 0.0  # entropy bonus coefficient [SB3 default]
    hidden_sizes: 128  # units per hidden layer (policy and value) [paper]
    num_hidden_layers: 2  # hidden layers [paper]
    copies: 4  # copies of the parallel env (SuperSuit concat_vec_envs)
  ppo:
    learning_rate: 0.001  # Adam learning rate [quick sweep [decision]]
    n_steps: 16  # rollout length per scenario copy [quick sweep [decision]]
    discount: 0.9  # discount factor [paper]
    gae_lambda: 0.95  # GAE lambda [SB3 default]
    ent_coef: 0.0  # entropy bonus coefficient [SB3 default]
    hidden_sizes: 128  # units per hidden layer (policy and value) [paper]
    num_hidden_layers: 2  # hidden layers [paper]
    copies: 8  # scenarios stepped together (one SB3 VecEnv over the batched core)
    batch_size: 128  # minibatch size [[decision]]
    n_epochs: 10  # epochs per rollout [SB3 default]
    clip_range: 0.2  # PPO clip range [SB3 default]
  a2c:
    learning_rate: 0.0003  # RMSprop learning rate [quick sweep [decision]]
    n_steps: 5  # rollout length per scenario copy [quick sweep [decision]]
    discount: 0.9  # discount factor [paper]
    gae_lambda: 1.0  # GAE lambda [SB3 default]
    ent_coef: 0.0  # entropy bonus coefficient [SB3 default]
    hidden_sizes: 128  # units per hidden layer (policy and value) [paper]
    num_hidden_layers: 2  # hidden layers [paper]
    copies: 8  # scenarios stepped together (one SB3 VecEnv over the batched core)
  reference:
    gamma_points: 241  # compression ratios searched per user, on [gamma_min, 1]
    cpu_units: 120  # units the UAV CPU is split in (exact allocation by dynamic programming)
    move_points: 7  # candidate displacements per axis within the robust speed radius
