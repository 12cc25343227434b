# A dated experiment of 2026-12-23 (docs/experiments.md, "The asymmetric critic"):
# sac-slow-realistic.yml with the critics reading each episode's true parameters and time
# (privileged_critic: astsmc_train.asymmetric); the actor, and every model the run hands out,
# read the observation alone. Everything else as the control, the same seeds.
#   astsmc-train --algo sac --config docs/residual/configs/sac-slow-realistic-privileged.yml --seed 0 --threads 1 --out runs/slow-realistic-privileged
#
n_timesteps: 3600000
env_kwargs:
  residual_limit: 10.0
  rate_penalty: 8.0
  base_kappa: 0.000609
  decision_period: 5
  error_l1_weight: 0.3
per_joint: true
scenario: realistic
eval_suite: realistic-validation
eval_freq: 375000
best_within_budget: true
privileged_critic: true
