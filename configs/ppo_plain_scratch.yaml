# PPO from scratch on the plain voltage action (issue "Learning that earns its place", result 1):
# `maglev train --algo ppo --config configs/ppo_plain_scratch.yaml --seed S` (6 M steps, ~7 min alone on 2 cores).
# Two levers on top of configs/ppo.yaml: a 5 ms control period (control_substeps 5: crossings of 30-500 decisions
# instead of 150-2,500; gamma 0.99 = a 0.5 s horizon; the policy runs at that period in evaluation too, the JSON
# records it) and a 10x sharper reward: gap_weight = comfort_weight = 5 instead of 0.5, i.e. r = 1/(1 + 5 J_k)
# instead of 1/(1 + J_k/2). The rational reward is nearly flat at a good controller's step cost (J_k ~ 0.005-0.3:
# r = 0.998-0.87 at weight 0.5), so returns hardly tell a good controller from a better one; at weight 5 the slope
# there is ~10x larger while the reward stays positive however bad a step is (no reason to fail early). Measured
# on seed 0 (J <= gap-pid at the 58 benchmark cells, nominal plant): weight 0.5 at 1.5 M steps 32/66 (the earlier
# attempt), weight 2: 27/58, weight 5: 45/58, weight 50: 34/58 (1.5 M steps); weight 5 at 3 M: 50/58, at 6 M: 55/58
# (a 128-128 net at 3 M: 34/58).
MaglevTwoSpan-v0:
  n_envs: 32
  n_timesteps: !!float 6e6
  policy: 'MlpPolicy'
  normalize: "dict(norm_obs=True, norm_reward=True, gamma=0.99)"
  n_steps: 128
  batch_size: 2048
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-2.0)"
  env_kwargs:
    vehicle: ["MG-1", "MG-2"]
    speed_kmh: [100.0, 450.0]
    control_substeps: 5
    gap_weight: 5
    comfort_weight: 5

maglev_train:
  eval_speeds_kmh: [118.75, 193.75, 268.75, 343.75, 406.25, 443.75]   # model selection: none of the benchmark's speeds
  eval_freq_steps: 250000
  checkpoint_freq_steps: 500000
