# A dated experiment of 2026-12-22 (docs/experiments.md, "Scheduling Table 1's gains"): all three
# channels on Table 1's ASTSMC: a voltage residual (10 V), the adaptation channel (R = 1e8, from
# b0 = -0.25: kappa R^b0 = 0.02, 1/100 of Table 1's) and the gain channel (G = 8, from g0 = 0.5:
# 2.83x Table 1's n, mu and eta). Trained on realistic, validated on realistic-validation, the
# best checkpoint kept within its TV(u) budget (110 V/s).
#   astsmc-train --algo sac --config docs/residual/configs/sac-gain-adaptation-realistic.yml --seed 0 --threads 1 --out runs/gain-adaptation-realistic
#
n_timesteps: 3600000
target_entropy: -9.0
env_kwargs:
  residual_limit: 10.0
  rate_penalty: 8.0
  decision_period: 5
  error_l1_weight: 0.3
  adaptation_range: 100000000.0
  gain_range: 8.0
per_joint: true
initial_adaptation: -0.25
initial_gain: 0.5
scenario: realistic
eval_suite: realistic-validation
eval_freq: 375000
best_within_budget: true
