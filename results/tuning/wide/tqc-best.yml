# TQC on F8Stall-v0: the best trial (1) of the study in
# wide/tqc.csv, practical envelope 37.95 deg, measure 37.95 deg.
# gamma = exp(-k dt / horizon_s) = exp(-0.05 / 5).
# The trial stopped at its time cap after 70436 of 200000 env steps:
# the callback stops a run there with the schedules over n_timesteps 200000, so
# this file trains the trial again (as scripts/train_sb3.py --max-steps 70436 does).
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
      l1_weight: 4.0
  normalize: '{''norm_obs'': True, ''norm_reward'': True}'
  learning_rate: lin_0.00106154
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.99005
  train_freq: 1
  gradient_steps: 4
  tau: 0.005
  ent_coef: auto
  top_quantiles_to_drop_per_net: 2
  policy_kwargs: dict(net_arch=[256, 256], n_quantiles=25, n_critics=2)
  callback:
  - f8stall.sb3.StopAtEnvSteps:
      max_steps: 70436
