# A dated experiment of 2026-12-21 (docs/experiments.md, "SAC on the adaptation channel without a
# teacher"): train/hyperparams/sac-adaptation.yml (Table 1's ASTSMC with the one-sided adaptation
# channel, R = 1e8, starting at b = -0.5, trained on realistic) with the best checkpoint kept
# within realistic-validation's TV(u) budget (110 V/s), and the whole command's rate penalty at 1.0
# (the base's moves under the channel are charged too).
#   astsmc-train --algo sac --config docs/residual/configs/sac-adaptation-cmd1.yml --seed 0 --threads 1 --out runs/adaptation-cmd1
#
n_timesteps: 3600000
target_entropy: -6.0
env_kwargs:
  residual_limit: 10.0
  rate_penalty: 8.0
  decision_period: 5
  error_l1_weight: 0.3
  observer: true
  adaptation_range: 100000000.0
  command_rate_penalty: 1.0
per_joint: true
joint_weights: null
initial_adaptation: -0.5
scenario: realistic
eval_suite: realistic-validation
eval_freq: 375000
best_within_budget: true
