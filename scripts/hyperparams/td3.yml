# TD3 on F8Stall-v0, in rl-baselines3-zoo's form (env id as the top key).
# The set-up shared by every agent (see docs/baselines.md): a decision every 0.05 s
# (action_repeat 5 of the 0.01 s control interval), 30 s training episodes (the
# protocol's, truncated by the env itself and bootstrapped, not terminal), starts over
# the whole stall region (alpha0 10-38.5 deg), the L1 reward variant, observations and
# rewards normalised (VecNormalize; f8stall.sb3.load_agent puts the statistics inside
# the agent). Scores are always the paper's J and the envelopes.
# Trial 2 of the wide study (results/tuning/wide/td3.csv; its trial 1 scored 0.1 deg
# more on 6.9 times the training time): 256 x 256 networks, one gradient step per
# vector step of four plants, l1_weight 4 with a bonus of 0.02 per second inside the
# band, exploration noise 0.3, batch 128, the learning rate annealed to 0 from 7.84e-4.
# gamma = exp(-k dt / horizon_s) = exp(-0.05 / 5) = 0.99005: a 5 s horizon.
F8Stall-v0:
  n_envs: 4
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  env_kwargs:
    action_repeat: 5
    initial_state: {alpha_deg: [10.0, 38.5]}
    reward: {l1_weight: 4.0, tolerance_bonus_per_s: 0.02}
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  learning_rate: lin_0.000783688
  buffer_size: 1000000
  batch_size: 128
  learning_starts: 2000
  gamma: 0.99005
  train_freq: 1
  gradient_steps: 1
  tau: 0.005
  noise_type: 'normal'
  noise_std: 0.3
  policy_kwargs: "dict(net_arch=[256, 256])"
