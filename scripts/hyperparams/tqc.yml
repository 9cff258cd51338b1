# TQC on F8Stall-v0, in rl-baselines3-zoo's form (env id as the top key).
# The set-up shared by every agent (see docs/baselines.md): a decision every 0.05 s
# (action_repeat 5 of the 0.01 s control interval), 30 s training episodes (the
# protocol's, truncated by the env itself and bootstrapped, not terminal), starts over
# the whole stall region (alpha0 10-38.5 deg), the L1 reward variant, observations and
# rewards normalised (VecNormalize; f8stall.sb3.load_agent puts the statistics inside
# the agent). Scores are always the paper's J and the envelopes.
# Trial 1 of the wide study (results/tuning/wide/tqc.csv, its best): 256 x 256
# networks, four gradient steps per vector step of four plants, l1_weight 4, the
# learning rate annealed to 0 from 1.06e-3 over 200 k decisions. The trial stopped at
# its time cap after 70,436 of them; the callback stops every run there, the schedule
# still over the 200 k, so this file trains the trial again (its seed 1).
# gamma = exp(-k dt / horizon_s) = exp(-0.05 / 5) = 0.99005: a 5 s horizon.
F8Stall-v0:
  n_envs: 4
  n_timesteps: !!float 2e5
  policy: 'MlpPolicy'
  env_kwargs:
    action_repeat: 5
    initial_state: {alpha_deg: [10.0, 38.5]}
    reward: {l1_weight: 4.0}
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  learning_rate: lin_0.00106154
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.99005
  train_freq: 1
  gradient_steps: 4
  tau: 0.005
  ent_coef: 'auto'
  top_quantiles_to_drop_per_net: 2
  policy_kwargs: "dict(net_arch=[256, 256], n_quantiles=25, n_critics=2)"
  callback:
    - f8stall.sb3.StopAtEnvSteps: {max_steps: 70436}
