# SAC on MaglevTwoSpan-v0 (RL Zoo format, see ppo.yaml).
MaglevTwoSpan-v0:
  n_envs: 16
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  normalize: "dict(norm_obs=True, norm_reward=False)"
  learning_rate: !!float 3e-4
  buffer_size: 1000000
  batch_size: 256
  gamma: 0.995
  tau: 0.005
  train_freq: 1
  gradient_steps: 4
  learning_starts: 10000
  ent_coef: 'auto'
  policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-2.0)"
  env_kwargs:
    vehicle: ["MG-1", "MG-2"]
    speed_kmh: [100.0, 450.0]

maglev_train:
  eval_speeds_kmh: [118.75, 193.75, 268.75, 343.75, 406.25, 443.75]   # model selection: none of the benchmark's speeds
  eval_freq_steps: 50000
  checkpoint_freq_steps: 100000
