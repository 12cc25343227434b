# SAC on the residual env, in the layout of rl-baselines3-zoo's hyperparams/sac.yml: the entry
# keyed by the env id holds the zoo's and SB3's keys, so the file runs unmodified with
#   python -m rl_zoo3.train --algo sac --env ThreeDofArmResidual-v0 --gym-packages astsmc_gym \
#       --conf-file train/hyperparams/sac.yml
# (env_kwargs go to the env). Values are plain YAML (the zoo writes policy_kwargs as Python
# source; we never eval). learning_rate lin_X is the zoo's linear decay from X to 0.
# The astsmc-train section holds this project's keys, which the zoo never reads: warmup_std
# (std of the small zero-mean actions that replace uniform sampling during learning_starts),
# initial_std (the policy's initial action std, with its last layer zeroed: it starts at
# ASTSMC), eval_freq / eval_episodes (validation with the shared RMS metric),
# checkpoint_freq, per_joint (one policy shared by the three joints,
# astsmc_gym/per_joint.py: SB3 then counts three timesteps per decision, so n_timesteps 6 M
# is 2 M decisions of 5 ms = 10 M env-steps; the zoo trains one policy of all joints) and
# joint_weights (weights on each joint's error term, about 1 / RMS_i: the metric's
# first-order weights). Every key is checked by astsmc_train.config before a run starts.
# These values trained the shipped residual-sac (and, with --no-base, sac-pure); see the
# docs/experiments.md for the runs that chose them.
ThreeDofArmResidual-v0:
  n_timesteps: 6000000
  policy: MlpPolicy
  n_envs: 32
  learning_rate: lin_0.0003
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 5000
  train_freq: 1
  gradient_steps: 1
  gamma: 0.9975
  tau: 0.005
  ent_coef: auto
  target_entropy: -3.0
  policy_kwargs:
    net_arch: [128, 128]
  env_kwargs:
    residual_limit: 10.0
    rate_penalty: 8.0
    base_kappa: 0.000609
    decision_period: 5
    error_l1_weight: 0.3
# this project's keys (astsmc-train reads them; rl_zoo3 reads only the entry above)
astsmc-train:
  per_joint: true
  joint_weights: [0.65, 0.87, 1.48]
  warmup_std: 0.1
  initial_std: 0.1
  eval_freq: 375000
  eval_episodes: 16
  checkpoint_freq: 1500000
