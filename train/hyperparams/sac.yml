# SAC on the residual env, in the layout of rl-baselines3-zoo's hyperparams/sac.yml (keyed by
# env id). Values are plain YAML (the zoo writes policy_kwargs as Python source; we never eval).
# Keys the zoo does not know: env_kwargs (passed to the env), warmup_std (std of the small
# zero-mean actions that replace uniform sampling during learning_starts), initial_std (the
# policy's initial action std, with its last layer zeroed: it starts at ASTSMC),
# eval_freq / eval_episodes (validation with the shared RMS metric), checkpoint_freq and
# per_joint (one policy shared by the three joints, astsmc_gym/per_joint.py: SB3 then counts
# three timesteps per decision, so n_timesteps 7.5 M is 2.5 M decisions = 25 M env-steps).
# These values trained the shipped residual-sac (and, with --no-base, sac-pure); see the
# README's "Residual RL" for the runs that chose residual_limit, rate_penalty and base_kappa.
ThreeDofArmResidual-v0:
  n_timesteps: 7500000
  per_joint: true
  policy: MlpPolicy
  n_envs: 16
  learning_rate: 0.0003
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 5000
  train_freq: 1
  gradient_steps: 1
  gamma: 0.995
  tau: 0.005
  ent_coef: auto
  policy_kwargs:
    net_arch: [128, 128]
  env_kwargs:
    residual_limit: 10.0
    rate_penalty: 4.0
    base_kappa: 0.000609
  warmup_std: 0.1
  initial_std: 0.1
  eval_freq: 750000
  eval_episodes: 16
  checkpoint_freq: 1500000
