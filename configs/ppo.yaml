# PPO on MaglevTwoSpan-v0, in the RL Zoo's format (keyed by env id), so that both
#   maglev train --algo ppo
#   python -m rl_zoo3.train --algo ppo --env MaglevTwoSpan-v0 --gym-packages maglev_env --conf-file configs/ppo.yaml
# train the same agent. `maglev train` also reads the `maglev_train` section (ignored by the zoo).
MaglevTwoSpan-v0:
  n_envs: 32
  n_timesteps: !!float 3e6
  policy: 'MlpPolicy'
  normalize: "dict(norm_obs=True, norm_reward=True, gamma=0.995)"
  n_steps: 256
  batch_size: 2048
  n_epochs: 5
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-2.0)"
  env_kwargs:
    vehicle: ["MG-1", "MG-2"]
    speed_kmh: [100.0, 450.0]

maglev_train:
  eval_speeds_kmh: [118.75, 193.75, 268.75, 343.75, 406.25, 443.75]   # model selection: none of the benchmark's speeds
  eval_freq_steps: 200000
  checkpoint_freq_steps: 250000
