# PPO on F8Stall-v0, in rl-baselines3-zoo's form (env id as the top key).
# The set-up shared by every agent (see docs/baselines.md): a decision every 0.05 s
# (action_repeat 5 of the 0.01 s control interval), 30 s training episodes (the
# protocol's, truncated by the env itself and bootstrapped, not terminal), starts over
# the whole stall region (alpha0 10-38.5 deg), the L1 reward variant, observations and
# rewards normalised (VecNormalize; f8stall.sb3.load_agent puts the statistics inside
# the agent). Scores are always the paper's J and the envelopes.
# gamma = exp(-k dt / horizon_s) = exp(-0.05 / 20) = 0.99750: a 20 s horizon (the
# optimum's gentler dive; a 5 s horizon dives harder and pays about 1.3 J* at 30 deg),
# with twice the L1 weight and the learning rate annealed to 0, which settle it: see
# docs/baselines.md (the variants tried).
F8Stall-v0:
  n_envs: 16
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  env_kwargs:
    action_repeat: 5
    initial_state: {alpha_deg: [10.0, 38.5]}
    reward: {l1_weight: 2.0}
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.99750
  gae_lambda: 0.95
  learning_rate: lin_3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
