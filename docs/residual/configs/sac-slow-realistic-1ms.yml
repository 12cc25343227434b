# A dated experiment of 2026-12-21 (docs/experiments.md, "A capped adaptation channel, and the
# slowed base trained on realistic"): sac-slow-realistic.yml deciding every 1 ms instead of 5
# (gamma 0.9995: the same 2 s horizon). On realistic-validation the 5 ms agent loses most to
# pid-tuned in the first 20 ms after a reference step (astsmc-analysis error-profile), when it
# has not yet seen the step.
#   astsmc-train --algo sac --config docs/residual/configs/sac-slow-realistic-1ms.yml --seed 0 --threads 1 --out runs/slow-realistic-1ms
#
n_timesteps: 3600000
gamma: 0.9995
env_kwargs:
  residual_limit: 10.0
  rate_penalty: 8.0
  base_kappa: 0.000609
  decision_period: 1
  error_l1_weight: 0.3
per_joint: true
scenario: realistic
eval_suite: realistic-validation
eval_freq: 375000
best_within_budget: true
