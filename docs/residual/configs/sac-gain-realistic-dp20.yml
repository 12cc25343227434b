# A dated experiment of 2026-12-22 (docs/experiments.md, "Scheduling Table 1's gains"): the gain
# channel (gain_range G = 8) on Table 1's ASTSMC, its adaptation untouched (kappa = 2): for each
# decision the agent multiplies the slope n and the super-twisting gains mu, eta by G^g, starting
# from g0 = 1/3 (2x Table 1's gains, where a fixed ASTSMC scores 1.256 deg at 55.4 V/s on
# realistic-validation's first 16 episodes). A small voltage residual (1 V). Trained on the
# realistic scenario, validated on realistic-validation, the best checkpoint kept within its TV(u)
# budget (110 V/s). With the whole command's rate penalty at 0.05 (per volt of its change), deciding
# every 20 ms (the same 6 M env-steps as the 5 ms runs, in 900000 decisions).
#   astsmc-train --algo sac --config docs/residual/configs/sac-gain-realistic-dp20.yml --seed 0 --threads 1 --out runs/gain-dp20
#
n_timesteps: 900000
target_entropy: -6.0
env_kwargs:
  residual_limit: 1.0
  rate_penalty: 8.0
  decision_period: 20
  error_l1_weight: 0.3
  gain_range: 8.0
  command_rate_penalty: 0.05
per_joint: true
initial_gain: 0.3333
scenario: realistic
eval_suite: realistic-validation
eval_freq: 93750
best_within_budget: true
