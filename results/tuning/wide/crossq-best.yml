# CrossQ on F8Stall-v0: the best trial (0) of the study in
# wide/crossq.csv, practical envelope 0.0 deg, measure 0.0 deg.
# gamma = exp(-k dt / horizon_s) = exp(-0.05 / 20).
F8Stall-v0:
  n_envs: 4
  n_timesteps: 200000
  policy: MlpPolicy
  env_kwargs:
    action_repeat: 5
    initial_state:
      alpha_deg:
      - 10.0
      - 38.5
    reward:
      l1_weight: 2.0
  normalize: '{''norm_obs'': True, ''norm_reward'': True}'
  learning_rate: lin_0.001
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.997503
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: dict(net_arch=dict(pi=[64, 64], qf=[256, 256]))
