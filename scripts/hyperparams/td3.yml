# TD3 on F8Stall-v0, in rl-baselines3-zoo's form (env id as the top key).
# As sac.yml: four native plants per step, 10 s training episodes, rescaled rewards.
F8Stall-v0:
  n_envs: 4
  n_timesteps: !!float 6e4
  policy: 'MlpPolicy'
  env_kwargs:
    max_episode_steps: 1000
  normalize: "{'norm_obs': False, 'norm_reward': True}"
  learning_rate: !!float 1e-3
  buffer_size: 200000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  noise_type: 'normal'
  noise_std: 0.1
  policy_kwargs: "dict(net_arch=[64, 64])"
