# PPO on F8Stall-v0, in rl-baselines3-zoo's form (env id as the top key).
# Trained on the native vector env through f8stall.sb3.F8StallSB3VecEnv. Training
# episodes are cut at 10 s (env_kwargs.max_episode_steps; the recovery is over within
# a few seconds and a truncation is bootstrapped, not a terminal); the protocol flies
# the full 30 s. Rewards are -J per step (~1e-4) plus -100 on divergence: VecNormalize
# rescales them (norm_reward only, so the trained policy takes raw observations).
F8Stall-v0:
  n_envs: 16
  n_timesteps: !!float 1.2e6
  policy: 'MlpPolicy'
  env_kwargs:
    max_episode_steps: 1000
  normalize: "{'norm_obs': False, 'norm_reward': True}"
  n_steps: 256
  batch_size: 512
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
