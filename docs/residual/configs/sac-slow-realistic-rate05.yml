# A dated experiment of 2026-12-21 (docs/experiments.md, "A capped adaptation channel"): the
# control for sac-capped-realistic.yml: residual-sac's settings (sac.yml) and base (ASTSMC with
# kappa = 6.09e-4 1/deg^2, no channel), trained on realistic instead of randomized, for as many
# steps as the capped run. The rate penalty at 0.5 instead of 8: at 8 the agent plateaued at
# 1.03 deg and 23 V/s on realistic-validation, a quarter of the budget (110 V/s).
#   astsmc-train --algo sac --config docs/residual/configs/sac-slow-realistic-rate05.yml --seed 0 --threads 1 --out runs/slow-realistic-rate05
#
n_timesteps: 3600000
env_kwargs:
  residual_limit: 10.0
  rate_penalty: 0.5
  base_kappa: 0.000609
  decision_period: 5
  error_l1_weight: 0.3
per_joint: true
scenario: realistic
eval_suite: realistic-validation
eval_freq: 375000
best_within_budget: true
