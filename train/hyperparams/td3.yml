# TD3 on the residual env (rl-baselines3-zoo layout; this project's keys under astsmc-train; see sac.yml).
ThreeDofArmResidual-v0:
  n_timesteps: 600000
  policy: MlpPolicy
  n_envs: 16
  learning_rate: 0.001
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 5000
  train_freq: 1
  gradient_steps: 1
  gamma: 0.99
  tau: 0.005
  noise_type: normal
  noise_std: 0.1
  policy_kwargs:
    net_arch: [128, 128]
  env_kwargs:
    residual_limit: 3.0
    rate_penalty: 0.05
# this project's keys (astsmc-train reads them; rl_zoo3 reads only the entry above)
astsmc-train:
  warmup_std: 0.1
  eval_freq: 50000
  eval_episodes: 16
  checkpoint_freq: 50000
