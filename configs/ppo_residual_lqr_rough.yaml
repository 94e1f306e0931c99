# Residual PPO on lqr for the rough task (MaglevTwoSpanRough-v1's settings: the "medium" rail under a 3.1 m
# distributed magnet, the slew-rate supply, a 1 ms sensor delay), trained on the benchmark's randomised plants
# (guideway EI +-5 %, damping +-20 %, sensor noise). The residual starts at zero (the policy's mean is near 0, its
# noise small), so training starts from lqr's J.
# `maglev train --algo ppo --config configs/ppo_residual_lqr_rough.yaml --seed S --out runs/res_rough/sS`.
MaglevTwoSpan-v0:
  n_envs: 32
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  normalize: "dict(norm_obs=True, norm_reward=True, gamma=0.995)"
  n_steps: 256
  batch_size: 2048
  n_epochs: 5
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: !!float 1e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-2.5)"
  env_kwargs:
    vehicle: ["MG-1", "MG-2"]
    speed_kmh: [100.0, 450.0]
    irregularity: medium
    sensor_delay_steps: 1
    magnet_length_m: 3.1
    gap_sensor_positions: [-0.875, -0.625, -0.375, -0.125, 0.125, 0.375, 0.625, 0.875]
    magnet_quadrature_points: 2
    supply_slew_N_s: !!float 2.5e6
    stiffness_spread: 0.05
    damping_spread: 0.2
    sensor_noise: 0.001

maglev_train:
  eval_speeds_kmh: [118.75, 193.75, 268.75, 343.75, 406.25, 443.75]   # model selection: none of the benchmark's speeds
  eval_freq_steps: 50000
  checkpoint_freq_steps: 250000
  residual:
    base: lqr
    scale: 0.05
