# A dated experiment of 2026-12-21 (docs/experiments.md, "A capped adaptation channel, and the
# slowed base trained on realistic"): sac-slow-realistic.yml with the observer's entries (the
# error's leaky integral and the disturbance estimate), deciding every 2 ms instead of 5
# (gamma 0.999: the same 2 s horizon). Without them the agent has no
# integral of the error, the state of pid-tuned's I term.
#   astsmc-train --algo sac --config docs/residual/configs/sac-slow-realistic-observer2ms.yml --seed 0 --threads 1 --out runs/slow-realistic-observer2ms
#
n_timesteps: 3600000
gamma: 0.999
env_kwargs:
  residual_limit: 10.0
  rate_penalty: 8.0
  base_kappa: 0.000609
  decision_period: 2
  error_l1_weight: 0.3
  observer: true
per_joint: true
scenario: realistic
eval_suite: realistic-validation
eval_freq: 375000
best_within_budget: true
