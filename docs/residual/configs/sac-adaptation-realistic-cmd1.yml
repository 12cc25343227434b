# A dated experiment of 2026-12-21 (docs/experiments.md, "SAC on the adaptation channel without a
# teacher"): the shipped residual-sac's settings (train/hyperparams/sac.yml) on Table 1's ASTSMC
# instead of its slowed base: the one-sided adaptation channel (R = 1e8) starts at
# b = -0.44, where kappa R^b = 2 x 1e8^-0.44 = 6.0e-4 1/deg^2 is about residual-sac's base_kappa
# (6.09e-4), and the agent may move it. No observer entries (its disturbance estimate
# differentiates the noisy rate). Trained on the realistic scenario, validated on
# realistic-validation, the best checkpoint kept within its TV(u) budget (110 V/s). The whole
# command's rate penalty at 1.0: without it the free channel's joint 3 went to Table 1's fast
# adaptation (b about 0), whose chattering the residual's rate penalty does not see.
#   astsmc-train --algo sac --config docs/residual/configs/sac-adaptation-realistic-cmd1.yml --seed 0 --threads 1 --out runs/adaptation-realistic-cmd1
#
n_timesteps: 3600000
target_entropy: -6.0
env_kwargs:
  residual_limit: 10.0
  rate_penalty: 8.0
  decision_period: 5
  error_l1_weight: 0.3
  adaptation_range: 100000000.0
  command_rate_penalty: 1.0
per_joint: true
initial_adaptation: -0.44
scenario: realistic
eval_suite: realistic-validation
eval_freq: 375000
best_within_budget: true
