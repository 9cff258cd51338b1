# TD3 on F8Stall-v0: the base of the wide study (scripts/tune_sb3.py --width wide
# --hyperparams scripts/hyperparams/z300k; results/tuning/wide/), which is also the
# study's first trial: scripts/hyperparams/td3.yml with what PPO's search found (its Z:
# gamma = exp(-0.05 / 20) = 0.99750, a 20 s horizon; l1_weight 2.0; the learning rate
# annealed to 0, lin_1e-3), a 1 M replay buffer and 300 k decisions (the "AA" runs
# of docs/baselines.md, where more decisions helped SAC's and TD3's medians).
F8Stall-v0:
  n_envs: 4
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  env_kwargs:
    action_repeat: 5
    initial_state: {alpha_deg: [10.0, 38.5]}
    reward: {l1_weight: 2.0}
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  learning_rate: lin_1e-3
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.99750
  train_freq: 1
  gradient_steps: 1
  tau: 0.005
  noise_type: 'normal'
  noise_std: 0.1
  policy_kwargs: "dict(net_arch=[64, 64])"
