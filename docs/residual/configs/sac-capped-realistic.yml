# A dated experiment of 2026-12-21 (docs/experiments.md, "A capped adaptation channel"): the
# dynamics of an adaptation channel that can slow Table 1's adaptation but not bring it back,
# its factor capped at 1e-3: the base's kappa is 2e-3 1/deg^2 (1e-3 x Table 1's 2) and the
# channel (R = 1e5) scales it down to 2e-8. The agent starts at b = -0.105, kappa = 2e-3 x
# 1e5^-0.105 = 6.0e-4, about residual-sac's base. The runs without a teacher of the same day
# went to Table 1's fast adaptation and chattered; this asks whether the channel helps once
# that is out of reach. Otherwise residual-sac's settings (sac.yml), trained on realistic.
#   astsmc-train --algo sac --config docs/residual/configs/sac-capped-realistic.yml --seed 0 --threads 1 --out runs/capped-realistic
#
n_timesteps: 3600000
target_entropy: -6.0
env_kwargs:
  residual_limit: 10.0
  rate_penalty: 8.0
  decision_period: 5
  error_l1_weight: 0.3
  base_kappa: 0.002
  adaptation_range: 100000.0
per_joint: true
initial_adaptation: -0.105
scenario: realistic
eval_suite: realistic-validation
eval_freq: 375000
best_within_budget: true
