# PPO on the residual env (rl-baselines3-zoo layout; this project's keys under astsmc-train; see sac.yml).
ThreeDofArmResidual-v0:
  n_timesteps: 2000000
  policy: MlpPolicy
  n_envs: 16
  n_steps: 512
  batch_size: 512
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [128, 128]
  env_kwargs:
    residual_limit: 3.0
    rate_penalty: 0.05
# this project's keys (astsmc-train reads them; rl_zoo3 reads only the entry above)
astsmc-train:
  initial_std: 0.1
  eval_freq: 100000
  eval_episodes: 16
  checkpoint_freq: 100000
